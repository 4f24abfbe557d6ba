#include "softkoop/koopman/deep/adam.hpp"

#include <cmath>

#include "softkoop/common/checks.hpp"
#include "softkoop/detail/deep_kernels.hpp"

namespace softkoop::koopman::deep {

void AdamOptions::validate() const {
  require(std::isfinite(lr) && lr > 0, "lr: learning rate must be finite and > 0");
  require(beta1 >= 0 && beta1 < 1, "beta1: must be in [0, 1)");
  require(beta2 >= 0 && beta2 < 1, "beta2: must be in [0, 1)");
  require(std::isfinite(eps) && eps > 0, "eps: must be finite and > 0");
}

template <class S>
void AdamState<S>::reset(Index n) {
  m = VecT<S>::Zero(n);
  v = VecT<S>::Zero(n);
  step = 0;
}

template <class S>
AdamCoefficients<S> AdamState<S>::begin_update(Index n, const AdamOptions& opt) {
  if (m.size() != n || v.size() != n) reset(n);
  ++step;
  // Same operation order as torch's single-tensor Adam: m.lerp_(g, 1-β1), v.mul_(β2).addcmul_,
  // then θ −= step_size m / (√v / bc2 + ε); one fused pass in the ISA-dispatched kernel.
  const S bc1 = S(1) - S(std::pow(opt.beta1, static_cast<double>(step)));
  const S bc2_sqrt = S(std::sqrt(1.0 - std::pow(opt.beta2, static_cast<double>(step))));
  return {S(opt.beta1), S(opt.beta2), S(opt.lr) / bc1, bc2_sqrt, S(opt.eps)};
}

template <class S>
bool AdamState<S>::apply(VecT<S>& theta, const VecT<S>& g, const AdamCoefficients<S>& c,
                         Index begin, Index end) {
  return kernels::table<S>().adam_update(theta.data() + begin, g.data() + begin, m.data() + begin,
                                         v.data() + begin, end - begin, c.beta1, c.beta2,
                                         c.step_size, c.bc2_sqrt, c.eps);
}

template <class S>
void AdamState<S>::update(VecT<S>& theta, const VecT<S>& g, const AdamOptions& opt) {
  require(g.size() == theta.size(), "gradient: must have one entry per parameter");
  const AdamCoefficients<S> c = begin_update(theta.size(), opt);
  apply(theta, g, c, 0, theta.size());
}

template struct AdamState<float>;
template struct AdamState<double>;

}  // namespace softkoop::koopman::deep
