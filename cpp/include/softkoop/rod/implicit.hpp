#pragma once
// Implicit midpoint integrator of Cosserat rods (docs/implicit.md), on the same
// discrete model as the explicit steppers: the residual is built from Rod's internal forces
// and couples, the system's forcings, constraints and dampers (a damper's per-step decay
// factors enter as the continuous decay rates they are the exact solution of).
//
// One step of size h from (x₀, v₀, Q₀, ω₀), unknowns z = (Δv per node, Δω per element):
//   v_m = v₀ + Δv/2,  ω_m = ω₀ + Δω/2,  x_m = x₀ + (h/2) v_m,  Q_m = R((h/2) ω_m) Q₀
//   Δv = h [a(m) − c_v ⊙ v_m],   Δω = h [α(m) − c_ω ⊙ ω_m]
//   x₁ = x₀ + h v_m,  Q₁ = R(h ω_m) Q₀,  v₁ = v₀ + Δv,  ω₁ = ω₀ + Δω
// with a = (F_int + F_ext)/m and α = e J⁻¹(τ_int + C_ext) evaluated at the midpoint state and
// R the Rodrigues rotation of the explicit engine (kernels.hpp rotate_in_place). The scheme is
// second order, A-stable and symmetric. The nonlinear equations are solved by Newton's method
// with a coloured forward finite-difference Jacobian (the residual of a node or element depends
// on its neighbours only, so the Jacobian is banded and kl + ku + 1 colours suffice), factored
// as a block-tridiagonal matrix of 12 x 12 blocks (linalg::BandedBlockLU: the half bandwidth 11
// fits in one block) and reused across iterations and steps while it keeps converging; a lone
// rod's reused factor is applied co-rotated with the elements (ImplicitOptions::
// corotated_jacobian), so that it follows the rod's rotations.
//
// Unknowns are interleaved per node/element, [Δv_0, Δω_0, Δv_1, Δω_1, …, Δv_ne], 6 n_e + 3 of
// them per rod, which keeps the half bandwidth at 11; the rods' blocks follow each other in
// rod order. A lone rod without joints keeps the band. Several rods, or joints, couple the
// joined nodes and elements across the blocks: the Jacobian's pattern is then each rod's band
// plus a dense block over the unknowns of the two ends of every joint (the joint's force and
// couple read the positions, rates and directors at both ends only), the finite differences
// are coloured by a greedy distance-2 colouring of that pattern, and the matrix is factored by
// Eigen's sparse LU (supernodal, COLAMD ordering, threshold pivoting preferring the diagonal).

#include <Eigen/SparseCore>
#include <Eigen/SparseLU>
#include <string>
#include <vector>

#include "softkoop/linalg/banded_block_lu.hpp"
#include "softkoop/linalg/banded_lu.hpp"
#include "softkoop/rod/implicit_convergence.hpp"
#include "softkoop/rod/system.hpp"

