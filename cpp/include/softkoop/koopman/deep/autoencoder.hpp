#pragma once
// Deep Koopman autoencoder with control (docs/theory/koopman.md §5, thesis ch. 3, fig. 3.2):
//
//   encoder ψ : y ∈ R^p → z ∈ R^N        dense layers, hidden activation f, linear last layer
//   Koopman  : z⁺ = K z + B u, u ∈ R^m   one linear layer without bias
//   decoder ψ⁻¹: z → y                   dense layers, hidden activation f, linear last layer
//
// State-inclusive variant (Architecture::state_inclusive): the lifted state
// carries the network input x̂ itself,
//
//   z = [x̂; φ(x̂)] ∈ R^{n_outputs + N}      φ = the encoder MLP (N = encoder.back())
//   z⁺ = K z + B u + c                      c: a Koopman bias (the "1" of an EDMD dictionary)
//   ŷ = z[0:p] + r(z[n_outputs:])           p = n_decoded leading rows of x̂ (the outputs y);
//                                          r = the decoder MLP (optional, last layer zero-
//                                          initialised) acting on the φ block only
//
// so the physical outputs are an exact linear selection of z, reconstruction is exact while
// r = 0, and K, B, c can be initialised from an EDMD fit of x̂ (the Python layer does).
//
// Bilinear latent dynamics (Architecture::bilinear; Bruder, Fu & Vasudevan, RA-L 2021, eq. 5),
// with either network:
//
//   z⁺ = K z + B u + Σ_i u_i H_i z (+ c)    H = [H_1 … H_m] (N_z × N_z·m), zero-initialised
//
// so an untrained bilinear network is the linear one. The term is one product H (u ⊗ z), with
// u ⊗ z = [u_1 z; …; u_m z] (N_z·m per sample), so it runs as one GEMM per step like K z.
//
// Kinematic decoder (Architecture::kinematic, thesis network only): the decoder MLP outputs a
// bending state per output block and ŷ is its exact forward kinematics, optionally plus a
// residual (kinematic_decoder.hpp). The residual rows of the MLP's last layer start at zero.
//
// All parameters live in one contiguous vector θ (so Adam and gradient reductions are single
// vector operations); `layout()` names the blocks. Matrices inside θ are column-major, a dense
// layer's weight W is (out × in) and computes a = f(W x + b). Batches are matrices with one
// sample per *column* (features × batch) so that every layer is a single GEMM.

#include <Eigen/Core>
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "softkoop/koopman/deep/activation.hpp"
#include "softkoop/koopman/deep/kinematic_decoder.hpp"
#include "softkoop/detail/deep_kernels.hpp"
#include "softkoop/koopman/deep/layer_kernels.hpp"

namespace softkoop::koopman::deep {

using Index = Eigen::Index;
template <class S>
using MatT = Eigen::Matrix<S, Eigen::Dynamic, Eigen::Dynamic>;
template <class S>
using VecT = Eigen::Matrix<S, Eigen::Dynamic, 1>;

/// Network shape. encoder: widths of the encoder layers after the input (last = latent N);
/// decoder: widths of the decoder layers before the output (first must equal N). The thesis
/// arm network is p = 18, encoder {72, 72, 72, 48}, decoder {48, 72, 72, 72}: four dense layers
/// each way (18→72→72→72→48 and 48→72→72→72→18).
/// n_outputs is the width of the network input x̂ (the encoder's input).
/// state_inclusive (see the file comment): z = [x̂; φ(x̂)], a Koopman bias c, and the decoder
/// outputs the first n_decoded rows of x̂ (0 = all n_outputs); `decoder` may then be empty
/// (ŷ is the pure selection, no residual MLP).
struct Architecture {
  Index n_outputs = 0;
  Index n_inputs = 0;
  std::vector<Index> encoder;
  std::vector<Index> decoder;
  Activation activation = Activation::Elu;
  bool state_inclusive = false;
  Index n_decoded = 0;
  bool bilinear = false;
  /// Kinematic decoder head (null: the decoder MLP outputs ŷ itself).
  std::shared_ptr<const KinematicDecoder> kinematic;

  /// Throws InvalidArgument naming the offending field (empty lists, widths < 1,
  /// encoder output width != decoder input width, n_outputs < 1, n_inputs < 0,
  /// n_decoded outside [0, n_outputs] or set without state_inclusive).
  void validate() const;
  /// Width N_z of the lifted state z (encoder.back(), plus n_outputs if state-inclusive).
  Index latent() const { return state_inclusive ? n_outputs + encoder.back() : encoder.back(); }
  /// Width of the encoder MLP's output φ (= latent() unless state-inclusive).
  Index features() const { return encoder.back(); }
  /// Rows of the decoder output ŷ (the loss targets are the first decoded() rows of x̂).
  Index decoded() const { return state_inclusive && n_decoded > 0 ? n_decoded : n_outputs; }
  /// Whether the decoder has an MLP (always, except a state-inclusive network without residual).
  bool has_decoder_mlp() const { return !decoder.empty(); }
  /// Rows of the decoder MLP's output (decoded(), or the kinematic head's input).
  Index decoder_mlp_outputs() const { return kinematic ? kinematic->input_rows() : decoded(); }
};

/// One named block of θ: a (rows × cols) column-major matrix starting at `offset`.
/// `decayed` blocks (all weight matrices, K and B; not biases) carry the l2 weight decay.
struct ParameterBlock {
  std::string name;
  Index rows = 0, cols = 0, offset = 0;
  bool decayed = false;
};

/// A dense layer inside θ: a = f(W x + b), W (out × in) at w_offset, b (out) at b_offset.
struct DenseLayer {
  Index in = 0, out = 0, w_offset = 0, b_offset = 0;
  Activation activation = Activation::Identity;
};

template <class S>
class KoopmanAutoencoder {
 public:
  using Mat = MatT<S>;
  using Vec = VecT<S>;
  using ConstMap = Eigen::Map<const Mat>;

