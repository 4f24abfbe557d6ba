#include "softkoop/koopman/deep/autoencoder.hpp"

#include <algorithm>
#include <cmath>
#include <random>
#include <sstream>

#include "softkoop/common/checks.hpp"
#include "softkoop/detail/deep_kernels.hpp"

namespace softkoop::koopman::deep {

void Architecture::validate() const {
  require(n_outputs >= 1, "n_outputs: must be >= 1 (number of output channels p)");
  require(n_inputs >= 0, "n_inputs: must be >= 0");
  require(!encoder.empty(),
          "encoder: needs at least one layer width (the last is the latent size)");
  require(!decoder.empty() || state_inclusive,
          "decoder: needs at least one width (the first is the latent size, as encoder[-1])");
  for (Index w : encoder) require(w >= 1, "encoder: layer widths must be >= 1");
  for (Index w : decoder) require(w >= 1, "decoder: layer widths must be >= 1");
  if (!decoder.empty() && encoder.back() != decoder.front()) {
    std::ostringstream os;
    os << "decoder: input width decoder[0] = " << decoder.front()
       << " must equal the encoder output width encoder[-1] = " << encoder.back();
    throw InvalidArgument(os.str());
  }
  require(n_decoded >= 0 && n_decoded <= n_outputs,
          "n_decoded: must be in [0, n_outputs] (0 = decode all network inputs)");
  require(n_decoded == 0 || state_inclusive,
          "n_decoded: only a state-inclusive network decodes a leading part of its input");
  if (kinematic) {
    require(!state_inclusive,
            "kinematic: the kinematic decoder is a thesis-network decoder (state_inclusive=False)");
    require(kinematic->output_rows() == decoded(),
            "kinematic: the forward kinematics' outputs (n_blocks * 3 * n_points) must equal the "
            "network's decoded outputs");
  }
  require(!bilinear || n_inputs >= 1,
          "bilinear: the bilinear term sum_i u_i H_i z needs n_inputs >= 1 (use linear dynamics "
          "without inputs)");
}

namespace {

// U(-bound, bound) from a 53-bit (double) or 24-bit (float) mantissa draw; written out so the
// initial weights are the same with every standard library.
template <class S>
S uniform(std::mt19937_64& rng, double bound) {
  const double u = static_cast<double>(rng() >> 11) * (1.0 / 9007199254740992.0);  // [0, 1)
  return S((2.0 * u - 1.0) * bound);
}

}  // namespace

template <class S>
KoopmanAutoencoder<S>::KoopmanAutoencoder(Architecture arch, std::uint64_t seed)
    : arch_(std::move(arch)) {
  arch_.validate();
  Index offset = 0;
  auto add_block = [&](const std::string& name, Index rows, Index cols, bool decayed) {
    layout_.push_back({name, rows, cols, offset, decayed});
    offset += rows * cols;
    return layout_.back().offset;
  };
  auto add_mlp = [&](const std::string& prefix, const std::vector<Index>& dims,
                     std::vector<DenseLayer>& layers) {
    for (std::size_t l = 0; l + 1 < dims.size(); ++l) {
      DenseLayer L;
      L.in = dims[l];
      L.out = dims[l + 1];
      L.w_offset = add_block(prefix + "." + std::to_string(l) + ".weight", L.out, L.in, true);
      L.b_offset = add_block(prefix + "." + std::to_string(l) + ".bias", L.out, 1, false);
      L.activation = (l + 2 == dims.size()) ? Activation::Identity : arch_.activation;
      layers.push_back(L);
    }
  };
  std::vector<Index> enc_dims{arch_.n_outputs};
  enc_dims.insert(enc_dims.end(), arch_.encoder.begin(), arch_.encoder.end());
  add_mlp("encoder", enc_dims, encoder_);
  k_offset_ = add_block("K", latent(), latent(), true);
  b_offset_ = add_block("B", latent(), arch_.n_inputs, true);
  if (arch_.state_inclusive) c_offset_ = add_block("koopman.bias", latent(), 1, false);
  if (arch_.bilinear) h_offset_ = add_block("H", latent(), latent() * arch_.n_inputs, true);
  if (arch_.has_decoder_mlp()) {
    std::vector<Index> dec_dims(arch_.decoder.begin(), arch_.decoder.end());
    dec_dims.push_back(arch_.decoder_mlp_outputs());
    add_mlp("decoder", dec_dims, decoder_);
  }

  theta_.resize(offset);
  std::mt19937_64 rng(seed);
  auto init_mlp = [&](const std::vector<DenseLayer>& layers) {
    for (const auto& L : layers) {
      const double bound = 1.0 / std::sqrt(static_cast<double>(L.in));
      for (Index i = 0; i < L.out * L.in; ++i) theta_[L.w_offset + i] = uniform<S>(rng, bound);
      for (Index i = 0; i < L.out; ++i) theta_[L.b_offset + i] = uniform<S>(rng, bound);
    }
  };
  init_mlp(encoder_);
  Eigen::Map<Mat>(theta_.data() + k_offset_, latent(), latent()).setIdentity();
  const double bound = 1.0 / std::sqrt(static_cast<double>(latent()));
  for (Index i = 0; i < latent() * arch_.n_inputs; ++i)
    theta_[b_offset_ + i] = uniform<S>(rng, bound);
  init_mlp(decoder_);
  // H = 0: the bilinear network starts as the linear one (its gradient g (u ⊗ z)ᵀ is not zero).
  if (h_offset_ >= 0) theta_.segment(h_offset_, latent() * latent() * arch_.n_inputs).setZero();
  if (arch_.kinematic && arch_.kinematic->residual()) {
    // A zero residual: the untrained kinematic decoder is the forward kinematics alone.
    const DenseLayer& L = decoder_.back();
    const Index r0 = arch_.kinematic->input_rows() - arch_.kinematic->output_rows();
    Eigen::Map<Mat>(theta_.data() + L.w_offset, L.out, L.in).bottomRows(L.out - r0).setZero();
    theta_.segment(L.b_offset + r0, L.out - r0).setZero();
  }
  if (arch_.state_inclusive) {
    // c = 0 and a zero last decoder layer: ŷ = x̂[0:p] exactly until training moves them
    // (the residual's hidden layers keep their random draws, so its gradient is not zero).
    theta_.segment(c_offset_, latent()).setZero();
    if (!decoder_.empty()) {
      const DenseLayer& L = decoder_.back();
      theta_.segment(L.w_offset, L.out * L.in).setZero();
      theta_.segment(L.b_offset, L.out).setZero();
    }
  }
}

template <class S>
void KoopmanAutoencoder<S>::set_parameters(const Vec& theta) {
  if (theta.size() != theta_.size()) {
    std::ostringstream os;
    os << "parameters: expected " << theta_.size() << " values for this architecture, got "
       << theta.size();
    throw InvalidArgument(os.str());
  }
  require(theta.allFinite(), "parameters: contain NaN or inf");
  theta_ = theta;
}

template <class S>
MatT<S> KoopmanAutoencoder<S>::encode(const Mat& Y) const {
  require(Y.rows() == arch_.n_outputs, "Y: number of output channels does not match the network");
  std::vector<Mat> acts;
  mlp_forward(theta_, encoder_, Y, acts);
  if (!arch_.state_inclusive) return std::move(acts.back());
  Mat Z(latent(), Y.cols());
  Z.topRows(arch_.n_outputs) = Y;
  Z.bottomRows(arch_.features()) = acts.back();
  return Z;
}

template <class S>
MatT<S> KoopmanAutoencoder<S>::decode(const Mat& Z) const {
  require(Z.rows() == latent(), "Z: latent width does not match the network");
  std::vector<Mat> acts;
  if (!arch_.state_inclusive) {
    mlp_forward(theta_, decoder_, Z, acts);
    if (!arch_.kinematic) return std::move(acts.back());
    Mat Q, Y;
    arch_.kinematic->forward(acts.back(), Q, Y);
    return Y;
  }
  Mat Y = Z.topRows(arch_.decoded());
  if (!decoder_.empty()) {
    mlp_forward(theta_, decoder_, Mat(Z.bottomRows(arch_.features())), acts);
    Y += acts.back();
  }
  return Y;
}

template <class S>
MatT<S> KoopmanAutoencoder<S>::rollout_latent(const Mat& Z0, const Mat& U, Index T) const {
  const Index nb = Z0.cols();
  require(Z0.rows() == latent(), "z0: latent width does not match the network");
  require(T >= 0 && U.rows() == arch_.n_inputs && U.cols() == nb * T,
          "U: expected n_inputs rows and n_traj * T columns");
  const auto K = koopman_matrix();
  const auto B = input_matrix();
  Mat out(latent(), nb * (T + 1));
  const auto H = bilinear_matrix();
  const Index m = arch_.n_inputs;
  Mat z = Z0, ut(m, nb), next(latent(), nb), uz(h_offset_ >= 0 ? latent() * m : 0, nb);
  for (Index b = 0; b < nb; ++b) out.col(b * (T + 1)) = z.col(b);
  for (Index t = 0; t < T; ++t) {
    for (Index b = 0; b < nb; ++b) ut.col(b) = U.col(b * T + t);
    next.noalias() = K * z;
    next.noalias() += B * ut;
    if (h_offset_ >= 0 && m > 0) {
      input_state_products(latent(), m, nb, z.data(), latent(), ut.data(), m, uz.data());
      next.noalias() += H * uz;
    }
    if (c_offset_ >= 0)
      next.colwise() += Eigen::Map<const Vec>(theta_.data() + c_offset_, latent());
    z.swap(next);
    for (Index b = 0; b < nb; ++b) out.col(b * (T + 1) + t + 1) = z.col(b);
  }
  return out;
}

template <class S>
void input_state_products(Index N, Index m, Index n, const S* Z, Index ldz, const S* U, Index ldu,
                          S* out) {
  const Index ld = N * m;
  for (Index b = 0; b < n; ++b) {
    const S* z = Z + b * ldz;
    S* o = out + b * ld;
    for (Index i = 0; i < m; ++i) {
      const S ui = U[b * ldu + i];
      for (Index r = 0; r < N; ++r) o[i * N + r] = ui * z[r];
    }
  }
}

template <class S>
void mlp_forward(const VecT<S>& theta, const std::vector<DenseLayer>& layers, const MatT<S>& x,
                 std::vector<MatT<S>>& acts) {
  mlp_forward(LayerKernels<S>(kernels::table<S>(), nullptr), theta, layers, x, acts);
}

template <class S>
void mlp_forward(const LayerKernels<S>& k, const VecT<S>& theta,
                 const std::vector<DenseLayer>& layers, const MatT<S>& x,
                 std::vector<MatT<S>>& acts) {
  acts.resize(layers.size() + 1);
  acts[0] = x;
  for (std::size_t l = 0; l < layers.size(); ++l) {
    const DenseLayer& L = layers[l];
    MatT<S>& a = acts[l + 1];
    a.resize(L.out, x.cols());
    k.dense_forward(L.activation, L.out, x.cols(), L.in, theta.data() + L.w_offset, L.out,
                    acts[l].data(), L.in, theta.data() + L.b_offset, a.data(), L.out);
  }
}

template <class S>
void mlp_backward(const VecT<S>& theta, const std::vector<DenseLayer>& layers,
                  const std::vector<MatT<S>>& acts, MatT<S>& g, VecT<S>& grad,
                  bool need_input_grad) {
  mlp_backward(LayerKernels<S>(kernels::table<S>(), nullptr), theta, layers, acts, g, grad,
               need_input_grad);
}

template <class S>
void mlp_backward(const LayerKernels<S>& k, const VecT<S>& theta,
                  const std::vector<DenseLayer>& layers, const std::vector<MatT<S>>& acts,
                  MatT<S>& g, VecT<S>& grad, bool need_input_grad, bool overwrite) {
  const Index n = g.cols();
  if (layers.empty()) return;
  // Input gradients of the hidden layers ping-pong between two per-thread buffers sized for
  // the widest layer, so steady-state training does not allocate; only the last one is copied
  // back into g.
  static thread_local VecT<S> buffers[2];
  Index widest = 0;
  for (const auto& L : layers) widest = std::max(widest, L.in);
  for (auto& b : buffers)
    if (b.size() < widest * n) b.resize(widest * n);
  // ∂L/∂(W x + b) of the top layer; the lower layers get theirs from the fused input-gradient
  // pass of the layer above.
  k.activation_backward(layers.back().activation, g.data(), acts.back().data(), g.size());
  const S* gl = g.data();  // ∂L/∂(W x + b) of layer l
  int next = 0;
  for (std::size_t l = layers.size(); l-- > 0;) {
    const DenseLayer& L = layers[l];
    k.gemm(false, true, L.out, L.in, n, gl, L.out, acts[l].data(), L.in, grad.data() + L.w_offset,
           L.out, !overwrite);  // ∂W (+)= g xᵀ
    if (overwrite) std::fill(grad.data() + L.b_offset, grad.data() + L.b_offset + L.out, S(0));
    k.add_row_sums(gl, L.out, n, L.out, grad.data() + L.b_offset);  // ∂b += g 1
    if (l > 0 || need_input_grad) {
      // ∂x = Wᵀ g, times f' of the layer below (whose output x is): its pre-activation grad.
      const Activation below = l > 0 ? layers[l - 1].activation : Activation::Identity;
      S* dst = buffers[next].data();
      k.dense_input_grad(below, L.in, n, L.out, theta.data() + L.w_offset, L.out, gl, L.out,
                         acts[l].data(), L.in, dst, L.in);
      gl = dst;
      next ^= 1;
    }
  }
  if (need_input_grad) g = Eigen::Map<const MatT<S>>(gl, layers.front().in, n);
}

template void input_state_products<float>(Index, Index, Index, const float*, Index, const float*,
                                          Index, float*);
template void input_state_products<double>(Index, Index, Index, const double*, Index, const double*,
                                           Index, double*);
template class KoopmanAutoencoder<float>;
template class KoopmanAutoencoder<double>;
template void mlp_forward<float>(const VecT<float>&, const std::vector<DenseLayer>&,
                                 const MatT<float>&, std::vector<MatT<float>>&);
template void mlp_forward<double>(const VecT<double>&, const std::vector<DenseLayer>&,
                                  const MatT<double>&, std::vector<MatT<double>>&);
template void mlp_backward<float>(const VecT<float>&, const std::vector<DenseLayer>&,
                                  const std::vector<MatT<float>>&, MatT<float>&, VecT<float>&,
                                  bool);
template void mlp_backward<double>(const VecT<double>&, const std::vector<DenseLayer>&,
                                   const std::vector<MatT<double>>&, MatT<double>&, VecT<double>&,
                                   bool);
template void mlp_forward<float>(const LayerKernels<float>&, const VecT<float>&,
                                 const std::vector<DenseLayer>&, const MatT<float>&,
                                 std::vector<MatT<float>>&);
template void mlp_forward<double>(const LayerKernels<double>&, const VecT<double>&,
                                  const std::vector<DenseLayer>&, const MatT<double>&,
                                  std::vector<MatT<double>>&);
template void mlp_backward<float>(const LayerKernels<float>&, const VecT<float>&,
                                  const std::vector<DenseLayer>&, const std::vector<MatT<float>>&,
                                  MatT<float>&, VecT<float>&, bool, bool);
template void mlp_backward<double>(const LayerKernels<double>&, const VecT<double>&,
                                   const std::vector<DenseLayer>&, const std::vector<MatT<double>>&,
                                   MatT<double>&, VecT<double>&, bool, bool);

}  // namespace softkoop::koopman::deep