namespace softkoop::rod {

/// Tuning of the implicit stepper. Tolerances are on the Newton update of Δv [m/s] and Δω
/// [rad/s], in the norm max_j |δ_j| / (atol + rtol·|rate_j at the end of the step|) (the rate
/// the attempt's predictor gives), which the rate test of rod/implicit_convergence.hpp drives
/// below 1. The
/// Newton error left, at most about atol per step, moves a node by h·atol/2 per step; atol is
/// chosen well below the midpoint rule's own error at the steps the stepper is meant for and
/// well above the round-off floor of the updates (docs/implicit.md).
struct ImplicitOptions {
  /// Midpoint: the implicit midpoint rule solved by Newton's method (above). RosenbrockW: the
  /// linearly implicit two-stage W-method ROS2 (rod/implicit_rosenbrock.cpp): two acceleration
  /// evaluations and two banded solves per step with a reused matrix, steps of dt under the
  /// error control below (halved on failure, grown back after grow_after accepted steps), lone
  /// rods without joints only.
  enum class Integrator { Midpoint, RosenbrockW };
  Integrator integrator = Integrator::Midpoint;
  /// RosenbrockW: steps between refreshes of its matrix (ROS2 is second order whatever the
  /// matrix, so the matrix only needs to be close enough to the Jacobian for stability).
  int rosenbrock_refresh = 10;
  /// RosenbrockW error control (docs/implicit.md "Error control"): the step's error estimate
  /// is the difference to ROS2's embedded first-order solution yₙ + h·k₁, filtered by the
  /// step's matrix ((I − γhW)⁻¹, so that the stiff modes W damps do not count), in a weighted RMS
  /// norm with weights atol + rtol·|y| per entry: rosenbrock_atol_q on positions [m] and
  /// rotation increments [rad], rosenbrock_atol_p on velocities [m/s] and angular velocities
  /// [rad/s], rosenbrock_rtol relative to the larger of the entry at the start and at the end
  /// of the step (rotation increments: atol only). A step whose norm exceeds 1 is redone with a
  /// fresh matrix, then halved (down to dt·min_dt_fraction). The estimate is of the first-order
  /// solution, so the tolerances bound a stability failure of the stale matrix rather than the
  /// second-order result's accuracy.
  double rosenbrock_atol_q = 2e-4;
  double rosenbrock_atol_p = 2e-1;
  double rosenbrock_rtol = 2e-2;
  /// Midpoint, lone rods: reuse the factored Jacobian co-rotated with the elements (solve with
  /// T·J⁻¹·Tᵀ, T the rotation of each node's element since the Jacobian was built,
  /// docs/implicit.md "Co-rotated reuse"), so that it stays close under large rotations.
  bool corotated_jacobian = true;
  double rtol = 1e-9;
  double atol = 1e-6;
  /// Hard cap of the iterations of one attempt. Within it an attempt fails on its observed
  /// contraction (rod/implicit_convergence.hpp): when it does not contract, or when the rate
  /// predicts more iterations than the cap leaves (a reused factor: than a fresh Jacobian
  /// costs, after which the attempt is redone with one).
  int max_newton = 30;
  double min_dt_fraction = 1.0 / 4096.0;  ///< smallest step, as a fraction of the nominal dt
  int grow_after = 4;                     ///< accepted steps at a reduced step before it is doubled
};

/// Counters of one stepper's life (reported by simulate).
struct ImplicitStats {
  long steps = 0;       ///< accepted steps
  long rejected = 0;    ///< attempts that failed (the step was then redone or halved)
  long newton = 0;      ///< Newton iterations, accepted and rejected attempts
  long jacobians = 0;   ///< Jacobian evaluations (each colours + 1 residuals)
  long residuals = 0;   ///< residual evaluations, Jacobians included
  double min_dt = 0.0;  ///< smallest accepted step [s] (0 before the first)
  double max_error = 0.0;  ///< RosenbrockW: largest error-estimate norm of an accepted step
};

/// Throws NotImplemented naming the first part of `sys` the implicit stepper does not support
/// (interactions other than the core forcings and FreeJoint/HingeJoint/FixedJoint, dampers
/// other than AnalyticalLinearDamper, front-end hooks).
void check_implicit_support(const RodSystem& sys);

class ImplicitMidpoint {
 public:
  static constexpr int kHalfBand = 11;
  // Colours of the coloured finite-difference Jacobian: unknowns of one colour are kColours
  // apart, further than the band is wide, so one residual per colour yields their columns.
  static constexpr int kColours = 2 * kHalfBand + 1;
  /// Relative step of the forward-difference Jacobian on the unknowns Δv [m/s] and Δω [rad/s]
  /// (column j is perturbed by kFdStep·(1 + |z_j|)). A forward difference costs one residual
  /// per colour, half a central one; its truncation error, of the order of kFdStep relative,
  /// only slows the simplified Newton iteration's contraction (the iteration converges to the
  /// root of G whatever the matrix), far less than the Jacobian's ageing between refreshes.
  static constexpr double kFdStep = 1e-7;

