#include "softkoop/koopman/rls.hpp"

#include <Eigen/Cholesky>
#include <cmath>
#include <sstream>

#include "softkoop/common/checks.hpp"

namespace softkoop::koopman {

RecursiveLeastSquares::RecursiveLeastSquares(Index n_regressors, Index n_targets, double forgetting,
                                             Index window)
    : n_(n_regressors), r_(n_targets), rho_(forgetting), window_(window) {
  require(n_ >= 1 && r_ >= 1, "RLS: needs at least one regressor and one target");
  require(std::isfinite(rho_) && rho_ > 0.0 && rho_ <= 1.0, "forgetting: must be in (0, 1]");
  require(window_ >= 0, "window: must be >= 0 (0 = no window)");
  require(window_ == 0 || rho_ == 1.0, "window: a sliding window requires forgetting = 1");
  theta_.setZero(r_, n_);
  P_ = MatX::Identity(n_, n_);
}

void RecursiveLeastSquares::reset(CRef<MatX> theta0, CRef<MatX> P0) {
  require_shape(theta0, r_, n_, "theta0");
  require_shape(P0, n_, n_, "P0");
  require_finite(theta0, "theta0");
  require_finite(P0, "P0");
  theta_ = theta0;
  P_ = 0.5 * (P0 + P0.transpose());
  buffer_.clear();
  n_updates_ = 0;
}

void RecursiveLeastSquares::reset_prior(double alpha) {
  require(std::isfinite(alpha) && alpha > 0.0,
          "alpha: starting RLS from the prior needs alpha > 0 (P0 = I / alpha)");
  theta_.setZero(r_, n_);
  P_ = MatX::Identity(n_, n_) / alpha;
  buffer_.clear();
  n_updates_ = 0;
}

void RecursiveLeastSquares::add(const VecX& v, const VecX& w, double rho) {
  Pv_.noalias() = P_ * v;
  const double denom = rho + v.dot(Pv_);
  e_ = w;
  e_.noalias() -= theta_ * v;
  // g = P v / denom; Theta += e g^T; P = (P - g (P v)^T) / rho  (P symmetric).
  theta_.noalias() += (e_ / denom) * Pv_.transpose();
  P_.selfadjointView<Eigen::Lower>().rankUpdate(Pv_, -1.0 / denom);
  P_.triangularView<Eigen::StrictlyUpper>() = P_.transpose();
  if (rho != 1.0) P_ /= rho;
}

void RecursiveLeastSquares::remove(const VecX& v, const VecX& w) {
  // Downdate: P_new = P + P v v^T P / (1 - v^T P v); Theta_new = Theta - (w - Theta v)(P_new v)^T
  // and P_new v = P v / (1 - v^T P v).
  Pv_.noalias() = P_ * v;
  const double denom = 1.0 - v.dot(Pv_);
  if (!(denom > 1e-12))
    throw SolverError(
        "sliding-window RLS: removing the oldest sample would make the window "
        "singular; use a longer window or alpha > 0");
  e_ = w;
  e_.noalias() -= theta_ * v;
  theta_.noalias() -= (e_ / denom) * Pv_.transpose();
  P_.selfadjointView<Eigen::Lower>().rankUpdate(Pv_, 1.0 / denom);
  P_.triangularView<Eigen::StrictlyUpper>() = P_.transpose();
}

void RecursiveLeastSquares::update(CRef<VecX> v_in, CRef<VecX> w_in) {
  require(v_in.size() == n_ && w_in.size() == r_, "RLS update: wrong sample sizes");
  VecX v = v_in, w = w_in;
  require(v.allFinite() && w.allFinite(), "RLS update: sample contains NaN or inf");
  add(v, w, rho_);
  if (window_ > 0) {
    buffer_.emplace_back(v, w);
    if (static_cast<Index>(buffer_.size()) > window_) {
      auto old = std::move(buffer_.front());
      buffer_.pop_front();
      remove(old.first, old.second);
    }
  }
  ++n_updates_;
}

OnlineEdmd::OnlineEdmd(Dictionary dict, bool structured, double alpha, double forgetting,
                       Index window)
    : dict_(std::move(dict)), structured_(structured), alpha_(alpha),
      rows_(koopman::learned_rows(dict_, structured)),
      rls_(dict_.n_features() + dict_.n_inputs(), static_cast<Index>(rows_.size()), forgetting,
           window) {
  require(std::isfinite(alpha) && alpha >= 0.0, "alpha: must be finite and >= 0");
  structural_rows(dict_, A0_, B0_);
  if (!structured_) {
    A0_.setZero();
    B0_.setZero();
  }
}

void OnlineEdmd::fit(const std::vector<Trajectory>& trajs) {
  require(rls_.window() == 0,
          "fit: a windowed OnlineEDMD starts from the prior (alpha > 0) and streams samples");
  const Index n = dict_.n_features() + dict_.n_inputs();
  const Index n_pairs = check_trajectories(dict_, trajs);
  if (alpha_ == 0.0 && n_pairs < n) {
    std::ostringstream os;
    os << "Y: " << n_pairs << " snapshot pairs for " << n << " unknowns per row; at least " << n
       << " pairs are needed to initialise (or set alpha > 0)";
    throw InvalidArgument(os.str());
  }
  MatX G, H;
  accumulate_gram(dict_, trajs, rows_, 2048, G, H);
  G.diagonal().array() += alpha_;
  Eigen::LLT<MatX> llt(G);
  if (llt.info() != Eigen::Success || !(llt.rcond() > 1e-12))
    throw SolverError(
        "fit: the initial Gram matrix is singular or ill-conditioned (constant "
        "channels?); use alpha > 0 for online identification");
  MatX P = llt.solve(MatX::Identity(n, n));
  MatX theta = H * P;
  rls_.reset(theta, P);
}

void OnlineEdmd::reset_prior() { rls_.reset_prior(alpha_); }

void OnlineEdmd::partial_fit(const std::vector<Trajectory>& trajs) {
  check_trajectories(dict_, trajs);
  for (const auto& t : trajs)
    for_each_pair_chunk(dict_, t, rows_, 512, [&](const MatX& V, const MatX& W) {
      for (Index k = 0; k < V.cols(); ++k) rls_.update(V.col(k), W.col(k));
    });
}

MatX OnlineEdmd::A() const {
  MatX A = A0_;
  const Index N = dict_.n_features();
  for (size_t i = 0; i < rows_.size(); ++i)
    A.row(rows_[i]) = rls_.theta().row(static_cast<Index>(i)).head(N);
  return A;
}

MatX OnlineEdmd::B() const {
  MatX B = B0_;
  const Index m = dict_.n_inputs();
  for (size_t i = 0; i < rows_.size(); ++i)
    B.row(rows_[i]) = rls_.theta().row(static_cast<Index>(i)).tail(m);
  return B;
}

}  // namespace softkoop::koopman
