#include "softkoop/koopman/linear_model.hpp"

#include <algorithm>
#include <array>

#include "softkoop/common/checks.hpp"
#include "softkoop/common/parallel.hpp"

namespace softkoop::koopman {

namespace {
constexpr Index kStackDoubles = 512;  // rollout buffers (2 N + n_dense) kept on the stack
}  // namespace

void LinearRollout::write_output(const double* z, double* y) const {
  const Index p = n_outputs();
  if (!select_.empty())
    for (Index i = 0; i < p; ++i) y[i] = z[select_[static_cast<size_t>(i)]];
  else
    Eigen::Map<VecX>(y, p).noalias() = C_ * Eigen::Map<const VecX>(z, n_state());
}

LinearRollout::LinearRollout(MatX A, MatX B, MatX C)
    : A_(std::move(A)), B_(std::move(B)), C_(std::move(C)) {
  require_square(A_, "A");
  require(A_.rows() >= 1, "A: must be non-empty");
  require_shape(B_, A_.rows(), B_.cols(), "B");
  require_shape(C_, C_.rows(), A_.rows(), "C");
  require_finite(A_, "A");
  require_finite(B_, "B");
  require_finite(C_, "C");
  std::vector<Index> sel;
  for (Index i = 0; i < C_.rows(); ++i) {
    Index one = -1;
    bool ok = true;
    for (Index j = 0; j < C_.cols() && ok; ++j) {
      const double c = C_(i, j);
      if (c == 1.0 && one < 0)
        one = j;
      else if (c != 0.0)
        ok = false;
    }
    if (!ok || one < 0) {
      sel.clear();
      break;
    }
    sel.push_back(one);
  }
  if (static_cast<Index>(sel.size()) == C_.rows()) select_ = std::move(sel);

  // Unit-vector rows of [A B]: exactly one entry 1.0 and all others 0.0 (copying is exact).
  const Index N = A_.rows(), m = B_.cols();
  for (Index i = 0; i < N; ++i) {
    Index one = -1;
    bool unit = true;
    for (Index j = 0; j < N + m && unit; ++j) {
      const double c = j < N ? A_(i, j) : B_(i, j - N);
      if (c == 1.0 && one < 0)
        one = j;
      else if (c != 0.0)
        unit = false;
    }
    if (unit && one >= 0) {
      copy_dst_.push_back(i);
      copy_src_.push_back(one);
    } else {
      if (dense_.size() != static_cast<size_t>(i) && dense_prefix_) dense_prefix_ = false;
      dense_.push_back(i);
    }
  }
  const Index nd = static_cast<Index>(dense_.size());
  MatX Ad(nd, N), Bd(nd, m);
  for (Index r = 0; r < nd; ++r) {
    Ad.row(r) = A_.row(dense_[static_cast<size_t>(r)]);
    Bd.row(r) = B_.row(dense_[static_cast<size_t>(r)]);
  }
  dense_rows_ = pack_dense_rows(Ad, Bd);
}

void LinearRollout::finish_step(const double* z, const double* u, const double* dense,
                                double* z_next) const {
  const Index N = n_state();
  if (!dense_prefix_)
    for (size_t r = 0; r < dense_.size(); ++r) z_next[dense_[r]] = dense[r];
  for (size_t c = 0; c < copy_dst_.size(); ++c) {
    const Index j = copy_src_[c];
    z_next[copy_dst_[c]] = j < N ? z[j] : u[j - N];
  }
}

void LinearRollout::advance(const double* z, const double* u, double* z_next, double* work) const {
  double* dense = dense_prefix_ ? z_next : work;
  dense_rows_.apply(z, u, dense);
  finish_step(z, u, dense, z_next);
}

void LinearRollout::step(const double* z, const double* u, double* z_next) const {
  if (dense_prefix_) {
    advance(z, u, z_next, nullptr);
  } else {
    VecX work(dense_rows_.rows);
    advance(z, u, z_next, work.data());
  }
}

void LinearRollout::simulate(const double* z0, const double* U, Index T, double* Y) const {
  const Index N = n_state(), m = n_inputs(), p = n_outputs(), nd = dense_rows_.rows;
  // Two state buffers swapped by pointer, plus scratch for the dense rows; on the stack for
  // models up to kStackDoubles (the one-step calls of MPC and Table 2.3 are dominated by fixed
  // costs, a heap allocation among them).
  std::array<double, kStackDoubles> stack;
  VecX heap;
  double* buf = stack.data();
  if (2 * N + nd > kStackDoubles) {
    heap.resize(2 * N + nd);
    buf = heap.data();
  }
  double* cur = buf;
  double* nxt = buf + N;
  double* work = buf + 2 * N;
  std::copy(z0, z0 + N, cur);
  write_output(cur, Y);
  for (Index k = 0; k < T; ++k) {
    advance(cur, U + k * m, nxt, work);
    std::swap(cur, nxt);
    write_output(cur, Y + (k + 1) * p);
  }
}

VecX LinearRollout::final_state(const double* z0, const double* U, Index T) const {
  const Index N = n_state(), m = n_inputs();
  VecX a = Eigen::Map<const VecX>(z0, N), b(N);
  double* cur = a.data();
  double* nxt = b.data();
  for (Index k = 0; k < T; ++k) {
    step(cur, U + k * m, nxt);
    std::swap(cur, nxt);
  }
  return Eigen::Map<const VecX>(cur, N);
}

void LinearRollout::simulate_batch(const double* Z0, const double* U, Index batch, Index T,
                                   double* Y, int threads) const {
  const Index N = n_state(), m = n_inputs(), p = n_outputs();
  parallel_for(static_cast<long>(batch), threads,
               [&](long b, int) { simulate(Z0 + b * N, U + b * T * m, T, Y + b * (T + 1) * p); });
}

}  // namespace softkoop::koopman