  /// `sys` must be finalized and pass check_implicit_support. The stepper keeps a reference.
  ImplicitMidpoint(RodSystem& sys, const ImplicitOptions& opt = {});

  /// Advance the system by `span` seconds with steps of at most `dt` (adaptive below it: a
  /// step whose Newton iteration fails is halved, down to dt·min_dt_fraction, and grown back
  /// after grow_after accepted steps). Throws SimulationDiverged naming the time, rod and
  /// residual when even the smallest step fails.
  void advance(double span, double dt);
  /// Recompute the rod's internal forces and workspace at its current state (after advance the
  /// workspace is that of the last midpoint evaluation).
  void refresh_workspace();

  const ImplicitStats& stats() const { return stats_; }
  const RodSystem& system() const { return sys_; }
  int n_unknowns() const { return n_; }

  // ---- exposed for tests ----
  /// Store the current state as the step's start state (x₀, v₀, Q₀, ω₀).
  void set_base();
  /// Residual G(z) = z − h·[accelerations − damping] at the midpoint built from z (size n).
  /// Leaves the rod at the midpoint state.
  void residual(const double* z, double h, double* r);
  /// The coloured forward-difference Jacobian ∂G/∂z at z, into `jac` (resized to the band).
  /// Lone rods without joints only (uses_sparse() false).
  void jacobian(const double* z, double h, linalg::BandedLU& jac);
  /// Whether the Jacobian is the sparse one of several rods or joints (else banded).
  bool uses_sparse() const { return sparse_; }
  /// The coloured forward-difference Jacobian ∂G/∂z at z on the sparse pattern (any system).
  Eigen::SparseMatrix<double> sparse_jacobian(const double* z, double h);
  /// Number of colours of the sparse pattern's finite differences (0 when banded).
  int n_colours() const { return static_cast<int>(colours_.size()); }
  /// Write the end state of the step with unknowns z (constraints applied at time + h).
  void write_end_state(const double* z, double h);
  /// RosenbrockW: accelerations (v̇, ω̇ with the dampers' decay, zero on constrained rates) at
  /// the base state displaced by dq (positions [m], rotation vectors [rad], x = x₀ + dq,
  /// Q = R(dq)·Q₀) and dp (rates [m/s], [rad/s]), at time t; interleaved like z (size n).
  void accelerations_at(const double* dq, const double* dp, double t, double* a);

 private:
  // Unknowns and step-start state of one rod; off is the offset of its block in z.
  struct Block {
    int rod = 0, off = 0, ne = 0, nn = 0;
    Field3 x0, v0, w0;
    Field9 q0;  // directors, in the rod's layout
    // continuous decay rates of the dampers [1/s]: per node for v; per element and local
    // component for ω, cw plus e·cw_e (the DampingConstant/Physical factors carry e)
    VecX cv;
    Field3 cw, cw_e;
  };

