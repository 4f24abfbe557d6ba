#include "softkoop/koopman/deep/trainer.hpp"

#include <algorithm>
#include <cmath>
#include <numeric>
#include <sstream>

#include "softkoop/common/checks.hpp"
#include "softkoop/common/parallel.hpp"
#include "softkoop/koopman/deep/spectral_projection.hpp"

#include "epoch_permutation.hpp"

namespace softkoop::koopman::deep {

void LossWeights::validate() const {
  require(std::isfinite(lambda1) && lambda1 >= 0, "lambda1: must be finite and >= 0");
  require(std::isfinite(lambda2) && lambda2 >= 0, "lambda2: must be finite and >= 0");
  require(std::isfinite(weight_decay) && weight_decay >= 0,
          "weight_decay: must be finite and >= 0");
  require(n_steps >= 1, "n_steps: the rollout length S must be >= 1");
}

// Per-thread state of one minibatch chunk; kept between the forward and the backward call
// and reused across minibatches so steady-state training does not reallocate.
template <class S>
struct Trainer<S>::Workspace {
  Index begin = 0, n = 0;
  std::vector<Mat> X, Us;
  Mat enc_in, dec_in, g_dec, g_enc, g_z, g_tmp;
  // State-inclusive only: φ rows of dec_in (the residual's input), ŷ, ∂L/∂z, ∂L/∂φ.
  Mat res_in, D, g_lat, g_phi;
  // Bilinear only: u ⊗ z of the step at hand and ∂L/∂(u ⊗ z) (N·m × c each).
  Mat uz, g_uz;
  // Kinematic decoder only: the physical bending coordinates and ∂L/∂(MLP output).
  Mat Q, g_raw;
  std::vector<Mat> enc_acts, dec_acts;
  Vec grad;
  double rec = 0, pred = 0, dec_diff = 0, data_diff = 0;
};

// Sums of squares over a batch: reconstruction, prediction (all j), decoded metric pair,
// data metric pair. The losses are these divided by n·p.
template <class S>
struct Trainer<S>::Sums {
  double rec = 0, pred = 0, dec_diff = 0, data_diff = 0;
};

namespace {

// Element-wise passes over θ shorter than this run on one thread (a fork-join costs more).
constexpr Index kMinSplitParameters = 1 << 15;

Index widest_layer(const Architecture& a) {
  Index w = std::max(a.n_outputs, a.latent());
  for (Index x : a.encoder) w = std::max(w, x);
  for (Index x : a.decoder) w = std::max(w, x);
  return w;
}

}  // namespace

template <class S>
Trainer<S>::Trainer(KoopmanAutoencoder<S>& model, LossWeights weights, int threads,
                    ThreadSplit split)
    : model_(model), weights_(weights) {
  weights_.validate();
  const int t = resolve_threads(threads);
  pool_ = std::make_unique<WorkerPool>(t);
  layers_ = t > 1 && (split == ThreadSplit::Layers ||
                      (split == ThreadSplit::Automatic &&
                       widest_layer(model_.architecture()) >= kLayerSplitWidth));
  for (int i = 0; i < t; ++i) work_.push_back(std::make_unique<Workspace>());
}

template <class S>
LayerKernels<S> Trainer<S>::chunk_kernels() const {
  return LayerKernels<S>(kernels::table<S>(), layers_ ? pool_.get() : nullptr);
}

template <class S>
Trainer<S>::~Trainer() = default;

template <class S>
int Trainer<S>::threads() const {
  return pool_->size();
}

template <class S>
typename Trainer<S>::Sums Trainer<S>::forward_all(const TrajectoryWindows<S>& data,
                                                  const Index* ids, Index n, bool) {
  require(data.n_outputs() == model_.architecture().n_outputs,
          "Y: number of output channels does not match the network");
  require(data.n_inputs() == model_.architecture().n_inputs,
          "U: number of input channels does not match the network");
  require(data.n_steps() == weights_.n_steps, "data: windows were built for another n_steps");
  const int T = chunks();
  const int S_ = weights_.n_steps;
  const Index N = model_.latent();
  const Vec& theta = model_.parameters();
  const auto K = model_.koopman_matrix();
  const auto B = model_.input_matrix();
  const Index m = model_.architecture().n_inputs;
  const bool si = model_.architecture().state_inclusive;
  const bool has_res = model_.architecture().has_decoder_mlp();
  const Index P = model_.architecture().n_outputs, F = model_.architecture().features();
  const Index p = model_.architecture().decoded();
  const Index coff = model_.koopman_bias_offset();
  const bool bil = model_.architecture().bilinear;
  const auto H = model_.bilinear_matrix();
  const KinematicDecoder* kin = model_.architecture().kinematic.get();
  const LayerKernels<S> k = chunk_kernels();
  for (int t = T; t < pool_->size(); ++t) {  // unused with the layer split
    Workspace& w = *work_[static_cast<std::size_t>(t)];
    w.n = 0;
    w.rec = w.pred = w.dec_diff = w.data_diff = 0;
  }
  auto body = [&](int t) {
    Workspace& w = *work_[static_cast<std::size_t>(t)];
    w.begin = n * t / T;
    w.n = n * (t + 1) / T - w.begin;
    w.rec = w.pred = w.dec_diff = w.data_diff = 0;
    if (w.n == 0) return;
    const Index c = w.n;
    data.gather(ids + w.begin, c, w.X, w.Us);
    w.enc_in.resize(data.n_outputs(), 2 * c);
    w.enc_in.leftCols(c) = w.X[0];
    w.enc_in.rightCols(c) = w.X[1];
    mlp_forward(k, theta, model_.encoder_layers(), w.enc_in, w.enc_acts);
    // Decoder input blocks: [ψ(X_0) | ψ(X_1) | Z_1 | … | Z_S], c columns each.
    w.dec_in.resize(N, (S_ + 2) * c);
    if (si) {  // z = [x̂; φ(x̂)]
      w.dec_in.topLeftCorner(P, 2 * c) = w.enc_in;
      w.dec_in.bottomLeftCorner(F, 2 * c) = w.enc_acts.back();
    } else {
      w.dec_in.leftCols(2 * c) = w.enc_acts.back();
    }
    for (int j = 1; j <= S_; ++j) {
      const Index prev = (j == 1) ? 0 : j * c;
      S* zj = w.dec_in.data() + (1 + j) * c * N;
      k.gemm(false, false, N, c, N, K.data(), N, w.dec_in.data() + prev * N, N, zj, N, false);
      k.gemm(false, false, N, c, m, B.data(), N, w.Us[j - 1].data(), m, zj, N, true);
      if (bil) {  // + H (u ⊗ z)
        w.uz.resize(N * m, c);
        input_state_products(N, m, c, w.dec_in.data() + prev * N, N, w.Us[j - 1].data(), m,
                             w.uz.data());
        k.gemm(false, false, N, c, N * m, H.data(), N, w.uz.data(), N * m, zj, N, true);
      }
      if (si) Eigen::Map<Mat>(zj, N, c).colwise() += Eigen::Map<const Vec>(theta.data() + coff, N);
    }
    if (si) {  // ŷ = z[0:p] + r(φ rows)
      w.D = w.dec_in.topRows(p);
      if (has_res) {
        w.res_in = w.dec_in.bottomRows(F);
        mlp_forward(k, theta, model_.decoder_layers(), w.res_in, w.dec_acts);
        w.D += w.dec_acts.back();
      }
    } else {
      mlp_forward(k, theta, model_.decoder_layers(), w.dec_in, w.dec_acts);
      if (kin) kin->forward(w.dec_acts.back(), w.Q, w.D);
    }
    const Mat& D = si || kin ? w.D : w.dec_acts.back();
    w.rec = static_cast<double>((D.leftCols(c) - w.X[0].topRows(p)).squaredNorm());
    w.dec_diff = static_cast<double>((D.middleCols(c, c) - D.leftCols(c)).squaredNorm());
    w.data_diff = static_cast<double>((w.X[1].topRows(p) - w.X[0].topRows(p)).squaredNorm());
    for (int j = 1; j <= S_; ++j)
      w.pred +=
          static_cast<double>((D.middleCols((1 + j) * c, c) - w.X[j].topRows(p)).squaredNorm());
  };
  if (layers_)
    body(0);  // the kernels inside split across the pool
  else
    pool_->run(body);
  Sums s;
  for (const auto& w : work_) {
    s.rec += w->rec;
    s.pred += w->pred;
    s.dec_diff += w->dec_diff;
    s.data_diff += w->data_diff;
  }
  return s;
}

template <class S>
LossParts Trainer<S>::combine(const Sums& s, Index n) const {
  const double denom =
      static_cast<double>(n) * static_cast<double>(model_.architecture().decoded());
  LossParts L;
  L.reconstruction = s.rec / denom;
  L.prediction = s.pred / denom;
  L.metric = std::abs(s.dec_diff / denom - s.data_diff / denom);
  double sq = 0;
  const Vec& theta = model_.parameters();
  if (weights_.weight_decay > 0)  // skip a pass over all weights (16M in the grid network)
    for (const auto& blk : model_.layout())
      if (blk.decayed)
        sq += static_cast<double>(theta.segment(blk.offset, blk.rows * blk.cols).squaredNorm());
  L.regularization = 0.5 * weights_.weight_decay * sq;
  L.total = L.reconstruction + weights_.lambda1 * L.prediction + weights_.lambda2 * L.metric +
            L.regularization;
  return L;
}

template <class S>
void Trainer<S>::backward_all(const Sums& s, Index n, Vec& grad) {
  const int S_ = weights_.n_steps;
  const Index p = model_.architecture().decoded();
  const double denom = static_cast<double>(n) * static_cast<double>(p);
  const double diff = s.dec_diff / denom - s.data_diff / denom;
  const double sgn = diff > 0 ? 1.0 : (diff < 0 ? -1.0 : 0.0);  // d|x|/dx, 0 at 0 as torch
  const S c_rec = S(2.0 / denom);
  const S c_pred = S(2.0 * weights_.lambda1 / denom);
  const S c_met = S(2.0 * weights_.lambda2 * sgn / denom);
  const Vec& theta = model_.parameters();
  const auto K = model_.koopman_matrix();
  const Index np = model_.n_parameters();
  const Index koff = model_.koopman_offset(), boff = model_.input_offset();
  const Index coff = model_.koopman_bias_offset();
  const Index hoff = model_.bilinear_offset();
  const auto H = model_.bilinear_matrix();
  const KinematicDecoder* kin = model_.architecture().kinematic.get();
  const Index N = model_.latent(), m = model_.architecture().n_inputs;
  const bool si = model_.architecture().state_inclusive;
  const bool has_res = model_.architecture().has_decoder_mlp();
  const Index P = model_.architecture().n_outputs, F = model_.architecture().features();
  const LayerKernels<S> k = chunk_kernels();
  auto body = [&](int t) {
    Workspace& w = *work_[static_cast<std::size_t>(t)];
    if (w.grad.size() != np) w.grad.resize(np);
    if (w.n == 0) {  // a thread without windows (batch split, tiny batch) adds nothing
      w.grad.setZero();
      return;
    }
    // Every block of θ gets its gradient written (not added) by its first contribution below
    // (MLP layers with overwrite, ∂K and ∂B by j = S, ∂c zeroed), so w.grad is not zeroed.
    const Index c = w.n;
    const Mat& D = si || kin ? w.D : w.dec_acts.back();
    // ∂L/∂(decoder output), block by block (same layout as dec_in).
    w.g_dec.resize(p, (S_ + 2) * c);
    w.g_dec.leftCols(c) =
        c_rec * (D.leftCols(c) - w.X[0].topRows(p)) - c_met * (D.middleCols(c, c) - D.leftCols(c));
    w.g_dec.middleCols(c, c) = c_met * (D.middleCols(c, c) - D.leftCols(c));
    for (int j = 1; j <= S_; ++j)
      w.g_dec.middleCols((1 + j) * c, c) =
          c_pred * (D.middleCols((1 + j) * c, c) - w.X[j].topRows(p));
    if (si) {  // ∂L/∂z: the selection passes g to the first p rows, the residual to the φ rows
      w.g_lat.setZero(N, (S_ + 2) * c);
      w.g_lat.topRows(p) = w.g_dec;
      if (has_res) {
        mlp_backward(k, theta, model_.decoder_layers(), w.dec_acts, w.g_dec, w.grad, true, true);
        w.g_lat.bottomRows(F) = w.g_dec;
      }
    } else {
      if (kin) {  // through the forward kinematics to the MLP's output
        kin->backward(w.Q, w.g_dec, w.g_raw);
        w.g_dec.swap(w.g_raw);
      }
      mlp_backward(k, theta, model_.decoder_layers(), w.dec_acts, w.g_dec, w.grad, true, true);
    }
    const Mat& G = si ? w.g_lat : w.g_dec;  // ∂L/∂dec_in
    // Reverse recursion through Z_j = K Z_{j-1} + B U_{j-1} (+ c).
    Eigen::Map<Mat> gK(w.grad.data() + koff, N, N);
    Eigen::Map<Mat> gB(w.grad.data() + boff, N, m);
    w.g_z = G.middleCols((1 + S_) * c, c);
    if (si) std::fill(w.grad.data() + coff, w.grad.data() + coff + N, S(0));
    for (int j = S_; j >= 1; --j) {
      const Index prev = (j == 1) ? 0 : j * c;
      k.gemm(false, true, N, N, c, w.g_z.data(), N, w.dec_in.data() + prev * N, N, gK.data(), N,
             j < S_);  // ∂K += g Z_{j-1}ᵀ (written by j = S)
      k.gemm(false, true, N, m, c, w.g_z.data(), N, w.Us[j - 1].data(), m, gB.data(), N,
             j < S_);                                                       // ∂B += g U_{j-1}ᵀ
      if (si) k.add_row_sums(w.g_z.data(), N, c, N, w.grad.data() + coff);  // ∂c += g 1
      w.g_tmp = G.middleCols(prev, c);
      k.gemm(true, false, N, c, N, K.data(), N, w.g_z.data(), N, w.g_tmp.data(), N,
             true);  // ∂Z_{j-1} = direct + Kᵀ g
      if (hoff >= 0) {
        // ∂H (+)= g (u ⊗ Z_{j-1})ᵀ (written by j = S); ∂Z_{j-1} += Σ_i u_i ⊙ (H_iᵀ g).
        const S* Uj = w.Us[j - 1].data();
        w.uz.resize(N * m, c);
        input_state_products(N, m, c, w.dec_in.data() + prev * N, N, Uj, m, w.uz.data());
        k.gemm(false, true, N, N * m, c, w.g_z.data(), N, w.uz.data(), N * m, w.grad.data() + hoff,
               N, j < S_);
        w.g_uz.resize(N * m, c);
        k.gemm(true, false, N * m, c, N, H.data(), N, w.g_z.data(), N, w.g_uz.data(), N * m, false);
        for (Index b = 0; b < c; ++b)
          for (Index i = 0; i < m; ++i)
            w.g_tmp.col(b) += Uj[b * m + i] * w.g_uz.col(b).segment(i * N, N);
      }
      w.g_z.swap(w.g_tmp);
    }
    if (si) {  // only the φ rows of z depend on parameters (the x̂ rows are data)
      w.g_phi.resize(F, 2 * c);
      w.g_phi.leftCols(c) = w.g_z.bottomRows(F);
      w.g_phi.rightCols(c) = G.block(P, c, F, c);
      mlp_backward(k, theta, model_.encoder_layers(), w.enc_acts, w.g_phi, w.grad, false, true);
      return;
    }
    w.g_enc.resize(N, 2 * c);
    w.g_enc.leftCols(c) = w.g_z;
    w.g_enc.rightCols(c) = w.g_dec.middleCols(c, c);
    mlp_backward(k, theta, model_.encoder_layers(), w.enc_acts, w.g_enc, w.grad, false, true);
  };
  if (layers_)
    body(0);
  else
    pool_->run(body);
  if (chunks() == 1) {
    grad.swap(work_[0]->grad);  // no copy (the workspace buffer is zeroed before its next use)
  } else {
    grad = work_[0]->grad;
    for (std::size_t t = 1; t < work_.size(); ++t) grad += work_[t]->grad;
  }
  if (weights_.weight_decay > 0)
    for (const auto& blk : model_.layout())
      if (blk.decayed)
        grad.segment(blk.offset, blk.rows * blk.cols) +=
            S(weights_.weight_decay) * theta.segment(blk.offset, blk.rows * blk.cols);
}

template <class S>
LossParts Trainer<S>::loss_and_grad(const TrajectoryWindows<S>& data, const Index* ids, Index n,
                                    Vec* grad) {
  require(n >= 1, "batch: needs at least one window");
  for (Index i = 0; i < n; ++i)
    require(ids[i] >= 0 && ids[i] < data.size(), "batch: window index out of range");
  Sums s = forward_all(data, ids, n, grad != nullptr);
  LossParts L = combine(s, n);
  if (grad) backward_all(s, n, *grad);
  return L;
}

template <class S>
LossParts Trainer<S>::evaluate(const TrajectoryWindows<S>& data, Index chunk) {
  require(chunk >= 1, "chunk: must be >= 1");
  std::vector<Index> ids(static_cast<std::size_t>(data.size()));
  std::iota(ids.begin(), ids.end(), Index(0));
  Sums total;
  for (Index b = 0; b < data.size(); b += chunk) {
    const Index n = std::min(chunk, data.size() - b);
    Sums s = forward_all(data, ids.data() + b, n, false);
    total.rec += s.rec;
    total.pred += s.pred;
    total.dec_diff += s.dec_diff;
    total.data_diff += s.data_diff;
  }
  return combine(total, data.size());
}

namespace {

void accumulate(LossParts& acc, const LossParts& L, double w) {
  acc.total += w * L.total;
  acc.reconstruction += w * L.reconstruction;
  acc.prediction += w * L.prediction;
  acc.metric += w * L.metric;
  acc.regularization += w * L.regularization;
}

}  // namespace

template <class S>
std::vector<EpochReport> Trainer<S>::fit(const TrajectoryWindows<S>& data, const FitOptions& opt,
                                         AdamState<S>& adam, int& epochs_done,
                                         const EpochCallback& on_epoch,
                                         const ProgressCallback& on_batch) {
  opt.adam.validate();
  require(opt.batch_size >= 1, "batch_size: must be >= 1");
  require(opt.epochs >= 0, "epochs: must be >= 0");
  require(std::isfinite(opt.koopman_max_norm) && opt.koopman_max_norm >= 0,
          "koopman_max_norm: must be finite and >= 0 (0 = no constraint)");
  require(std::isfinite(opt.divergence_factor) &&
              (opt.divergence_factor == 0 || opt.divergence_factor >= 1),
          "divergence_factor: must be finite and >= 1 (0 = no growth check)");
  require(!(opt.divergence_reference < 0), "divergence_reference: must be >= 0");
  double reference = opt.divergence_reference;  // lowest loss of this call (FitOptions)
  const Index np = model_.n_parameters();
  require(opt.gradient_mask.empty() || static_cast<Index>(opt.gradient_mask.size()) == np,
          "gradient_mask: needs one entry per parameter (or none)");
  Vec mask;
  if (!opt.gradient_mask.empty())
    mask = Eigen::Map<const Eigen::VectorXd>(opt.gradient_mask.data(), np).template cast<S>();
  if (adam.m.size() != np || adam.v.size() != np) adam.reset(np);
  const Index total = data.size();
  const long n_batches = static_cast<long>((total + opt.batch_size - 1) / opt.batch_size);
  std::vector<Index> perm(static_cast<std::size_t>(total));
  std::vector<EpochReport> reports;
  Vec& grad = grad_;
  // θ, m, v at the start of the epoch (restored on an error or a stop inside it). Kept by the
  // trainer and copied in parallel ranges: three parameter-sized vectors (3 × 64 MB for the
  // grid network in float32) would otherwise be allocated and copied serially every epoch.
  const LayerKernels<S> lk = chunk_kernels();
  Vec& theta0 = backup_theta_;
  Vec& m0 = backup_m_;
  Vec& v0 = backup_v_;
  for (Vec* b : {&grad, &theta0, &m0, &v0})
    if (b->size() != np) b->resize(np);
  long step0 = 0;
  auto copy_ranges = [&](Vec& dst, const Vec& src) {
    lk.for_ranges(np, kMinSplitParameters, [&](int, Index i0, Index i1) {
      std::copy(src.data() + i0, src.data() + i1, dst.data() + i0);
    });
  };
  auto restore = [&] {
    model_.parameters() = theta0;
    adam.m = m0;
    adam.v = v0;
    adam.step = step0;
  };
  std::vector<char> bad(static_cast<std::size_t>(pool_->size()));
  const int first_epoch = epochs_done + 1;
  for (int e = epochs_done + 1; e <= opt.epochs; ++e) {
    const auto t0 = std::chrono::steady_clock::now();
    copy_ranges(theta0, model_.parameters());
    copy_ranges(m0, adam.m);
    copy_ranges(v0, adam.v);
    step0 = adam.step;
    EpochReport rep;
    rep.epoch = e;
    bool stop = false;
    try {
      epoch_permutation(opt.seed, e, perm);
      for (long b = 0; b < n_batches; ++b) {
        const Index start = static_cast<Index>(b) * opt.batch_size;
        const Index n = std::min(opt.batch_size, total - start);
        Sums s = forward_all(data, perm.data() + start, n, true);
        LossParts L = combine(s, n);
        if (std::isfinite(L.total) && opt.divergence_factor > 0) {
          if (b == 0 && e == first_epoch) reference = std::min(reference, L.total);
          const double bound = opt.divergence_factor * std::max(reference, kDivergenceLossFloor);
          if (L.total > bound) {
            std::ostringstream os;
            os << "training diverged: loss " << L.total << " in epoch " << e << ", batch " << b
               << " of " << n_batches << " exceeds divergence_factor " << opt.divergence_factor
               << " x max(lowest loss of this fit " << reference << ", " << kDivergenceLossFloor
               << ") = " << bound << "; the model was restored to the end of epoch " << (e - 1)
               << " (last good state); lower lr, or raise divergence_factor if the growth is "
                  "expected";
            throw TrainingDiverged(os.str(), e, b);
          }
        }
        bool finite = std::isfinite(L.total);
        if (finite) {
          backward_all(s, n, grad);
          // One pass over θ in parallel ranges: mask, Adam with its finiteness check (a masked
          // non-finite entry stays non-finite: 0·inf = NaN). A non-finite gradient has then
          // already stepped θ, but the throw below restores the epoch start.
          const AdamCoefficients<S> c = adam.begin_update(np, opt.adam);
          std::fill(bad.begin(), bad.end(), char(0));
          lk.for_ranges(np, kMinSplitParameters, [&](int t, Index i0, Index i1) {
            if (mask.size()) grad.segment(i0, i1 - i0).array() *= mask.segment(i0, i1 - i0).array();
            if (!adam.apply(model_.parameters(), grad, c, i0, i1))
              bad[static_cast<std::size_t>(t)] = 1;
          });
          finite = std::find(bad.begin(), bad.end(), char(1)) == bad.end();
        }
        if (!finite) {
          std::ostringstream os;
          os << "training diverged: non-finite " << (std::isfinite(L.total) ? "gradient" : "loss")
             << " (loss = " << L.total << ") in epoch " << e << ", batch " << b << " of "
             << n_batches << "; the model was restored to the end of epoch " << (e - 1)
             << " (last good state); lower lr or rescale the data";
          throw TrainingDiverged(os.str(), e, b);
        }
        if (opt.koopman_max_norm > 0)
          project_spectral_norm(model_.parameters().data() + model_.koopman_offset(),
                                model_.latent(), opt.koopman_max_norm);
        accumulate(rep.train, L, static_cast<double>(n) / static_cast<double>(total));
        if (on_batch && !on_batch(Progress{b + 1, n_batches})) {
          stop = true;
          break;
        }
      }
    } catch (...) {
      restore();
      throw;
    }
    if (stop) {  // asked to stop inside the epoch: keep the last complete epoch
      restore();
      break;
    }
    rep.batches = n_batches;
    rep.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    epochs_done = e;
    reference = std::min(reference, rep.train.total);
    reports.push_back(rep);
    if (on_epoch && !on_epoch(rep)) break;
  }
  return reports;
}

template class Trainer<float>;
template class Trainer<double>;

}  // namespace softkoop::koopman::deep
