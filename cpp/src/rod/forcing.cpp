// External forcings (docs/theory/rod.md §7.3) and spline muscle torques (§8). Float order follows
// elastica/external_forces.py (1.0.0) where bit-level parity is cheap.
#include "softkoop/rod/forcing.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <string>

#include "softkoop/common/checks.hpp"

namespace softkoop::rod {

void GravityForces::apply(std::vector<Rod>& rods, double) {
  Rod& r = rods[rod_];
  const int nn = r.n_nodes();
  const double* __restrict m = r.mass.data();
  double* __restrict f = r.external_forces.data();
  for (int c = 0; c < 3; ++c) {  // row by row: the rows are contiguous (rod.hpp)
    const double g = g_[c];
    for (int i = 0; i < nn; ++i) f[c * nn + i] += g * m[i];
  }
}

void UniformForces::apply(std::vector<Rod>& rods, double) {
  Rod& r = rods[rod_];
  const Vec3 f = f_ / static_cast<double>(r.n_elems);
  for (int i = 0; i < r.n_nodes(); ++i) r.external_forces.col(i) += f;
  r.external_forces.col(0) -= 0.5 * f;
  r.external_forces.col(r.n_elems) -= 0.5 * f;
}

void UniformTorques::apply(std::vector<Rod>& rods, double) {
  Rod& r = rods[rod_];
  const Vec3 t = T_ / static_cast<double>(r.n_elems);
  for (int k = 0; k < r.n_elems; ++k) r.external_torques.col(k) += matvec(r.director_at(k), t);
}

EndpointForces::EndpointForces(int rod, const Vec3& fs, const Vec3& fe, double ramp)
    : rod_(rod), fs_(fs), fe_(fe), ramp_(ramp) {
  require(ramp > 0 && std::isfinite(ramp), "ramp_up_time: must be > 0");
}

void EndpointForces::apply(std::vector<Rod>& rods, double time) {
  Rod& r = rods[rod_];
  const double factor = std::min(1.0, time / ramp_);
  r.external_forces.col(0) += fs_ * factor;
  r.external_forces.col(r.n_elems) += fe_ * factor;
}

MuscleTorques::MuscleTorques(int rod, const VecX& beta, const VecX& s, double period,
                             double wave_number, double phase_shift, const Vec3& direction,
                             double ramp_up_time)
    : rod_(rod), beta_(beta.reverse()), s_(s), mag_(VecX::Zero(s.size())), k_(wave_number),
      phi_(phase_shift), ramp_(ramp_up_time), dir_(direction) {
  require(ramp_up_time > 0, "ramp_up_time: must be > 0");
  require(period > 0, "period: must be > 0");
  require(beta.size() == s.size(), "beta: must have one value per element");
  omega_ = 2.0 * 3.14159265358979323846 / period;
  const Index n = s.size();
  cos_ks_.resize(n);
  sin_ks_.resize(n);
  for (Index k = 0; k < n; ++k) {
    cos_ks_[n - 1 - k] = std::cos(k_ * s[k]);
    sin_ks_[n - 1 - k] = std::sin(k_ * s[k]);
  }
}

void MuscleTorques::apply(std::vector<Rod>& rods, double time) {
  Rod& r = rods[rod_];
  const int ne = r.n_elems;
  if (ne != mag_.size())
    throw InvalidArgument(name() + ": built for " + std::to_string(mag_.size()) +
                          " elements, rod " + std::to_string(rod_) + " has " + std::to_string(ne));
  const double factor = std::min(1.0, time / ramp_);
  // sin(ωt − k s + φ) = sin(ωt + φ) cos(k s) − cos(ωt + φ) sin(k s): two libm calls per step
  // instead of one per element (libm calls are a large part of a short rod's step). The identity changes the
  // result by ~1e-16 (the same order as rounding the argument), far below the parity bound.
  const double a = omega_ * time + phi_;
  const double sa = std::sin(a), ca = std::cos(a);
  double* __restrict m = mag_.data();  // reversed: m[k] is the wave at element n_e − 1 − k
  for (int k = 0; k < ne; ++k) m[k] = factor * beta_[k] * (sa * cos_ks_[k] - ca * sin_ks_[k]);
  // torque_k = direction·mag reversed; C_k += Q_k τ_k (k >= 1), C_k −= Q_k τ_{k+1}
  // (k <= n_e − 2): τ_k = dir·m[k], τ_{k+1} = dir·m[k + 1]. Element by element (the two
  // whole-array passes' order per element), over contiguous rows (Q_k(i, j) at
  // (3i + j)·n_e + k), which the compiler vectorises.
  const double* __restrict Q = r.director.data();
  double* __restrict C = r.external_torques.data();
  const double d0 = dir_[0], d1 = dir_[1], d2 = dir_[2];
  auto torque = [&](int i, int k, double mk) {  // (Q_k (dir·mk))_i, matvec's order
    const double* q = Q + 3 * i * ne + k;
    return q[0] * (d0 * mk) + q[ne] * (d1 * mk) + q[2 * ne] * (d2 * mk);
  };
  for (int i = 0; i < 3; ++i) {
    double* __restrict c = C + i * ne;
    if (ne > 1) c[0] -= torque(i, 0, m[1]);
    for (int k = 1; k < ne - 1; ++k) c[k] = (c[k] + torque(i, k, m[k])) - torque(i, k, m[k + 1]);
    if (ne > 1) c[ne - 1] += torque(i, ne - 1, m[ne - 1]);
  }
}

void NotAKnotSpline::fit(const VecX& X, const VecX& Y) {
  const Index n = X.size();
  if (A_.rows() != n) {
    A_.resize(n, n);
    rhs_.resize(n);
    M_.resize(n);
  }
  X_ = X;
  Y_ = Y;
  A_.setZero();
  rhs_.setZero();
  auto h = [&](Index i) { return X[i + 1] - X[i]; };
  for (Index i = 1; i + 1 < n; ++i) {  // C² continuity of the second derivative
    A_(i, i - 1) = h(i - 1);
    A_(i, i) = 2.0 * (h(i - 1) + h(i));
    A_(i, i + 1) = h(i);
    rhs_[i] = 6.0 * ((Y[i + 1] - Y[i]) / h(i) - (Y[i] - Y[i - 1]) / h(i - 1));
  }
  // not-a-knot: third derivative continuous at X_1 and X_{n−2}
  A_(0, 0) = h(1);
  A_(0, 1) = -(h(0) + h(1));
  A_(0, 2) = h(0);
  A_(n - 1, n - 3) = h(n - 2);
  A_(n - 1, n - 2) = -(h(n - 3) + h(n - 2));
  A_(n - 1, n - 1) = h(n - 3);
  // Gaussian elimination with partial pivoting, in place (no allocation).
  for (Index c = 0; c < n; ++c) {
    Index p = c;
    for (Index r = c + 1; r < n; ++r)
      if (std::abs(A_(r, c)) > std::abs(A_(p, c))) p = r;
    if (p != c) {
      A_.row(p).swap(A_.row(c));
      std::swap(rhs_[p], rhs_[c]);
    }
    for (Index r = c + 1; r < n; ++r) {
      const double f = A_(r, c) / A_(c, c);
      if (f == 0.0) continue;
      for (Index j = c; j < n; ++j) A_(r, j) -= f * A_(c, j);
      rhs_[r] -= f * rhs_[c];
    }
  }
  for (Index c = n - 1; c >= 0; --c) {
    double s = rhs_[c];
    for (Index j = c + 1; j < n; ++j) s -= A_(c, j) * M_[j];
    M_[c] = s / A_(c, c);
  }
}

double NotAKnotSpline::operator()(double s) const {
  const Index n = X_.size();
  Index i = 0;
  while (i < n - 2 && s >= X_[i + 1]) ++i;
  const double h = X_[i + 1] - X_[i];
  const double a = X_[i + 1] - s, b = s - X_[i];
  return M_[i] * a * a * a / (6.0 * h) + M_[i + 1] * b * b * b / (6.0 * h) +
         (Y_[i] / h - M_[i] * h / 6.0) * a + (Y_[i + 1] / h - M_[i + 1] * h / 6.0) * b;
}

SplineMuscleTorques::SplineMuscleTorques(int rod, int n_control_points, double base_length,
                                         double torque_scale, int component, double max_rate,
                                         int n_elems, MuscleProfile profile)
    : rod_(rod), n_(n_control_points), component_(component), scale_(torque_scale),
      max_rate_(max_rate), profile_(profile) {
  require(n_control_points >= 2,
          "n_control_points: the not-a-knot spline needs >= 2 control points");
  require(component >= 0 && component <= 2,
          "component: must be 0 (normal), 1 (binormal) or 2 (tangent)");
  require(std::isfinite(torque_scale), "torque_scale: must be finite");
  require(max_rate > 0, "max_rate: must be > 0 (use inf for an immediate jump)");
  require(base_length > 0, "base_length: must be > 0");
  X_.resize(n_ + 2);
  for (int j = 0; j < n_ + 2; ++j) X_[j] = base_length * j / (n_ + 1);
  X_[n_ + 1] = base_length;
  Y_ = VecX::Zero(n_ + 2);
  target_ = VecX::Zero(n_);
  torque_ = VecX::Zero(n_elems);
  spline_.fit(X_, Y_);
}

void SplineMuscleTorques::set_inputs(const double* u) {
  for (int j = 0; j < n_; ++j) target_[j] = u[j];
}

void SplineMuscleTorques::reset() {
  Y_.setZero();
  target_.setZero();
  torque_.setZero();
  first_ = true;
}

void SplineMuscleTorques::apply(std::vector<Rod>& rods, double) {
  Rod& r = rods[rod_];
  bool changed = first_;
  for (int j = 0; j < n_ && !changed; ++j) changed = target_[j] != Y_[j + 1];
  if (changed) {
    first_ = false;
    for (int j = 0; j < n_; ++j) {
      const double d = target_[j] - Y_[j + 1];
      const double step = std::min(max_rate_, std::abs(d));
      Y_[j + 1] += (d > 0 ? 1.0 : (d < 0 ? -1.0 : 0.0)) * step;
    }
    spline_.fit(X_, Y_);
    const VecX& along = profile_ == MuscleProfile::Material ? r.rest_lengths : r.lengths;
    double s = 0.0;
    for (int k = 0; k < r.n_elems; ++k) {
      s += along[k];
      torque_[k] = scale_ * spline_(s);
    }
  }
  // One contiguous row of the (3, n_e) row-major field: a plain loop the compiler vectorises
  // (element access through the Eigen matrix is not).
  double* __restrict row =
      r.external_torques.data() + static_cast<Eigen::Index>(component_) * r.n_elems;
  const double* __restrict add = torque_.data();
  for (int k = 0; k < r.n_elems; ++k) row[k] += add[k];
}

void ActuatedUniformForce::apply(std::vector<Rod>& rods, double) {
  if (u_ == 0.0) return;
  Rod& r = rods[rod_];
  const Vec3 f = (scale_ * u_) * dir_ / static_cast<double>(r.n_elems);
  const int nn = r.n_nodes();
  for (int c = 0; c < 3; ++c) {  // one contiguous row per component (rod.hpp layout)
    double* row = r.external_forces.data() + c * nn;
    for (int i = 0; i < nn; ++i) row[i] += f[c];
    row[0] -= 0.5 * f[c];
    row[nn - 1] -= 0.5 * f[c];
  }
}

}  // namespace softkoop::rod