  void build_sparse_pattern();
  // acceleration (v̇, ω̇ with damping) of the rods' current state at time t, interleaved
  void accelerations(double t, double* a);
  // RosenbrockW: its matrix I − γh·A_v − γ²h²·A_x, factored (A_x kept in ax_), and one step
  void rosenbrock_matrix(double h);
  // the base state displaced by dq, dp (as accelerations_at), constraints applied at t
  void place_displaced(const double* dq, const double* dp, double t);
  // one step of size h from the base state: returns the error-estimate norm (the end state is
  // placed only when it is <= 1; else the rod is left displaced, restore_base undoes it)
  double rosenbrock_step(double h);
  // put the rods back at the step's start state (x₀, v₀, Q₀, ω₀)
  void restore_base();
  // count an accepted step of size h ending at time t; grow h_ back towards dt
  void accept_step(double h, double dt, double t);
  void rosenbrock_advance(double span, double dt);
  void sparse_fill(const double* z, double h);
  bool factor();
  void solve(double* b);
  bool attempt(double h);
  // the Newton iteration of one attempt; `fresh`: its factor was built for this attempt
  bool newton(double h, bool fresh);
  void predict(double h);
  void note_iterations(int iterations);
  void equilibrate();
  void place_state(const double* z, double h, double s);
  // norm_weight_ = 1/(atol + rtol·|rate_j at the end of the step|) at the predictor
  void set_norm_weights();
  // the Newton right-hand side −W·r_ into dz_ (co-rotated: −W·Tᵀ·r_); false if r_ is not
  // finite
  bool newton_rhs(bool rotated);
  // after the solve: z_ += D·dz_ (co-rotated: T·D·dz_); returns max_j |δ_j|·norm_weight_j,
  // +inf if not finite
  double newton_update(bool rotated);
  // last_residual_ and worst_row_ from r_ (the residual of the last iteration)
  void record_worst_residual();
  // co-rotated reuse (lone rod): directors at the Jacobian's build, the rotations since
  bool corotating() const;
  void note_jacobian_frame();
  void update_corotation();

  RodSystem& sys_;
  ImplicitOptions opt_;
  ImplicitStats stats_;
  int n_ = 0;
  std::vector<Block> blocks_;
  bool sparse_ = false;
  // sparse path: rows of each column (sorted; the pattern is symmetric), the columns of each
  // colour, the Jacobian on that pattern and its LU (pattern analysed once)
  std::vector<std::vector<int>> col_rows_;
  std::vector<std::vector<int>> colours_;
  Eigen::SparseMatrix<double> sjac_;
  Eigen::SparseLU<Eigen::SparseMatrix<double>, Eigen::COLAMDOrdering<int>> slu_;
  bool slu_analysed_ = false;
  int worst_row_ = 0;        // unknown of the largest residual entry of the last iteration
  std::vector<char> fixed_;  // unknowns whose rate a constraint zeroes
  std::vector<double> free_;  // 0 on those, 1 elsewhere (the residual's multiplier)
  // rate0_: the start state's rates (v₀, ω₀), interleaved like z
  // z_prev_, z_prev2_: the last two accepted steps' z (of sizes h_prev_, h_prev2_)
  std::vector<double> z_, z_prev_, z_prev2_, norm_weight_, r_, dz_, zp_, rp_, rm_, rate0_,
      row_weight_, row_scale_, col_scale_;
  std::vector<double> stage_scratch_;  // place_state: ω_m and rotate_stage's scratch
  Field9 jac_director_;        // the rod's directors when the Jacobian was built
  std::vector<double> rot_;    // per node, R_i = Q_kᵀ·Q_k,build row-major (9 each)
  std::vector<char> rot_node_; // nodes whose Δv block is rotated (no constrained component)
  linalg::BandedLU jac_;  // the band as assembled (and equilibrated)
  linalg::BandedBlockLU jac_lu_;  // its factor
  bool jac_valid_ = false;
  double jac_h_ = 0.0;
  double h_prev_ = 0.0;
  double h_prev2_ = 0.0;
  double h_ = 0.0;  // current step size of the adaptive controller
  int since_shrink_ = 0;
  double last_residual_ = 0.0;
  int base_iterations_ = -1;   // iterations of the first step with the current factor
  int excess_iterations_ = 0;  // iterations beyond that since
  NewtonConvergence convergence_;  // the rate test; keeps η across steps
  // RosenbrockW: ∂a/∂q band (for the stages' γh·A_x·r_q term), stage vectors, steps since
  // the matrix was refreshed
  linalg::BandedLU ax_;
  std::vector<double> kq1_, kp1_, kq2_, kp2_, rq_, ra_, dq_, dp_;
  int since_refresh_ = 0;
};

}  // namespace softkoop::rod
