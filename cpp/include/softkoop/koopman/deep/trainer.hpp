#pragma once
// Losses, gradients and the training loop of the deep Koopman autoencoder
// (docs/theory/koopman.md §5.1, thesis eq. 3.6–3.9). With ‖·‖ the mean squared error over the batch
// and the p outputs, for windows (X_0..X_S, U_0..U_{S−1}) of a minibatch:
//
//   L1 = ‖X_0 − ψ⁻¹(ψ(X_0))‖                                   reconstruction (3.6)
//   L2 = Σ_{j=1..S} ‖X_j − ψ⁻¹(Z_j)‖,  Z_j = K Z_{j−1} + B U_{j−1},  Z_0 = ψ(X_0)   (3.7)
//        (a bilinear network adds H (U_{j−1} ⊗ Z_{j−1}) to Z_j, autoencoder.hpp)
//   L3 = | ‖ψ⁻¹(ψ(X_1)) − ψ⁻¹(ψ(X_0))‖ − ‖X_1 − X_0‖ |          metric (3.8), batch level
//   R  = (weight_decay / 2) Σ ‖W‖²_F over all weight matrices, K and B (not biases)
//   L  = L1 + λ1 L2 + λ2 L3 + R                                  (3.9)
//
// The abs in L3 acts on batch means (as nn.MSELoss in the thesis code does), with
// d|x|/dx = sign(x) and sign(0) = 0 (torch's convention). Gradients are hand-written: one
// decoder pass over all (S + 2) latent blocks, the reverse recursion through the Koopman
// layer, one encoder pass over [X_0, X_1].
//
// Threads, two ways (ThreadSplit):
// - batch split (small networks, e.g. the thesis arm's 72-wide layers): each minibatch is split
//   into contiguous column chunks, one per thread; every thread runs forward and backward on
//   its chunk with its own workspace and gradient buffer, and the buffers are summed in thread
//   order (deterministic for a given thread count). One fork-join per pass.
// - layer split (wide networks, e.g. the grid's 1616-wide layers): one workspace for the whole
//   minibatch, and every kernel call (each layer's product, its gradients, Adam over θ) is
//   split across the threads by output blocks (layer_kernels.hpp). No per-thread gradient
//   copies or serial reduction, the full batch in every product, and results bitwise equal to
//   one thread's. One fork-join per kernel call (~30 per minibatch).

#include <chrono>
#include <cstdint>
#include <functional>
#include <limits>
#include <memory>
#include <stdexcept>
#include <string>
#include <vector>

#include "softkoop/common/callback.hpp"
#include "softkoop/koopman/deep/adam.hpp"
#include "softkoop/koopman/deep/autoencoder.hpp"
#include "softkoop/koopman/deep/layer_kernels.hpp"
#include "softkoop/koopman/deep/windows.hpp"
#include "softkoop/koopman/deep/worker_pool.hpp"

namespace softkoop::koopman::deep {

/// λ1, λ2 of eq. 3.9 (thesis arm: 3, 0.4; grid: 5, 0.7), l2 weight decay, rollout length S.
struct LossWeights {
  double lambda1 = 3.0, lambda2 = 0.4, weight_decay = 0.0;
  int n_steps = 1;
  void validate() const;
};

/// Loss value and its parts (unweighted L1, L2, L3; R already scaled).
struct LossParts {
  double total = 0, reconstruction = 0, prediction = 0, metric = 0, regularization = 0;
};

struct FitOptions {
  int epochs = 1;          // train until `epochs` epochs are done in total (resume-aware)
  Index batch_size = 128;  // the last minibatch of an epoch may be smaller
  std::uint64_t seed = 0;  // epoch e shuffles with a generator seeded from (seed, e)
  AdamOptions adam;
  /// Stability constraint on the Koopman matrix: if > 0, after every Adam step K is projected
  /// onto the spectral-norm ball {‖K‖₂ <= koopman_max_norm} (its singular values are clipped,
  /// the Frobenius-nearest such matrix). ‖K‖₂ < 1 bounds the spectral radius, so the latent
  /// rollout z⁺ = K z + B u stays bounded for bounded u at any horizon. 0 = unconstrained
  /// (the thesis). Projected Adam: the moments are not altered.
  double koopman_max_norm = 0.0;
  /// Optional per-parameter mask (empty, or one entry per element of θ, 1 = trained, 0 =
  /// fixed): the gradient is multiplied by it before the Adam step, so fixed parameters keep
  /// their values exactly (zero moments give a zero step). Used to keep the exact delay-shift
  /// rows of a state-inclusive network's K, B, c (as structured EDMD does). loss_and_grad
  /// still returns the full gradient.
  std::vector<double> gradient_mask;
  /// Divergence by growth (0 = off: only non-finite losses and gradients are detected). A
  /// minibatch loss above divergence_factor · max(reference, kDivergenceLossFloor) throws
  /// TrainingDiverged. The reference is the smallest of divergence_reference, the loss of this
  /// call's first minibatch (before its step) and the mean loss of every epoch completed in
  /// this call; a caller that trains one epoch per call (a step-size schedule) passes the
  /// lowest epoch loss so far as divergence_reference. Adam with a too-large step can grow
  /// the loss by hundreds of orders of magnitude and stay finite, so non-finiteness alone
  /// misses it.
  double divergence_factor = 0.0;
  double divergence_reference = std::numeric_limits<double>::infinity();
};

/// Floor of the divergence reference: with data scaled to [-1, 1] the loss of an untrained
/// network is of order one, and the floor keeps a near-zero reference (an exact warm start)
/// from flagging the first steps away from it.
inline constexpr double kDivergenceLossFloor = 1.0;

/// Mean of the minibatch losses of one epoch (weighted by minibatch size).
struct EpochReport {
  int epoch = 0;  // 1-based number of the epoch just finished
  LossParts train;
  long batches = 0;
  double seconds = 0;
};

/// Return false to stop training after this epoch (early stopping).
using EpochCallback = std::function<bool(const EpochReport&)>;

/// A non-finite loss or gradient, or a loss grown beyond FitOptions::divergence_factor, in
/// minibatch `batch` (0-based) of epoch `epoch` (1-based). The model and optimiser were
/// restored to their state at the start of that epoch.
class TrainingDiverged : public std::runtime_error {
 public:
  TrainingDiverged(const std::string& what, int epoch, long batch)
      : std::runtime_error(what), epoch_(epoch), batch_(batch) {}
  int epoch() const noexcept { return epoch_; }
  long batch() const noexcept { return batch_; }

