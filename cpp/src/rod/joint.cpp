// Joints (docs/theory/rod.md §7.1), PyElastica 1.0.0 float order (elastica/joint.py).
#include "softkoop/rod/joint.hpp"

#include <algorithm>
#include <Eigen/LU>
#include <cmath>

#include "softkoop/common/checks.hpp"

namespace softkoop::rod {

JointEnd resolve_joint_end(const std::vector<Rod>& rods, int rod, int index,
                           const std::string& what) {
  require(rod >= 0 && rod < static_cast<int>(rods.size()),
          what + ": rod " + std::to_string(rod) + " does not exist (system has " +
              std::to_string(rods.size()) + " rods)");
  const Rod& r = rods[rod];
  require(index >= -r.n_elems && index < r.n_elems,
          what + ": connection index " + std::to_string(index) + " out of range for rod " +
              std::to_string(rod) + " (valid: -" + std::to_string(r.n_elems) + " .. " +
              std::to_string(r.n_elems - 1) + "; -1 is the end)");
  JointEnd e;
  e.rod = rod;
  e.node = index < 0 ? r.n_nodes() + index : index;
  e.elem = index < 0 ? r.n_elems + index : index;
  return e;
}

FreeJoint::FreeJoint(JointEnd a, JointEnd b, double k, double nu) : a_(a), b_(b), k_(k), nu_(nu) {
  require(!(a.rod == b.rod && a.node == b.node),
          "joint: rod " + std::to_string(a.rod) + " is joined to itself at the same index " +
              std::to_string(a.node) + "; connect two different points");
  require(std::isfinite(k) && k >= 0, "k: joint stiffness must be finite and >= 0");
  require(std::isfinite(nu) && nu >= 0, "nu: joint damping must be finite and >= 0");
}

void FreeJoint::apply_force(std::vector<Rod>& rods) const {
  Rod& r1 = rods[a_.rod];
  Rod& r2 = rods[b_.rod];
  // f = k (x2 − x1) + ν (v2 − v1), component by component on the rods' rows (rod.hpp layout)
  const int n1 = r1.n_nodes(), n2 = r2.n_nodes();
  const double* x1 = r1.position.data() + a_.node;
  const double* x2 = r2.position.data() + b_.node;
  const double* v1 = r1.velocity.data() + a_.node;
  const double* v2 = r2.velocity.data() + b_.node;
  double* f1 = r1.external_forces.data() + a_.node;
  double* f2 = r2.external_forces.data() + b_.node;
  for (int c = 0; c < 3; ++c) {
    const double f = k_ * (x2[c * n2] - x1[c * n1]) + nu_ * (v2[c * n2] - v1[c * n1]);
    f1[c * n1] += f;
    f2[c * n2] -= f;
  }
}

double FreeJoint::stiffness_omega2(const std::vector<Rod>& rods) const {
  const double m = std::min(rods[a_.rod].mass[a_.node], rods[b_.rod].mass[b_.node]);
  return 2.0 * k_ / m;  // ω² ≈ 2k/m_node (rod.md §7.1)
}

HingeJoint::HingeJoint(JointEnd a, JointEnd b, double k, double nu, double kt, const Vec3& normal)
    : FreeJoint(a, b, k, nu), kt_(kt) {
  require(std::isfinite(kt) && kt >= 0, "kt: hinge stiffness must be finite and >= 0");
  require(normal.allFinite() && normal.norm() > 0, "normal_direction: must be a non-zero vector");
  normal_ = normal / normal.norm();
}

void HingeJoint::apply(std::vector<Rod>& rods, double) {
  apply_force(rods);
  Rod& r1 = rods[a_.rod];
  Rod& r2 = rods[b_.rod];
  const Vec3 t2 = r2.director_at(b_.elem).row(2).transpose();
  const double proj = t2[0] * normal_[0] + t2[1] * normal_[1] + t2[2] * normal_[2];
  const Vec3 fdir = -proj * normal_;
  const Vec3 T = kt_ * cross(t2, fdir);
  r1.external_torques.col(a_.elem) -= matvec(r1.director_at(a_.elem), T);
  r2.external_torques.col(b_.elem) += matvec(r2.director_at(b_.elem), T);
}

namespace {
double rotational_omega2(const std::vector<Rod>& rods, const JointEnd& a, const JointEnd& b,
                         double kt) {
  const double j1 = rods[a.rod].mass_moi[a.elem].diagonal().minCoeff();
  const double j2 = rods[b.rod].mass_moi[b.elem].diagonal().minCoeff();
  return 2.0 * kt / std::min(j1, j2);
}
}  // namespace

double HingeJoint::stiffness_omega2(const std::vector<Rod>& rods) const {
  return FreeJoint::stiffness_omega2(rods) + rotational_omega2(rods, a_, b_, kt_);
}

FixedJoint::FixedJoint(JointEnd a, JointEnd b, double k, double nu, double kt, double nut,
                       const Mat3R& rest)
    : FreeJoint(a, b, k, nu), kt_(kt), nut_(nut), rest_(rest) {
  require(std::isfinite(kt) && kt >= 0, "kt: rotational stiffness must be finite and >= 0");
  require(std::isfinite(nut) && nut >= 0, "nut: rotational damping must be finite and >= 0");
  require(rest.allFinite() &&
              (rest * rest.transpose() - Mat3R::Identity()).cwiseAbs().maxCoeff() < 1e-8 &&
              rest.determinant() > 0,
          "rest_rotation_matrix: must be a proper rotation (orthonormal, det = +1)");
}

void FixedJoint::apply(std::vector<Rod>& rods, double) {
  apply_force(rods);
  Rod& r1 = rods[a_.rod];
  Rod& r2 = rods[b_.rod];
  const Mat3R C1 = r1.director_at(a_.elem);
  const Mat3R C2 = r2.director_at(b_.elem);
  const Mat3R rel = C1 * C2.transpose();
  const Mat3R dev = rel.transpose() * rest_;
  // _inv_rotate(dstack([I, devᵀ])): the pair (Q0 = I, Q1 = devᵀ)
  const Vec3 rot_vec = inv_rotate(Mat3R::Identity(), Mat3R(dev.transpose()));
  const Vec3 rot_lab = matTvec(C2, rot_vec);
  const Vec3 dev_omega = matTvec(C2, r2.omega.col(b_.elem)) - matTvec(C1, r1.omega.col(a_.elem));
  const Vec3 T = kt_ * rot_lab - nut_ * dev_omega;
  r1.external_torques.col(a_.elem) -= matvec(C1, T);
  r2.external_torques.col(b_.elem) += matvec(C2, T);
}

double FixedJoint::stiffness_omega2(const std::vector<Rod>& rods) const {
  return FreeJoint::stiffness_omega2(rods) + rotational_omega2(rods, a_, b_, kt_);
}

Mat3R relative_rotation(const std::vector<Rod>& rods, const JointEnd& a, const JointEnd& b) {
  return Mat3R(rods[a.rod].director_at(a.elem)) *
         Mat3R(rods[b.rod].director_at(b.elem)).transpose();
}

}  // namespace softkoop::rod
