#pragma once
// EDMD dictionary with delays (docs/theory/koopman.md §2; Bruder et al. 2020).
//
// Delay state (Bruder ordering), dimension n_zeta = p (d + 1) + m d:
//     zeta_k = [y_k, y_{k-1}, ..., y_{k-d}, u_{k-1}, ..., u_{k-d}]
// Lifted state, dimension N = n_zeta + n_monomials + n_rbf + 1:
//     psi(zeta) = [zeta ; monomials of total degree 2..P ; RBFs ; 1]
// zeta comes first so that C = [I_p 0] selects y_k, and the constant is last (thesis §2.2.2:
// "the first 18 to be the output, then 28 delay coordinates, and a constant 1").
// All quantities are in *scaled* coordinates (outputs/inputs mapped to [-1, 1]).
//
// Layout: a trajectory is stored time-major like numpy: Y is (T, p) row-major, i.e. each
// sample is a contiguous row. Lifted blocks are returned column-per-sample (N x K,
// column-major), which is what the Gram accumulation consumes.

#include <cstdint>
#include <vector>

#include "softkoop/common/types.hpp"

namespace softkoop::koopman {

/// Radial basis function family for the extra dictionary terms.
enum class RbfKind {
  None,
  ThinPlate,  ///< phi(r) = r^2 log r (0 at r = 0)
  Gaussian,   ///< phi(r) = exp(-(shape r)^2)
};

/// Everything that defines a dictionary; stored with an identified model (save/load).
struct DictionarySpec {
  Index n_outputs = 0;  ///< p
  Index n_inputs = 0;   ///< m
  Index delays = 0;     ///< d >= 0
  Index degree = 1;     ///< P >= 1: monomials of total degree 2..P are added
  RbfKind rbf = RbfKind::None;
  MatX rbf_centres;        ///< (n_rbf, n_zeta) centres in scaled delay-state coordinates
  double rbf_shape = 1.0;  ///< Gaussian shape parameter (1 / length scale); unused for thin plate
};

/// Evaluates psi(zeta) and builds delay states from histories or trajectories.
class Dictionary {
 public:
  /// Validates the spec (sizes, finiteness, centres' width = n_zeta). Throws InvalidArgument.
  explicit Dictionary(DictionarySpec spec);

  const DictionarySpec& spec() const { return spec_; }
  Index n_outputs() const { return spec_.n_outputs; }
  Index n_inputs() const { return spec_.n_inputs; }
  Index delays() const { return spec_.delays; }
  /// Dimension of the delay state zeta.
  Index n_zeta() const { return n_zeta_; }
  /// Number of monomials of total degree 2..P (each exponent combination once).
  Index n_monomials() const { return static_cast<Index>(mono_parent_.size()); }
  Index n_rbf() const { return spec_.rbf == RbfKind::None ? 0 : spec_.rbf_centres.rows(); }
  /// Total dictionary size N.
  Index n_features() const { return n_zeta_ + n_monomials() + n_rbf() + 1; }
  /// Index of the first extra (monomial / RBF) term; the constant is at n_features() - 1.
  Index extra_begin() const { return n_zeta_; }

  /// Exponents of monomial j (length n_zeta), for documentation and tests.
  std::vector<int> monomial_exponents(Index j) const;

  /// psi of each column of Zeta (n_zeta x K) into Psi (N x K).
  void lift_columns(CRef<MatX> Zeta, Ref<MatX> Psi) const;

  /// Delay state from histories, oldest first: Yh (d + 1, p) row-major, Uh (d, m) row-major.
  VecX delay_state(CRef<RowMatX> Yh, CRef<RowMatX> Uh) const;

  /// Delay states of samples k = k0 .. k0 + K - 1 of a trajectory Y (T, p), U (T, m) (row-major,
  /// numpy layout) into the columns of Zeta (n_zeta x K). Requires k0 >= d and k0 + K <= T.
  void delay_states(CRef<RowMatX> Y, CRef<RowMatX> U, Index k0, Index K, Ref<MatX> Zeta) const;

 private:
  DictionarySpec spec_;
  Index n_zeta_ = 0;
  // Monomial j (degree >= 2) = value(mono_parent_[j]) * zeta[mono_var_[j]], where a parent
  // index < n_zeta is the linear term zeta[parent] and otherwise monomial (parent - n_zeta).
  // Generated with non-decreasing variable indices, so every exponent combination appears once.
  std::vector<Index> mono_parent_;
  std::vector<Index> mono_var_;
};

}  // namespace softkoop::koopman
