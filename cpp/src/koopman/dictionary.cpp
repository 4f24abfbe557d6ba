#include "softkoop/koopman/dictionary.hpp"

#include <cmath>
#include <sstream>

#include "softkoop/common/checks.hpp"

namespace softkoop::koopman {

Dictionary::Dictionary(DictionarySpec spec) : spec_(std::move(spec)) {
  require(spec_.n_outputs >= 1, "n_outputs: must be >= 1");
  require(spec_.n_inputs >= 0, "n_inputs: must be >= 0");
  require(spec_.delays >= 0, "delays: must be >= 0");
  require(spec_.degree >= 1, "degree: must be >= 1");
  n_zeta_ = spec_.n_outputs * (spec_.delays + 1) + spec_.n_inputs * spec_.delays;
  if (spec_.rbf != RbfKind::None) {
    require(spec_.rbf_centres.rows() >= 1, "rbf_centres: at least one centre is needed");
    if (spec_.rbf_centres.cols() != n_zeta_) {
      std::ostringstream os;
      os << "rbf_centres: expected " << n_zeta_ << " columns (the delay-state dimension), got "
         << spec_.rbf_centres.cols();
      throw InvalidArgument(os.str());
    }
    require_finite(spec_.rbf_centres, "rbf_centres");
    require(std::isfinite(spec_.rbf_shape) && spec_.rbf_shape > 0,
            "rbf_shape: must be finite and > 0");
  } else {
    spec_.rbf_centres.resize(0, n_zeta_);
  }
  // Monomials by increasing degree; each term remembers its last (largest) variable so that the
  // next degree only multiplies by variables >= it: one representative per exponent multiset.
  std::vector<Index> last_var;
  Index prev_begin = 0, prev_end = 0;  // range of degree-(q-1) terms in "extended" indexing
  for (Index q = 2; q <= spec_.degree; ++q) {
    Index begin = n_zeta_ + static_cast<Index>(mono_parent_.size());
    if (q == 2) {
      for (Index i = 0; i < n_zeta_; ++i)
        for (Index j = i; j < n_zeta_; ++j) {
          mono_parent_.push_back(i);
          mono_var_.push_back(j);
          last_var.push_back(j);
        }
    } else {
      for (Index t = prev_begin; t < prev_end; ++t) {
        Index lv = last_var[static_cast<size_t>(t - n_zeta_)];
        for (Index j = lv; j < n_zeta_; ++j) {
          mono_parent_.push_back(t);
          mono_var_.push_back(j);
          last_var.push_back(j);
        }
      }
    }
    prev_begin = begin;
    prev_end = n_zeta_ + static_cast<Index>(mono_parent_.size());
    require(mono_parent_.size() < 2000000,
            "degree: the monomial dictionary would exceed 2e6 terms; lower degree or delays");
  }
}

std::vector<int> Dictionary::monomial_exponents(Index j) const {
  require(j >= 0 && j < n_monomials(), "monomial index out of range");
  std::vector<int> e(static_cast<size_t>(n_zeta_), 0);
  Index t = n_zeta_ + j;
  while (t >= n_zeta_) {
    size_t k = static_cast<size_t>(t - n_zeta_);
    e[static_cast<size_t>(mono_var_[k])] += 1;
    t = mono_parent_[k];
  }
  e[static_cast<size_t>(t)] += 1;
  return e;
}

void Dictionary::lift_columns(CRef<MatX> Zeta, Ref<MatX> Psi) const {
  require(Zeta.rows() == n_zeta_, "zeta: wrong number of rows for this dictionary");
  require(Psi.rows() == n_features() && Psi.cols() == Zeta.cols(), "psi: wrong output shape");
  const Index K = Zeta.cols();
  const Index nm = n_monomials();
  const Index nr = n_rbf();
  Psi.topRows(n_zeta_) = Zeta;
  for (Index j = 0; j < nm; ++j) {
    // Parents always precede children, so the parent row is already filled.
    Psi.row(n_zeta_ + j) = Psi.row(mono_parent_[static_cast<size_t>(j)])
                               .cwiseProduct(Zeta.row(mono_var_[static_cast<size_t>(j)]));
  }
  if (nr > 0) {
    const MatX& Cc = spec_.rbf_centres;
    const Index off = n_zeta_ + nm;
    for (Index k = 0; k < K; ++k) {
      for (Index c = 0; c < nr; ++c) {
        double r2 = (Cc.row(c).transpose() - Zeta.col(k)).squaredNorm();
        double v;
        if (spec_.rbf == RbfKind::Gaussian) {
          v = std::exp(-spec_.rbf_shape * spec_.rbf_shape * r2);
        } else {
          v = r2 > 0.0 ? 0.5 * r2 * std::log(r2) : 0.0;  // r^2 log r = r^2 log(r^2) / 2
        }
        Psi(off + c, k) = v;
      }
    }
  }
  Psi.row(n_features() - 1).setOnes();
}

VecX Dictionary::delay_state(CRef<RowMatX> Yh, CRef<RowMatX> Uh) const {
  const Index p = spec_.n_outputs, m = spec_.n_inputs, d = spec_.delays;
  require_shape(Yh, d + 1, p, "y_hist");
  require_shape(Uh, d, m, "u_hist");
  VecX z(n_zeta_);
  // Oldest first in the history; newest first in zeta.
  for (Index i = 0; i <= d; ++i) z.segment(i * p, p) = Yh.row(d - i).transpose();
  for (Index i = 0; i < d; ++i) z.segment(p * (d + 1) + i * m, m) = Uh.row(d - 1 - i).transpose();
  return z;
}

void Dictionary::delay_states(CRef<RowMatX> Y, CRef<RowMatX> U, Index k0, Index K,
                              Ref<MatX> Zeta) const {
  const Index p = spec_.n_outputs, m = spec_.n_inputs, d = spec_.delays;
  require(Y.cols() == p && U.cols() == m && U.rows() == Y.rows(), "trajectory: wrong shape");
  require(k0 >= d && K >= 0 && k0 + K <= Y.rows(), "trajectory: sample range out of bounds");
  require(Zeta.rows() == n_zeta_ && Zeta.cols() == K, "zeta: wrong output shape");
  for (Index c = 0; c < K; ++c) {
    const Index k = k0 + c;
    for (Index i = 0; i <= d; ++i) Zeta.col(c).segment(i * p, p) = Y.row(k - i).transpose();
    for (Index i = 1; i <= d; ++i)
      Zeta.col(c).segment(p * (d + 1) + (i - 1) * m, m) = U.row(k - i).transpose();
  }
}

}  // namespace softkoop::koopman
