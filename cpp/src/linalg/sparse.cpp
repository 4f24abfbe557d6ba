#include "softkoop/linalg/sparse.hpp"

#include <SuiteSparseQR.hpp>
#include <cholmod.h>

#include <cmath>
#include <sstream>
#include <string>

#include "softkoop/common/checks.hpp"
#include "softkoop/common/errors.hpp"

namespace softkoop::linalg {
namespace {

// RAII wrapper of cholmod_common for the 64-bit ("l") interface.
struct Common {
  cholmod_common cc;
  Common() {
    cholmod_l_start(&cc);
    cc.print = 0;  // errors are reported through exceptions, not stderr
  }
  ~Common() { cholmod_l_finish(&cc); }
  Common(const Common&) = delete;
  Common& operator=(const Common&) = delete;
};

// A cholmod_sparse header that points into an Eigen matrix (no copy). CHOLMOD only reads it.
cholmod_sparse view(const SparseMatrix& A, int stype) {
  cholmod_sparse s{};
  s.nrow = static_cast<size_t>(A.rows());
  s.ncol = static_cast<size_t>(A.cols());
  s.nzmax = static_cast<size_t>(A.nonZeros());
  s.p = const_cast<SparseIndex*>(A.outerIndexPtr());
  s.i = const_cast<SparseIndex*>(A.innerIndexPtr());
  s.nz = nullptr;
  s.x = const_cast<double*>(A.valuePtr());
  s.z = nullptr;
  s.stype = stype;
  s.itype = CHOLMOD_LONG;
  s.xtype = CHOLMOD_REAL;
  s.dtype = CHOLMOD_DOUBLE;
  s.sorted = 1;
  s.packed = 1;
  return s;
}

cholmod_dense view(const MatX& B) {
  cholmod_dense d{};
  d.nrow = static_cast<size_t>(B.rows());
  d.ncol = static_cast<size_t>(B.cols());
  d.nzmax = d.nrow * d.ncol;
  d.d = d.nrow;
  d.x = const_cast<double*>(B.data());
  d.z = nullptr;
  d.xtype = CHOLMOD_REAL;
  d.dtype = CHOLMOD_DOUBLE;
  return d;
}

void require_finite_sparse(const SparseMatrix& A, const char* name) {
  const double* v = A.valuePtr();
  for (Index k = 0; k < A.nonZeros(); ++k)
    if (!std::isfinite(v[k])) {
      std::ostringstream os;
      os << name << ": contains a non-finite value; remove NaN/inf entries";
      throw InvalidArgument(os.str());
    }
}

}  // namespace

LstsqResult sparse_qr_lstsq(const SparseMatrix& A_in, CRef<MatX> B_in, double tol) {
  if (A_in.rows() != B_in.rows()) {
    std::ostringstream os;
    os << "B: expected " << A_in.rows() << " rows to match A (" << A_in.rows() << ", "
       << A_in.cols() << "), got " << B_in.rows();
    throw InvalidArgument(os.str());
  }
  require(A_in.rows() > 0 && A_in.cols() > 0, "A: must have at least one row and one column");
  require_finite_sparse(A_in, "A");
  require_finite(B_in, "B");
  SparseMatrix A = A_in;
  A.makeCompressed();
  if (A.nonZeros() == 0) {
    // SPQR rejects a matrix without entries; A = 0 has rank 0 and x = 0 attains the
    // residual ||B|| (numpy's minimum-norm answer too).
    LstsqResult out;
    out.x = MatX::Zero(A.cols(), B_in.cols());
    return out;
  }
  MatX B = B_in;  // SPQR wants a plain column-major block it can read
  Common common;
  cholmod_sparse As = view(A, 0);
  cholmod_dense Bs = view(B);
  cholmod_dense* X = SuiteSparseQR<double>(SPQR_ORDERING_DEFAULT, tol, &As, &Bs, &common.cc);
  if (X == nullptr || common.cc.status < CHOLMOD_OK) {
    if (X) cholmod_l_free_dense(&X, &common.cc);
    std::ostringstream os;
    os << "SuiteSparseQR failed (CHOLMOD status " << common.cc.status << ")";
    throw SolverError(os.str());
  }
  LstsqResult out;
  out.x = Eigen::Map<const MatX>(static_cast<const double*>(X->x), A.cols(), B.cols());
  out.rank = static_cast<Index>(common.cc.SPQR_istat[4]);
  out.tol_used = common.cc.SPQR_tol_used;
  cholmod_l_free_dense(&X, &common.cc);
  return out;
}

LstsqResult sparse_qr_lstsq(CRef<MatX> A, CRef<MatX> B, double tol) {
  require_finite(A, "A");
  SparseMatrix As = A.sparseView(0.0, 0.0).template cast<double>();
  return sparse_qr_lstsq(As, B, tol);
}

struct CholeskyFactor::Impl {
  Common common;
  cholmod_factor* L = nullptr;
  // False after a refactorize that failed: CHOLMOD has then overwritten L with a partial
  // factor, so solve and log_determinant refuse until a refactorize succeeds.
  bool valid = true;
  std::string failure;
  ~Impl() {
    if (L) cholmod_l_free_factor(&L, &common.cc);
  }
};

namespace {
void factorize_into(cholmod_factor* L, const SparseMatrix& A, cholmod_common& cc,
                    CholeskyFactor::Kind kind) {
  cholmod_sparse As = view(A, -1);  // lower triangle
  int ok = cholmod_l_factorize(&As, L, &cc);
  if (!ok || cc.status == CHOLMOD_NOT_POSDEF) {
    std::ostringstream os;
    if (kind == CholeskyFactor::Kind::LLT)
      os << "A: matrix is not positive definite (CHOLMOD stopped at column " << L->minor
         << "); check symmetry and definiteness or use kind='ldlt'";
    else
      os << "A: LDL^T factorisation broke down at column " << L->minor
         << " (zero pivot); the matrix is singular or not quasi-definite";
    throw NotPositiveDefinite(os.str());
  }
  if (cc.status < CHOLMOD_OK) {
    std::ostringstream os;
    os << "CHOLMOD factorisation failed (status " << cc.status << ")";
    throw SolverError(os.str());
  }
}

void check_square_finite(const SparseMatrix& A) {
  if (A.rows() != A.cols()) {
    std::ostringstream os;
    os << "A: expected a square matrix, got (" << A.rows() << ", " << A.cols() << ")";
    throw InvalidArgument(os.str());
  }
  require(A.rows() > 0, "A: matrix is empty");
  require_finite_sparse(A, "A");
}
}  // namespace

CholeskyFactor::CholeskyFactor(const SparseMatrix& A_in, Kind kind)
    : impl_(std::make_unique<Impl>()), n_(A_in.rows()), kind_(kind) {
  check_square_finite(A_in);
  SparseMatrix A = A_in;
  A.makeCompressed();
  cholmod_common& cc = impl_->common.cc;
  if (kind == Kind::LDLT) {
    // Simplicial LDLᵀ keeps D separate, so quasi-definite (indefinite) systems factor
    // without square roots of negative pivots.
    cc.final_ll = 0;
    cc.supernodal = CHOLMOD_SIMPLICIAL;
  } else {
    cc.final_ll = 1;
  }
  cholmod_sparse As = view(A, -1);
  impl_->L = cholmod_l_analyze(&As, &cc);
  if (impl_->L == nullptr) throw SolverError("CHOLMOD analysis failed");
  factorize_into(impl_->L, A, cc, kind_);
}

CholeskyFactor::~CholeskyFactor() = default;
CholeskyFactor::CholeskyFactor(CholeskyFactor&&) noexcept = default;
CholeskyFactor& CholeskyFactor::operator=(CholeskyFactor&&) noexcept = default;

void CholeskyFactor::refactorize(const SparseMatrix& A_in) {
  check_square_finite(A_in);
  if (A_in.rows() != n_) {
    std::ostringstream os;
    os << "A: expected size " << n_ << " (the analysed pattern), got " << A_in.rows();
    throw InvalidArgument(os.str());
  }
  SparseMatrix A = A_in;
  A.makeCompressed();
  impl_->valid = false;
  try {
    factorize_into(impl_->L, A, impl_->common.cc, kind_);
  } catch (const std::exception& e) {
    impl_->failure = e.what();
    throw;
  }
  impl_->valid = true;
}

void CholeskyFactor::require_valid() const {
  if (!impl_->valid)
    throw InvalidArgument(
        "CholeskyFactor: the last refactorize failed (" + impl_->failure +
        "), so the factor is unusable; call refactorize with a matrix that factors "
        "before solve or logdet");
}

MatX CholeskyFactor::solve(CRef<MatX> B_in) const {
  if (B_in.rows() != n_) {
    std::ostringstream os;
    os << "b: expected " << n_ << " rows, got " << B_in.rows();
    throw InvalidArgument(os.str());
  }
  require_finite(B_in, "b");
  require_valid();
  MatX B = B_in;
  cholmod_common& cc = impl_->common.cc;
  cholmod_dense Bs = view(B);
  cholmod_dense* X = cholmod_l_solve(CHOLMOD_A, impl_->L, &Bs, &cc);
  if (X == nullptr) throw SolverError("CHOLMOD solve failed");
  MatX out = Eigen::Map<const MatX>(static_cast<const double*>(X->x), n_, B.cols());
  cholmod_l_free_dense(&X, &cc);
  return out;
}

double CholeskyFactor::log_determinant() const {
  // Extract the diagonal of the factor: for LLᵀ det = prod(L_ii)^2, for LDLᵀ det = prod(D_ii).
  require_valid();
  cholmod_common& cc = impl_->common.cc;
  cholmod_factor* F = cholmod_l_copy_factor(impl_->L, &cc);
  // Convert to a simplicial, packed representation so the diagonal is easy to read.
  cholmod_l_change_factor(CHOLMOD_REAL, F->is_ll, 0, 1, 1, F, &cc);
  const auto* p = static_cast<const SparseIndex*>(F->p);
  const auto* x = static_cast<const double*>(F->x);
  double logdet = 0.0;
  Index negative = 0, first_negative = -1;
  for (Index j = 0; j < n_; ++j) {
    double d = x[p[j]];  // first entry of each column is the diagonal
    if (!F->is_ll && d < 0) {
      if (negative++ == 0) first_negative = j;
      d = -d;
    }
    logdet += F->is_ll ? 2.0 * std::log(d) : std::log(d);
  }
  cholmod_l_free_factor(&F, &cc);
  if (negative % 2 == 1) {
    // det < 0: its logarithm is not real. (An even count gives det > 0 and a valid log.)
    std::ostringstream os;
    os << "A: log det is undefined, the matrix is indefinite with det < 0 (" << negative
       << " negative pivot(s) of D, the first at column " << first_negative
       << "); use it only with a positive definite matrix, or take log|det| = " << logdet;
    throw InvalidArgument(os.str());
  }
  return logdet;
}

}  // namespace softkoop::linalg
