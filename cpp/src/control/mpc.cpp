// Receding-horizon dense MPC (see mpc.hpp).
#include "softkoop/control/mpc.hpp"

#include <chrono>

#include "softkoop/common/checks.hpp"

namespace softkoop::control {

MPCController::MPCController(CondensedMPC problem, QPSettings settings)
    : problem_(std::move(problem)), qp_(problem_.H, problem_.G, settings) {
  f_.setZero(problem_.n_variables());
  lower_.setZero(problem_.n_constraints());
  upper_.setZero(problem_.n_constraints());
}

const QPResult& MPCController::solve(CRef<VecX> z0, CRef<VecX> reference, CRef<VecX> u_prev,
                                     bool has_u_prev, bool warm_start) {
  require_finite(z0, "z0");
  require_finite(reference, "reference");
  require_finite(u_prev, "u_prev");
  problem_.linear_term(z0, reference, u_prev, f_);
  problem_.bounds(z0, u_prev, has_u_prev, lower_, upper_);
  static const std::vector<ActiveRow> none;
  if (warm_start) {
    warm_ = problem_.shift(result_.active);
    qp_.solve_into(f_, lower_, upper_, warm_, result_);
  } else {
    qp_.solve_into(f_, lower_, upper_, none, result_);
  }
  return result_;
}

RecedingHorizonLog run_receding_horizon(MPCController& mpc, CRef<MatX> A_plant, CRef<MatX> B_plant,
                                        CRef<VecX> z0, CRef<MatX> references, CRef<VecX> u_prev0,
                                        bool has_u_prev, Index steps, CRef<MatX> disturbance) {
  const CondensedMPC& pb = mpc.problem();
  const Index N = pb.N, m = pb.m, n = pb.n_variables(), nc = pb.n_constraints();
  require(steps >= 1, "steps: must be >= 1");
  require_shape(A_plant, N, N, "A_plant");
  require_shape(B_plant, N, m, "B_plant");
  require_shape(z0, N, 1, "z0");
  require_shape(references, pb.p * pb.horizon, steps, "references");
  require_shape(u_prev0, m, 1, "u_prev");
  const bool has_dist = disturbance.size() > 0;
  if (has_dist) require_shape(disturbance, N, steps, "disturbance");

  RecedingHorizonLog log;
  log.u.resize(m, steps);
  log.f.resize(n, steps);
  log.lower.resize(nc, steps);
  log.upper.resize(nc, steps);
  log.solutions.resize(n, steps);
  log.solve_seconds.resize(steps);
  log.step_seconds.resize(steps);
  log.status.resize(steps);
  log.iterations.resize(steps);
  VecX z = z0, u_prev = u_prev0, znext(N);
  bool have_prev = has_u_prev;
  using clock = std::chrono::steady_clock;
  for (Index k = 0; k < steps; ++k) {
    const auto t0 = clock::now();
    const QPResult& r = mpc.solve(z, references.col(k), u_prev, have_prev, true);
    const auto t1 = clock::now();
    log.step_seconds[k] = std::chrono::duration<double>(t1 - t0).count();
    log.f.col(k) = mpc.last_f();
    log.lower.col(k) = mpc.last_lower();
    log.upper.col(k) = mpc.last_upper();
    log.solutions.col(k) = r.x;
    log.status[k] = static_cast<int>(r.status);
    log.iterations[k] = r.iterations;
    u_prev = r.x.head(m);
    log.u.col(k) = u_prev;
    have_prev = true;
    znext.noalias() = A_plant * z;
    znext.noalias() += B_plant * u_prev;
    if (has_dist) znext += disturbance.col(k);
    z.swap(znext);
  }
  // Time the QP alone on the recorded data with the same warm-start sequence.
  DenseQP& qp = mpc.qp();
  QPResult res;
  std::vector<ActiveRow> warm;
  for (Index k = 0; k < steps; ++k) {
    const auto t0 = clock::now();
    qp.solve_into(log.f.col(k), log.lower.col(k), log.upper.col(k), warm, res);
    const auto t1 = clock::now();
    warm = pb.shift(res.active);
    log.solve_seconds[k] = std::chrono::duration<double>(t1 - t0).count();
  }
  return log;
}

}  // namespace softkoop::control
