// Implicit midpoint stepper of Cosserat rods and their joints (see implicit.hpp, docs/implicit.md).
#include "softkoop/rod/implicit.hpp"

#include <algorithm>
#include <cmath>
#include <set>
#include <sstream>
#include <typeinfo>

#include "softkoop/common/checks.hpp"
#include "softkoop/common/errors.hpp"
#include "softkoop/rod/damper.hpp"
#include "softkoop/rod/forcing.hpp"
#include "softkoop/rod/joint.hpp"
#include "softkoop/detail/rod_rotation_kernels.hpp"
#include "softkoop/rod/implicit_convergence.hpp"
#include "softkoop/rod/implicit_stage_rotation.hpp"

namespace softkoop::rod {

namespace {

// Threshold of the sparse LU's row interchanges: the mass-scaled Jacobian is nearly symmetric
// positive definite, for which elimination without interchanges is stable; 0.1 (the usual
// threshold of sparse LU codes) still guards against a small pivot.
constexpr double kPivotThreshold = 0.1;
// Smallest error-reduction factor the Newton stopping test assumes (ImplicitMidpoint::newton).
constexpr double kEtaFloor = 0.1;
// Costs for the Jacobian refresh rule (ImplicitMidpoint::note_iterations), in residual
// evaluations: kIterationCost is a Newton iteration (a residual, a block-tridiagonal solve and
// the loop's vector operations), kFactorCost a block-tridiagonal factorisation of the band.
// Both are measured costs (benchmarks/results/implicit.md has the measurements).
constexpr double kIterationCost = 1.3;
constexpr double kFactorCost = 10.0;
// Iterations of one step after which the sparse path refreshes its factor.
constexpr int kSparseRefreshIterations = 4;

// The core forcings read at most the state of the node/element they act on (and time and
// inputs), so they keep the Jacobian banded and evaluate correctly at the midpoint state.
bool is_local_forcing(const Interaction& obj) {
  return dynamic_cast<const GravityForces*>(&obj) || dynamic_cast<const UniformForces*>(&obj) ||
         dynamic_cast<const UniformTorques*>(&obj) || dynamic_cast<const EndpointForces*>(&obj) ||
         dynamic_cast<const MuscleTorques*>(&obj) ||
         dynamic_cast<const SplineMuscleTorques*>(&obj) ||
         dynamic_cast<const ActuatedUniformForce*>(&obj);
}

// The joints whose force and couple read the state at their two ends only (joint.hpp); exact
// types, so that a subclass with other terms is refused rather than mis-patterned.
const FreeJoint* as_supported_joint(const Interaction& obj) {
  const auto& t = typeid(obj);
  if (t == typeid(FreeJoint) || t == typeid(HingeJoint) || t == typeid(FixedJoint))
    return static_cast<const FreeJoint*>(&obj);
  return nullptr;
}

}  // namespace

void check_implicit_support(const RodSystem& sys) {
  require(sys.finalized(), "implicit stepper: the system must be finalized");
  require(sys.n_rods() >= 1, "implicit stepper: the system has no rods; add a rod first");
  if (!sys.bodies().empty())
    throw NotImplemented(
        "stepper='implicit': free rigid bodies are not supported; use stepper='PositionVerlet'");
  for (const auto& obj : sys.interactions())
    if (!is_local_forcing(*obj) && !as_supported_joint(*obj))
      throw NotImplemented(
          "stepper='implicit': " + obj->name() +
          " is not supported (core forcings: gravity, uniform and endpoint forces, uniform and "
          "muscle torques; joints: FreeJoint, HingeJoint, FixedJoint); use "
          "stepper='PositionVerlet'");
  for (const auto& [r, d] : sys.dampers())
    if (!dynamic_cast<const AnalyticalLinearDamper*>(d.get()))
      throw NotImplemented("stepper='implicit': the damper on rod " + std::to_string(r) +
                           " is not an AnalyticalLinearDamper; use stepper='PositionVerlet'");
}

ImplicitMidpoint::ImplicitMidpoint(RodSystem& sys, const ImplicitOptions& opt)
    : sys_(sys), opt_(opt), convergence_(kEtaFloor, std::max(1, opt.max_newton)) {
  check_implicit_support(sys);
  require(opt.rtol >= 0 && opt.atol > 0,
          "implicit stepper: tolerances must be rtol >= 0, atol > 0");
  require(opt.max_newton >= 1, "implicit stepper: max_newton must be >= 1");
  require(opt.min_dt_fraction > 0 && opt.min_dt_fraction <= 1,
          "implicit stepper: min_dt_fraction must be in (0, 1]");
  require(opt.rosenbrock_refresh >= 1, "implicit stepper: rosenbrock_refresh must be >= 1");
  require(opt.rosenbrock_atol_q > 0 && opt.rosenbrock_atol_p > 0 && opt.rosenbrock_rtol >= 0,
          "implicit stepper: Rosenbrock tolerances must be atol_q > 0, atol_p > 0, rtol >= 0");
  for (int ri = 0; ri < sys.n_rods(); ++ri) {
    const Rod& rod = sys.rods()[ri];
    Block b;
    b.rod = ri;
    b.off = n_;
    b.ne = rod.n_elems;
    b.nn = b.ne + 1;
    b.cv = VecX::Zero(b.nn);
    b.cw = Field3::Zero(3, b.ne);
    b.cw_e = Field3::Zero(3, b.ne);
    n_ += 6 * b.ne + 3;
    if (stage_scratch_.size() < 5 * static_cast<std::size_t>(b.ne))
      stage_scratch_.assign(5 * b.ne, 0.0);
    blocks_.push_back(std::move(b));
  }
  for (const auto& [r, d] : sys.dampers()) {
    Block& b = blocks_[r];
    static_cast<const AnalyticalLinearDamper&>(*d).add_decay_rates(sys.rods()[r], b.cv, b.cw,
                                                                   b.cw_e);
  }
  for (auto* v : {&z_, &z_prev_, &z_prev2_, &norm_weight_, &r_, &dz_, &zp_, &rp_, &rm_, &rate0_,
                  &row_weight_, &row_scale_, &col_scale_})
    v->assign(n_, 0.0);
  // Rows of G scaled by the node mass / element inertia: W·∂G/∂z ≈ M + (h²/4)·K is then close
  // to symmetric positive definite (K the stiffness), so the LU rarely needs a row interchange
  // and keeps its upper bandwidth. The Newton step does not change: W·G = 0 has the same roots.
  for (const Block& b : blocks_) {
    const Rod& rod = sys.rods()[b.rod];
    for (int i = 0; i < b.nn; ++i)
      for (int c = 0; c < 3; ++c) row_weight_[b.off + 6 * i + c] = rod.mass[i];
    for (int k = 0; k < b.ne; ++k)
      for (int c = 0; c < 3; ++c)
        row_weight_[b.off + 6 * k + 3 + c] =
            rod.diagonal_ ? rod.J_diag(c, k) : rod.mass_moi[k](c, c);
  }
  // Rates a constraint zeroes: their unknowns are pinned to 0 (G_j = z_j), since the midpoint
  // state ignores them; left free they would solve to h·a of a clamped node, a large number
  // whose round-off would set the Newton floor. Found by constraining rates of all ones.
  fixed_.assign(n_, 0);
  free_.assign(n_, 1.0);
  for (const Block& b : blocks_) {
    Rod& r = sys.rods()[b.rod];
    const Field3 v_keep = r.velocity, w_keep = r.omega;
    r.velocity.setOnes();
    r.omega.setOnes();
    for (const auto& [ri, bc] : sys.constraints())
      if (ri == b.rod) bc->constrain_rates(r, sys.time());
    for (int i = 0; i < b.nn; ++i)
      for (int c = 0; c < 3; ++c) fixed_[b.off + 6 * i + c] = r.velocity(c, i) != 1.0;
    for (int k = 0; k < b.ne; ++k)
      for (int c = 0; c < 3; ++c) fixed_[b.off + 6 * k + 3 + c] = r.omega(c, k) != 1.0;
    for (int j = b.off; j < b.off + 6 * b.ne + 3; ++j) free_[j] = fixed_[j] ? 0.0 : 1.0;
    r.velocity = v_keep;
    r.omega = w_keep;
  }
  bool joints = false;
  for (const auto& obj : sys.interactions()) joints = joints || as_supported_joint(*obj);
  sparse_ = sys.n_rods() > 1 || joints;
  if (opt_.integrator == ImplicitOptions::Integrator::RosenbrockW && sparse_)
    throw NotImplemented(
        "integrator='rosenbrock': several rods or joints are not supported (lone rods only); "
        "use integrator='midpoint'");
  if (sparse_) build_sparse_pattern();
}

void ImplicitMidpoint::build_sparse_pattern() {
  std::vector<std::set<int>> cols(n_);
  // each rod's band
  for (const Block& b : blocks_) {
    const int nb = 6 * b.ne + 3;
    for (int j = 0; j < nb; ++j)
      for (int i = std::max(0, j - kHalfBand); i <= std::min(nb - 1, j + kHalfBand); ++i)
        cols[b.off + j].insert(b.off + i);
  }
  // every joint couples all unknowns of its two ends (Δv of the node, Δω of the element)
  for (const auto& obj : sys_.interactions()) {
    const FreeJoint* jt = as_supported_joint(*obj);
    if (!jt) continue;
    std::vector<int> u;
    for (const JointEnd* e : {&jt->first(), &jt->second()}) {
      const int off = blocks_[e->rod].off;
      for (int c = 0; c < 3; ++c) {
        u.push_back(off + 6 * e->node + c);
        u.push_back(off + 6 * e->elem + 3 + c);
      }
    }
    for (int j : u)
      for (int i : u) cols[j].insert(i);
  }
  col_rows_.assign(n_, {});
  std::vector<Eigen::Triplet<double>> trip;
  for (int j = 0; j < n_; ++j) {
    col_rows_[j].assign(cols[j].begin(), cols[j].end());
    for (int i : col_rows_[j]) trip.emplace_back(i, j, 0.0);
  }
  sjac_.resize(n_, n_);
  sjac_.setFromTriplets(trip.begin(), trip.end());
  sjac_.makeCompressed();
  // Greedy distance-2 colouring: two columns share a colour only if no row holds both, so
  // each residual row sees at most one perturbed unknown of a colour. The pattern is
  // symmetric, so the columns of row i are col_rows_[i].
  std::vector<int> colour(n_, -1), seen;
  for (int j = 0; j < n_; ++j) {
    seen.assign(colours_.size() + 1, -1);
    for (int i : col_rows_[j])
      for (int k : col_rows_[i])
        if (colour[k] >= 0) seen[colour[k]] = j;
    int c = 0;
    while (seen[c] == j) ++c;
    if (c == static_cast<int>(colours_.size())) colours_.emplace_back();
    colour[j] = c;
    colours_[c].push_back(j);
  }
}

void ImplicitMidpoint::set_base() {
  for (Block& b : blocks_) {
    const Rod& rod = sys_.rods()[b.rod];
    b.x0 = rod.position;
    b.v0 = rod.velocity;
    b.w0 = rod.omega;
    b.q0 = rod.director;
    for (int i = 0; i < b.nn; ++i)
      for (int c = 0; c < 3; ++c) rate0_[b.off + 6 * i + c] = rod.velocity(c, i);
    for (int k = 0; k < b.ne; ++k)
      for (int c = 0; c < 3; ++c) rate0_[b.off + 6 * k + 3 + c] = rod.omega(c, k);
  }
}

void ImplicitMidpoint::place_state(const double* z_all, double h, double s) {
  // x = x₀ + (s·h)·v_m, Q = R(s·h·ω_m)·Q₀ and rates v₀ + s·Δv, ω₀ + s·Δω: s = 1/2 is the
  // midpoint, s = 1 the end of the step (v_m = v₀ + Δv/2, ω_m = ω₀ + Δω/2 in both). The
  // rotation is rotate_stage (vectorised for the stages' large angles), written straight from
  // Q₀ into the rod, and the positions straight from x₀, so the state is built in one pass.
  const double sh = s * h;
  for (const Block& b : blocks_) {
    Rod& rod = sys_.rods()[b.rod];
    const double* z = z_all + b.off;
    double* wm = stage_scratch_.data();  // ω_m, 3 rows of ne
    // Field3 is row-major (one row per component): the loops run along the rows
    for (int c = 0; c < 3; ++c) {
      const double* v0 = b.v0.data() + c * b.nn;
      const double* x0 = b.x0.data() + c * b.nn;
      double* x = rod.position.data() + c * b.nn;
      double* v = rod.velocity.data() + c * b.nn;
      for (int i = 0; i < b.nn; ++i) {
        const double dv = z[6 * i + c];
        x[i] = x0[i] + sh * (v0[i] + 0.5 * dv);
        v[i] = v0[i] + s * dv;
      }
      const double* w0 = b.w0.data() + c * b.ne;
      double* w = rod.omega.data() + c * b.ne;
      for (int k = 0; k < b.ne; ++k) {
        const double dw = z[6 * k + 3 + c];
        wm[c * b.ne + k] = w0[k] + 0.5 * dw;
        w[k] = w0[k] + s * dw;
      }
    }
    rotate_stage(b.q0.data(), wm, b.ne, sh, rod.director.data(), wm + 3 * b.ne);
  }
  const double t = sys_.time() + s * h;
  for (const auto& [r, bc] : sys_.constraints()) {
    Rod& rod = sys_.rods()[r];
    bc->constrain_values(rod, t);
    bc->constrain_rates(rod, t);
  }
}

void ImplicitMidpoint::residual(const double* z_all, double h, double* r_all) {
  ++stats_.residuals;
  place_state(z_all, h, 0.5);
  accelerations(sys_.time() + 0.5 * h, r_all);
  // G_j = z_j on pinned unknowns (free_ 0; their accelerations are finite for any finite
  // state, and a non-finite one is divergence either way), z_j − h·a_j on the others
  const double* free = free_.data();
  for (int j = 0; j < n_; ++j) r_all[j] = z_all[j] - (h * free[j]) * r_all[j];
}

void ImplicitMidpoint::accelerations(double t, double* a_all) {
  for (Rod& rod : sys_.rods()) {
    rod.zero_external();
    rod.compute_internal_forces_and_torques(nullptr, true, false);
  }
  // forcings and joints (a joint adds to both of its rods)
  for (const auto& obj : sys_.interactions()) obj->apply(sys_.rods(), t);
  for (const Block& b : blocks_) {
    const Rod& rod = sys_.rods()[b.rod];
    double* a = a_all + b.off;
    // Field3 rows are components: loops along them, writing the interleaved unknowns
    for (int c = 0; c < 3; ++c) {
      const double* fi = rod.internal_forces.data() + c * b.nn;
      const double* fe = rod.external_forces.data() + c * b.nn;
      const double* v = rod.velocity.data() + c * b.nn;
      for (int i = 0; i < b.nn; ++i)
        a[6 * i + c] = (fi[i] + fe[i]) * rod.inv_mass[i] - b.cv[i] * v[i];
    }
    if (rod.diagonal_) {
      for (int c = 0; c < 3; ++c) {
        const double* ti = rod.internal_torques.data() + c * b.ne;
        const double* te = rod.external_torques.data() + c * b.ne;
        const double* jinv = rod.Jinv_diag.data() + c * b.ne;
        const double* w = rod.omega.data() + c * b.ne;
        const double* cw = b.cw.data() + c * b.ne;
        const double* cwe = b.cw_e.data() + c * b.ne;
        for (int k = 0; k < b.ne; ++k) {
          const double e = rod.dilatation[k];
          a[6 * k + 3 + c] = (jinv[k] * (ti[k] + te[k])) * e - (cw[k] + e * cwe[k]) * w[k];
        }
      }
      continue;
    }
    for (int k = 0; k < b.ne; ++k) {
      const Vec3 tq = rod.internal_torques.col(k) + rod.external_torques.col(k);
      const double e = rod.dilatation[k];
      const Vec3 jt = matvec(rod.inv_mass_moi[k], tq);
      for (int c = 0; c < 3; ++c)
        a[6 * k + 3 + c] = jt[c] * e - (b.cw(c, k) + e * b.cw_e(c, k)) * rod.omega(c, k);
    }
  }
}

void ImplicitMidpoint::jacobian(const double* z, double h, linalg::BandedLU& jac) {
  require(!sparse_,
          "implicit stepper: the banded Jacobian is that of a lone rod without joints; use "
          "sparse_jacobian");
  if (jac.size() != n_ || jac.lower() != kHalfBand || jac.upper() != kHalfBand)
    jac.resize(n_, kHalfBand, kHalfBand);
  else
    jac.set_zero();
  ++stats_.jacobians;
  // Colour c perturbs every unknown j ≡ c (mod kColours): two of them are further apart than
  // the band is wide, so each residual row sees at most one perturbed unknown.
  std::vector<double>& step = dz_;
  residual(z, h, rm_.data());
  for (int colour = 0; colour < std::min(kColours, n_); ++colour) {
    std::copy(z, z + n_, zp_.begin());
    for (int j = colour; j < n_; j += kColours) {
      step[j] = ImplicitMidpoint::kFdStep * (1.0 + std::abs(z[j]));
      zp_[j] = z[j] + step[j];
    }
    residual(zp_.data(), h, rp_.data());
    for (int j = colour; j < n_; j += kColours) {
      const int lo = std::max(0, j - kHalfBand), hi = std::min(n_ - 1, j + kHalfBand);
      const double inv = 1.0 / step[j];
      for (int i = lo; i <= hi; ++i) jac.at(i, j) = (rp_[i] - rm_[i]) * inv;
    }
  }
}

void ImplicitMidpoint::sparse_fill(const double* z, double h) {
  ++stats_.jacobians;
  double* val = sjac_.valuePtr();
  const auto* outer = sjac_.outerIndexPtr();
  std::vector<double>& step = dz_;
  residual(z, h, rm_.data());
  for (const std::vector<int>& cols : colours_) {
    std::copy(z, z + n_, zp_.begin());
    for (int j : cols) {
      step[j] = ImplicitMidpoint::kFdStep * (1.0 + std::abs(z[j]));
      zp_[j] = z[j] + step[j];
    }
    residual(zp_.data(), h, rp_.data());
    for (int j : cols) {
      const double inv = 1.0 / step[j];
      const std::vector<int>& rows = col_rows_[j];
      for (std::size_t t = 0; t < rows.size(); ++t)
        val[outer[j] + t] = (rp_[rows[t]] - rm_[rows[t]]) * inv;
    }
  }
}

Eigen::SparseMatrix<double> ImplicitMidpoint::sparse_jacobian(const double* z, double h) {
  require(sparse_,
          "implicit stepper: a lone rod without joints has the banded Jacobian; use jacobian");
  sparse_fill(z, h);
  return sjac_;
}

void ImplicitMidpoint::equilibrate() {
  // Rows weighted by mass/inertia (row_weight_), then D·A·D with D = |diag|^(−1/2): Δv and Δω
  // columns have different units, and without the symmetric scaling the shear coupling of a
  // node to its elements (larger than the rotational diagonal by ~1/Δl) would force row
  // interchanges although the matrix is close to symmetric positive definite.
  if (sparse_) {
    double* val = sjac_.valuePtr();
    const auto* outer = sjac_.outerIndexPtr();
    for (int j = 0; j < n_; ++j) col_scale_[j] = 1.0;
    for (int j = 0; j < n_; ++j)
      for (auto t = outer[j]; t < outer[j + 1]; ++t) {
        const int i = col_rows_[j][t - outer[j]];
        val[t] *= row_weight_[i];
        if (i == j) {
          const double d = std::abs(val[t]);
          col_scale_[j] = d > 0 && std::isfinite(d) ? 1.0 / std::sqrt(d) : 1.0;
        }
      }
    for (int j = 0; j < n_; ++j)
      for (auto t = outer[j]; t < outer[j + 1]; ++t)
        val[t] *= col_scale_[col_rows_[j][t - outer[j]]] * col_scale_[j];
    for (int i = 0; i < n_; ++i) row_scale_[i] = row_weight_[i] * col_scale_[i];
    return;
  }
  for (int i = 0; i < n_; ++i)
    for (int j = std::max(0, i - kHalfBand); j <= std::min(n_ - 1, i + kHalfBand); ++j)
      jac_.at(i, j) *= row_weight_[i];
  for (int i = 0; i < n_; ++i) {
    const double d = std::abs(jac_.at(i, i));
    col_scale_[i] = d > 0 && std::isfinite(d) ? 1.0 / std::sqrt(d) : 1.0;
  }
  for (int i = 0; i < n_; ++i) {
    for (int j = std::max(0, i - kHalfBand); j <= std::min(n_ - 1, i + kHalfBand); ++j)
      jac_.at(i, j) *= col_scale_[i] * col_scale_[j];
    row_scale_[i] = row_weight_[i] * col_scale_[i];
  }
}

bool ImplicitMidpoint::factor() {
  if (!sparse_) return jac_lu_.factor(jac_);
  for (int t = 0; t < sjac_.nonZeros(); ++t)
    if (!std::isfinite(sjac_.valuePtr()[t])) return false;
  if (!slu_analysed_) {
    // prefer diagonal pivots, as the banded path's threshold does: the scaled matrix is close
    // to symmetric positive definite, and fewer interchanges keep the fill of the LU low
    slu_.setPivotThreshold(kPivotThreshold);
    slu_.analyzePattern(sjac_);
    slu_analysed_ = true;
  }
  slu_.factorize(sjac_);
  return slu_.info() == Eigen::Success;
}

void ImplicitMidpoint::solve(double* b) {
  if (!sparse_) {
    jac_lu_.solve(b);
    return;
  }
  Eigen::Map<Eigen::VectorXd> rhs(b, n_);
  const Eigen::VectorXd x = slu_.solve(rhs);
  rhs = x;
}

void ImplicitMidpoint::write_end_state(const double* z, double h) { place_state(z, h, 1.0); }

void ImplicitMidpoint::set_norm_weights() {
  // 1/(atol + rtol·|rate at the end of the step|) with the predictor's end rate v₀ + Δv or
  // ω₀ + Δω, once per attempt: the iterates change it by rtol·|z − z_predicted|, a fraction
  // rtol/atol · |z − z_predicted| (1e-3 per m/s or rad/s at the defaults) of the tolerance,
  // and a division per unknown and iteration cost as much as the rest of the update's pass.
  const double atol = opt_.atol, rtol = opt_.rtol;
  for (int j = 0; j < n_; ++j) norm_weight_[j] = 1.0 / (atol + rtol * std::abs(rate0_[j] + z_[j]));
}

bool ImplicitMidpoint::newton_rhs(bool rotated) {
  // dz = −W·r (W the row scaling of the factor: row_scale_), co-rotated: −W·Tᵀ·r, node by node
  // (Tᵀ on each rotated node's Δv block). A non-finite residual is divergence, not convergence:
  // its sum is tested (a NaN or inf entry carries into it; a comparison of entries would skip a
  // NaN), in the same pass.
  const double* r = r_.data();
  const double* rs = row_scale_.data();
  double* dz = dz_.data();
  double sum[4] = {0.0, 0.0, 0.0, 0.0};
  if (!rotated) {
    int j = 0;
    for (; j + 4 <= n_; j += 4)
      for (int t = 0; t < 4; ++t) {
        sum[t] += std::abs(r[j + t]);
        dz[j + t] = -rs[j + t] * r[j + t];
      }
    for (; j < n_; ++j) {
      sum[0] += std::abs(r[j]);
      dz[j] = -rs[j] * r[j];
    }
    return std::isfinite((sum[0] + sum[1]) + (sum[2] + sum[3]));
  }
  const Block& b = blocks_[0];
  const double* R = rot_.data();
  for (int i = 0; i < b.nn; ++i, R += 9) {
    const int j = b.off + 6 * i;
    const double r0 = r[j], r1 = r[j + 1], r2 = r[j + 2];
    sum[0] += std::abs(r0) + std::abs(r1) + std::abs(r2);
    if (rot_node_[i]) {
      // (Tᵀ·x)_a = Σ_c R(c, a)·x_c
      for (int a = 0; a < 3; ++a)
        dz[j + a] = -(R[a] * r0 + R[a + 3] * r1 + R[a + 6] * r2) * rs[j + a];
    } else {
      for (int a = 0; a < 3; ++a) dz[j + a] = -rs[j + a] * r[j + a];
    }
    if (i < b.ne)
      for (int a = 3; a < 6; ++a) {
        sum[1] += std::abs(r[j + a]);
        dz[j + a] = -rs[j + a] * r[j + a];
      }
  }
  return std::isfinite(sum[0] + sum[1]);
}

double ImplicitMidpoint::newton_update(bool rotated) {
  // δ = D·dz (D the column scaling, col_scale_), co-rotated T·D·dz; z += δ; returns
  // max_j |δ_j|·w_j (set_norm_weights), +inf if not finite. One pass, with partial maxima (so
  // that the loop is not one serial chain of comparisons) and sums (which carry a NaN that a
  // comparison would drop).
  double* z = z_.data();
  const double* dz = dz_.data();
  const double* cs = col_scale_.data();
  const double* w = norm_weight_.data();
  double m[4] = {0.0, 0.0, 0.0, 0.0}, sum[4] = {0.0, 0.0, 0.0, 0.0};
  auto entry = [&](int j, double d, int t) {
    z[j] += d;
    const double q = std::abs(d) * w[j];
    m[t] = std::max(m[t], q);
    sum[t] += q;
  };
  if (!rotated) {
    int j = 0;
    for (; j + 4 <= n_; j += 4)
      for (int t = 0; t < 4; ++t) entry(j + t, dz[j + t] * cs[j + t], t);
    for (; j < n_; ++j) entry(j, dz[j] * cs[j], 0);
  } else {
    const Block& b = blocks_[0];
    const double* R = rot_.data();
    for (int i = 0; i < b.nn; ++i, R += 9) {
      const int j = b.off + 6 * i;
      const double d0 = dz[j] * cs[j], d1 = dz[j + 1] * cs[j + 1], d2 = dz[j + 2] * cs[j + 2];
      if (rot_node_[i]) {
        // (T·x)_a = Σ_c R(a, c)·x_c
        for (int a = 0; a < 3; ++a)
          entry(j + a, R[3 * a] * d0 + R[3 * a + 1] * d1 + R[3 * a + 2] * d2, a);
      } else {
        entry(j, d0, 0);
        entry(j + 1, d1, 1);
        entry(j + 2, d2, 2);
      }
      if (i < b.ne)
        for (int a = 3; a < 6; ++a) entry(j + a, dz[j + a] * cs[j + a], a - 3);
    }
  }
  if (!std::isfinite((sum[0] + sum[1]) + (sum[2] + sum[3])))
    return std::numeric_limits<double>::infinity();
  return std::max(std::max(m[0], m[1]), std::max(m[2], m[3]));
}

void ImplicitMidpoint::record_worst_residual() {
  // the unknown of the largest |residual| (a NaN one if any), for the divergence message
  last_residual_ = 0.0;
  for (int j = 0; j < n_; ++j)
    if (!(std::abs(r_[j]) <= last_residual_)) {
      last_residual_ = std::abs(r_[j]);
      worst_row_ = j;
      if (std::isnan(last_residual_)) break;
    }
}

bool ImplicitMidpoint::newton(double h, bool fresh) {
  // A stale factor is given up (and the attempt redone with a fresh one) once its rate predicts
  // more iterations than a fresh Jacobian costs; a fresh one is carried on up to the cap, since
  // the alternative, a halved step, costs a Jacobian at the new size and two steps' iterations.
  // The sparse path's Jacobian costs mostly its factorisation: there a stale factor is allowed
  // the cap as well.
  const int allowance =
      fresh || sparse_
          ? opt_.max_newton
          : std::min(opt_.max_newton,
                     static_cast<int>((kColours + 1.0 + kFactorCost) / kIterationCost));
  convergence_.start();
  for (;;) {
    ++stats_.newton;
    residual(z_.data(), h, r_.data());
    const bool rotated = corotating();
    // J ≈ T·J_build·Tᵀ: δ = T·J_build⁻¹·Tᵀ·(−r), the rotations once per step (the elements
    // turn far less within a step's iterations than between the steps a factor serves)
    if (rotated && convergence_.iterations() == 0) update_corotation();
    if (!newton_rhs(rotated)) {
      record_worst_residual();
      return false;
    }
    solve(dz_.data());
    // The rate test (implicit_convergence.hpp): converged when the error the observed rate
    // leaves is within tolerance, failed when the rate is >= 1 or predicts more iterations than
    // the allowance; a non-finite update norm is a failure.
    switch (convergence_.judge(newton_update(rotated), allowance)) {
      case NewtonConvergence::Verdict::Converged:
        note_iterations(convergence_.iterations());
        return true;
      case NewtonConvergence::Verdict::Failed: record_worst_residual(); return false;
      case NewtonConvergence::Verdict::Continue: break;
    }
  }
}

bool ImplicitMidpoint::corotating() const {
  return opt_.corotated_jacobian && !sparse_ &&
         opt_.integrator == ImplicitOptions::Integrator::Midpoint;
}

void ImplicitMidpoint::note_jacobian_frame() {
  // The Jacobian's residuals were evaluated at (a perturbation of size kFdStep of) the
  // iterate's midpoint state, which the rod holds now.
  const Block& b = blocks_[0];
  jac_director_ = sys_.rods()[b.rod].director;
  if (rot_.empty()) {
    rot_.assign(9 * b.nn, 0.0);
    rot_node_.assign(b.nn, 0);
    for (int i = 0; i < b.nn; ++i)
      rot_node_[i] = !(fixed_[6 * i] || fixed_[6 * i + 1] || fixed_[6 * i + 2]);
  }
  for (int i = 0; i < b.nn; ++i)
    for (int a = 0; a < 9; ++a) rot_[9 * i + a] = a % 4 == 0 ? 1.0 : 0.0;
}

void ImplicitMidpoint::update_corotation() {
  // Element k's lab vectors turned by R_k = Q_kᵀ·Q_k,build since the build (a vector fixed in
  // the element, u = Qᵀ·u_local, goes from Q_buildᵀ·u_local to Q_kᵀ·u_local). Node i takes the
  // rotation of element i (the last node that of the last element): the Δv rows of a node are
  // dominated by the stretch and shear of its elements, which turn with them.
  const Block& b = blocks_[0];
  const Rod& rod = sys_.rods()[b.rod];
  const int ne = b.ne;
  const double* Q = rod.director.data();
  const double* B = jac_director_.data();
  for (int i = 0; i < b.nn; ++i) {
    if (!rot_node_[i]) continue;
    const int k = std::min(i, ne - 1);
    double* R = &rot_[9 * i];
    for (int a = 0; a < 3; ++a)
      for (int c = 0; c < 3; ++c) {
        // R(a, c) = Σ_m Q(m, a)·B(m, c)
        double sum = 0.0;
        for (int m = 0; m < 3; ++m) sum += Q[(3 * m + a) * ne + k] * B[(3 * m + c) * ne + k];
        R[3 * a + c] = sum;
      }
  }
}

void ImplicitMidpoint::note_iterations(int iterations) {
  // A fresh Jacobian costs its residuals and a factorisation; an aged one costs the extra
  // iterations it needs. How many iterations a step takes is set mostly by the predictor's
  // error (the rod's fast modes make z change from step to step), which a fresh Jacobian does
  // not reduce: so the extra iterations are counted against those of the first step with the
  // factor, and the factor is refreshed once they add up to the cost of a new one (the
  // break-even rule of rent-or-buy; a failed attempt also refreshes it). Neither the count of
  // one step nor the contraction of one iteration is a guide: the former is high on every step
  // of a fast-moving rod, the latter alternates as components lead the max norm.
  //
  // The sparse path's fresh Jacobian costs mostly its sparse LU factorisation, not its
  // residuals, and far more than its solves: there the factor is kept until a step needs
  // kSparseRefreshIterations or more iterations.
  if (sparse_) {
    if (iterations >= kSparseRefreshIterations) jac_valid_ = false;
    return;
  }
  if (base_iterations_ < 0) {
    base_iterations_ = iterations;
    return;
  }
  excess_iterations_ += std::max(0, iterations - base_iterations_);
  if (excess_iterations_ * kIterationCost >= kColours + 1.0 + kFactorCost) jac_valid_ = false;
}

void ImplicitMidpoint::predict(double h) {
  // The mean of the last two steps' z when both had this step's size, else the last z scaled
  // by the step ratio. The midpoint rule neither damps nor resolves the modes far above 1/h
  // (|R(∞)| = 1): they turn z by up to half a period per step, and a mode near the step's
  // Nyquist rate flips sign from step to step. Against such a mode the last z is off by twice
  // its amplitude, the mean of the last two by at most its amplitude, while both follow the
  // resolved motion to first order (docs/implicit.md, "Predictor").
  const bool same = h_prev_ > 0 && h_prev2_ > 0 && std::abs(h_prev_ - h) <= 1e-9 * h &&
                    std::abs(h_prev2_ - h) <= 1e-9 * h;
  if (same) {
    for (int j = 0; j < n_; ++j) z_[j] = 0.5 * (z_prev_[j] + z_prev2_[j]);
    return;
  }
  const double s = h_prev_ > 0 ? h / h_prev_ : 0.0;
  for (int j = 0; j < n_; ++j) z_[j] = s * z_prev_[j];
}

bool ImplicitMidpoint::attempt(double h) {
  predict(h);
  set_norm_weights();
  for (int pass = 0; pass < 2; ++pass) {
    bool fresh = false;
    // The factor stays valid for the same step size; "same" up to round-off, since the last
    // step of an advance() is the remaining span, which differs from dt by a few ulps.
    if (!jac_valid_ || std::abs(jac_h_ - h) > 1e-9 * h) {
      if (sparse_)
        sparse_fill(z_.data(), h);
      else
        jacobian(z_.data(), h, jac_);
      equilibrate();
      jac_valid_ = factor();
      jac_h_ = h;
      if (corotating()) note_jacobian_frame();
      fresh = true;
      base_iterations_ = -1;
      excess_iterations_ = 0;
      if (!jac_valid_) {
        // a Jacobian that cannot be factored (non-finite entries, singular): record where the
        // residual at the predictor is largest, for the divergence message
        residual(z_.data(), h, r_.data());
        record_worst_residual();
        return false;
      }
    }
    if (newton(h, fresh)) {
      write_end_state(z_.data(), h);
      z_prev2_.swap(z_prev_);
      h_prev2_ = h_prev_;
      z_prev_ = z_;
      h_prev_ = h;
      return true;
    }
    if (fresh) return false;
    jac_valid_ = false;  // a stale Jacobian failed: retry once with a fresh one
    predict(h);
    set_norm_weights();
  }
  return false;
}

void ImplicitMidpoint::advance(double span, double dt) {
  require(std::isfinite(span) && span >= 0, "span: must be finite and >= 0");
  require(std::isfinite(dt) && dt > 0, "dt: must be finite and > 0");
  if (opt_.integrator == ImplicitOptions::Integrator::RosenbrockW) {
    rosenbrock_advance(span, dt);
    return;
  }
  if (!(h_ > 0) || h_ > dt) h_ = dt;
  const double t_start = sys_.time(), t_end = t_start + span;
  const double h_min = dt * opt_.min_dt_fraction;
  double remaining = span;
  while (remaining > 1e-9 * dt) {
    double h = std::min(h_, remaining);
    if (remaining - h < 1e-9 * dt) h = remaining;  // no sliver step at the end
    set_base();
    if (attempt(h)) {
      remaining -= h;
      accept_step(h, dt, t_end - remaining);
      continue;
    }
    ++stats_.rejected;
    restore_base();  // an attempt leaves the rod at its last midpoint evaluation
    h_ = 0.5 * h;
    since_shrink_ = 0;
    jac_valid_ = false;
    if (h_ < h_min) {
      // the rod of the largest residual entry
      int bad = 0;
      for (const Block& b : blocks_)
        if (worst_row_ >= b.off) bad = b.rod;
      std::ostringstream os;
      os << "implicit stepper: Newton iteration did not converge on rod " << bad;
      if (!sys_.rod_name(bad).empty()) os << " ('" << sys_.rod_name(bad) << "')";
      os << " at t = " << sys_.time() << " s even with the minimum step " << h_min
         << " s (max |residual| = " << last_residual_
         << "); the state may have diverged: check the forcing magnitudes, or lower dt";
      throw SimulationDiverged(os.str(), sys_.step_count(), sys_.time(), bad);
    }
  }
  sys_.set_time(t_end);
}

void ImplicitMidpoint::accept_step(double h, double dt, double t) {
  ++stats_.steps;
  stats_.min_dt = stats_.min_dt > 0 ? std::min(stats_.min_dt, h) : h;
  sys_.set_time(t);
  sys_.set_step_count(sys_.step_count() + 1);
  if (h_ < dt && ++since_shrink_ >= opt_.grow_after) {
    h_ = std::min(dt, 2.0 * h_);
    since_shrink_ = 0;
  }
}

void ImplicitMidpoint::restore_base() {
  for (const Block& b : blocks_) {
    Rod& rod = sys_.rods()[b.rod];
    rod.position = b.x0;
    rod.velocity = b.v0;
    rod.omega = b.w0;
    rod.director = b.q0;
  }
}

void ImplicitMidpoint::refresh_workspace() {
  for (Rod& rod : sys_.rods()) {
    rod.zero_external();
    rod.compute_internal_forces_and_torques(nullptr, true, false);
  }
}

}  // namespace softkoop::rod
