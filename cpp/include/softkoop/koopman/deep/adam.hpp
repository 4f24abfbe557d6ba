#pragma once
// Adam with bias correction (Kingma & Ba 2015), the update of torch.optim.Adam
// (weight_decay = 0, amsgrad = False; our l2 weight decay is a loss term instead):
//   m ← β1 m + (1−β1) g,   v ← β2 v + (1−β2) g²,
//   θ ← θ − lr · (m / (1−β1ᵗ)) / (√v / √(1−β2ᵗ) + ε).

#include "softkoop/koopman/deep/autoencoder.hpp"

namespace softkoop::koopman::deep {

struct AdamOptions {
  double lr = 1e-3, beta1 = 0.9, beta2 = 0.999, eps = 1e-8;
  void validate() const;  // lr > 0, 0 <= β < 1, ε > 0; throws InvalidArgument
};

/// The scalars of one Adam update (step t already counted): step_size = lr / (1 − β1ᵗ),
/// bc2_sqrt = √(1 − β2ᵗ).
template <class S>
struct AdamCoefficients {
  S beta1, beta2, step_size, bc2_sqrt, eps;
};

template <class S>
struct AdamState {
  VecT<S> m, v;   // first/second moment estimates, same layout as θ
  long step = 0;  // number of updates done (t)

  void reset(Index n);
  /// One update of θ with gradient g.
  void update(VecT<S>& theta, const VecT<S>& g, const AdamOptions& opt);
  /// The same update in two parts, so that it can be split over ranges of θ (threads):
  /// begin_update counts the step (resizing the moments if needed) and returns its scalars;
  /// apply updates entries [begin, end) of θ, m, v and returns whether g was finite there.
  /// Applying [0, n) in ranges whose inner boundaries are multiples of the kernels' packet size
  /// (kernels::table<S>().packet) gives bitwise the result of update().
  AdamCoefficients<S> begin_update(Index n, const AdamOptions& opt);
  bool apply(VecT<S>& theta, const VecT<S>& g, const AdamCoefficients<S>& c, Index begin,
             Index end);
};

}  // namespace softkoop::koopman::deep