  /// Weights and biases ~ U(-1/√fan_in, 1/√fan_in) (torch.nn.Linear's default), K = I,
  /// B ~ U(-1/√N, 1/√N), drawn from a 64-bit Mersenne twister seeded with `seed`.
  /// State-inclusive: additionally the Koopman bias c = 0 and the decoder MLP's last layer
  /// (weight and bias) = 0, so ŷ starts as the exact selection of x̂'s first rows.
  KoopmanAutoencoder(Architecture arch, std::uint64_t seed);

  const Architecture& architecture() const { return arch_; }
  const std::vector<ParameterBlock>& layout() const { return layout_; }
  const std::vector<DenseLayer>& encoder_layers() const { return encoder_; }
  const std::vector<DenseLayer>& decoder_layers() const { return decoder_; }
  Index n_parameters() const { return theta_.size(); }

  const Vec& parameters() const { return theta_; }
  Vec& parameters() { return theta_; }
  /// Replace θ; throws InvalidArgument on a size mismatch or non-finite entries.
  void set_parameters(const Vec& theta);

  ConstMap koopman_matrix() const {
    return ConstMap(theta_.data() + k_offset_, latent(), latent());
  }
  ConstMap input_matrix() const {
    return ConstMap(theta_.data() + b_offset_, latent(), arch_.n_inputs);
  }
  /// H = [H_1 … H_m] (N_z × N_z·m) of a bilinear network; an empty map otherwise.
  ConstMap bilinear_matrix() const {
    return ConstMap(theta_.data() + (h_offset_ >= 0 ? h_offset_ : 0), latent(),
                    h_offset_ >= 0 ? latent() * arch_.n_inputs : 0);
  }
  /// Offset of H in θ; -1 unless bilinear.
  Index bilinear_offset() const { return h_offset_; }
  Index koopman_offset() const { return k_offset_; }
  Index input_offset() const { return b_offset_; }
  /// Offset of the Koopman bias c (latent entries) in θ; -1 unless state-inclusive.
  Index koopman_bias_offset() const { return c_offset_; }
  Index latent() const { return arch_.latent(); }

  /// ψ(Y): Y (n_outputs × n) → Z (N_z × n); state-inclusive: Z = [Y; φ(Y)].
  Mat encode(const Mat& Y) const;
  /// ψ⁻¹(Z): Z (N_z × n) → Ŷ (decoded() × n).
  Mat decode(const Mat& Z) const;
  /// Latent rollout z_{t+1} = K z_t + B u_t (+ Σ_i u_i H_i z_t if bilinear, + c if
  /// state-inclusive) of n_traj trajectories.
  /// Z0 (N × n_traj); U (m × n_traj·T), column b·T + t is u_t of trajectory b.
  /// Returns (N × n_traj·(T+1)), column b·(T+1) + t is z_t of trajectory b.
  Mat rollout_latent(const Mat& Z0, const Mat& U, Index T) const;

 private:
  Architecture arch_;
  std::vector<ParameterBlock> layout_;
  std::vector<DenseLayer> encoder_, decoder_;
  Index k_offset_ = 0, b_offset_ = 0, c_offset_ = -1, h_offset_ = -1;
  Vec theta_;
};

/// u ⊗ z per column: out (N·m × n), rows i·N .. i·N+N-1 = U(i, ·) ⊙ Z (the regressors of the
/// bilinear term H (u ⊗ z)). Z (N × n) and U (m × n) with leading dimensions ldz, ldu.
template <class S>
void input_state_products(Index N, Index m, Index n, const S* Z, Index ldz, const S* U, Index ldu,
                          S* out);

/// Forward pass through `layers` (parameters θ): acts[0] = x, acts[l+1] = output of layer l.
/// `acts` is resized as needed and reused between calls (no reallocation at equal sizes).
template <class S>
void mlp_forward(const VecT<S>& theta, const std::vector<DenseLayer>& layers, const MatT<S>& x,
                 std::vector<MatT<S>>& acts);

/// Backward pass. On entry g = ∂L/∂(output) (out × n); on exit, if need_input_grad,
/// g = ∂L/∂x (in × n). Weight and bias gradients are *added* into grad (same layout as θ).
template <class S>
void mlp_backward(const VecT<S>& theta, const std::vector<DenseLayer>& layers,
                  const std::vector<MatT<S>>& acts, MatT<S>& g, VecT<S>& grad,
                  bool need_input_grad);

/// The same passes with every kernel call split across the threads of `lk` (layer_kernels.hpp;
/// equal results for any thread count). The two above run on the calling thread.
/// overwrite: the layers' weight and bias gradients are written into grad instead of added
/// (the caller need not zero them first: for the grid network that saves a pass over 16 M
/// entries and the read of each ∂W by its GEMM).
template <class S>
void mlp_forward(const LayerKernels<S>& lk, const VecT<S>& theta,
                 const std::vector<DenseLayer>& layers, const MatT<S>& x,
                 std::vector<MatT<S>>& acts);
template <class S>
void mlp_backward(const LayerKernels<S>& lk, const VecT<S>& theta,
                  const std::vector<DenseLayer>& layers, const std::vector<MatT<S>>& acts,
                  MatT<S>& g, VecT<S>& grad, bool need_input_grad, bool overwrite = false);

}  // namespace softkoop::koopman::deep