 private:
  int epoch_;
  long batch_;
};

/// How a trainer with several threads divides a minibatch (see the file comment). Automatic:
/// layer split when the widest layer (or the latent state) has at least kLayerSplitWidth
/// units, batch split otherwise.
enum class ThreadSplit { Automatic, Batch, Layers };
inline constexpr Index kLayerSplitWidth = 512;

template <class S>
class Trainer {
 public:
  using Mat = MatT<S>;
  using Vec = VecT<S>;

  /// threads >= 1 (<= 0: all cores). The trainer keeps a reference to `model`.
  Trainer(KoopmanAutoencoder<S>& model, LossWeights weights, int threads,
          ThreadSplit split = ThreadSplit::Automatic);
  ~Trainer();

  const LossWeights& loss_weights() const { return weights_; }
  int threads() const;
  /// The split in use: Batch or Layers (Automatic resolved; one thread reports Batch).
  ThreadSplit thread_split() const { return layers_ ? ThreadSplit::Layers : ThreadSplit::Batch; }

  /// Loss of windows ids[0..n) taken as one minibatch; if grad != nullptr also ∂L/∂θ.
  LossParts loss_and_grad(const TrajectoryWindows<S>& data, const Index* ids, Index n, Vec* grad);
  /// Loss over all windows of `data` as one batch (no gradient), evaluated in column chunks
  /// of at most `chunk` windows so that memory stays bounded.
  LossParts evaluate(const TrajectoryWindows<S>& data, Index chunk = 4096);

  /// Minibatch Adam from epoch `epochs_done` + 1 to `opt.epochs`; updates `adam` and
  /// `epochs_done` as it goes. `on_batch` (optional) is called after every minibatch with
  /// (batches done in this epoch, batches per epoch) and may stop training by returning
  /// false or throwing (e.g. Ctrl-C); `on_epoch` (optional) after every epoch.
  /// On an exception inside an epoch the model and `adam` are restored to the state at the
  /// start of that epoch before it propagates (Ctrl-C leaves the last complete epoch).
  std::vector<EpochReport> fit(const TrajectoryWindows<S>& data, const FitOptions& opt,
                               AdamState<S>& adam, int& epochs_done, const EpochCallback& on_epoch,
                               const ProgressCallback& on_batch);

 private:
  struct Workspace;
  struct Sums;
  Sums forward_all(const TrajectoryWindows<S>& data, const Index* ids, Index n, bool keep);
  LossParts combine(const Sums& s, Index n) const;
  void backward_all(const Sums& s, Index n, Vec& grad);

  /// Column chunks a minibatch is split into (threads with the batch split, else 1).
  int chunks() const { return layers_ ? 1 : pool_->size(); }
  /// The kernels a chunk's passes use: split across the pool (layer split) or on the caller.
  LayerKernels<S> chunk_kernels() const;

  KoopmanAutoencoder<S>& model_;
  LossWeights weights_;
  std::unique_ptr<WorkerPool> pool_;
  bool layers_ = false;
  std::vector<std::unique_ptr<Workspace>> work_;
  // fit's gradient and its copy of θ, m, v at the start of an epoch (reused across calls).
  Vec grad_, backup_theta_, backup_m_, backup_v_;
};

}  // namespace softkoop::koopman::deep
