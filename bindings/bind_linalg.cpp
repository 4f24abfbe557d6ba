// softkoop._core.linalg: SPQR least squares and CHOLMOD factorisation (cpp/.../linalg/sparse.hpp).
#include "softkoop/linalg/sparse.hpp"

#include "common.hpp"
#include "registry.hpp"

namespace softkoop::bindings {
namespace {

using linalg::SparseIndex;
using linalg::SparseMatrix;

// Build a CSC matrix from numpy arrays, validating the structure so that a malformed input
// raises ValueError instead of reaching SuiteSparse.
SparseMatrix csc_from_arrays(py::ssize_t rows, py::ssize_t cols,
                             const py::array_t<SparseIndex, py::array::c_style>& indptr,
                             const py::array_t<SparseIndex, py::array::c_style>& indices,
                             const py::array& data, const char* name) {
  check_array(data, name, {-1});
  if (rows <= 0 || cols <= 0) throw InvalidArgument(std::string(name) + ": matrix is empty");
  if (indptr.ndim() != 1 || indptr.shape(0) != cols + 1)
    throw InvalidArgument(std::string(name) + ": indptr must have length n_cols + 1");
  const SparseIndex* p = indptr.data();
  const SparseIndex nnz = p[cols];
  if (p[0] != 0 || indices.ndim() != 1 || indices.shape(0) < nnz || data.shape(0) < nnz)
    throw InvalidArgument(std::string(name) + ": inconsistent CSC arrays (indptr/indices/data)");
  const SparseIndex* ix = indices.data();
  for (py::ssize_t j = 0; j < cols; ++j) {
    if (p[j + 1] < p[j]) throw InvalidArgument(std::string(name) + ": indptr is not monotone");
    for (SparseIndex k = p[j]; k < p[j + 1]; ++k) {
      if (ix[k] < 0 || ix[k] >= rows)
        throw InvalidArgument(std::string(name) + ": row index out of range");
      if (k > p[j] && ix[k] <= ix[k - 1])
        throw InvalidArgument(std::string(name) +
                              ": row indices must be sorted and unique (call A.sum_duplicates())");
    }
  }
  auto vals = as_vector(data, name);
  SparseMatrix A(rows, cols);
  A.reserve(static_cast<Index>(nnz));
  for (py::ssize_t j = 0; j < cols; ++j) {
    A.startVec(j);
    for (SparseIndex k = p[j]; k < p[j + 1]; ++k) A.insertBack(ix[k], j) = vals[k];
  }
  A.finalize();
  return A;
}

py::tuple lstsq_result(const linalg::LstsqResult& r) {
  return py::make_tuple(r.x, r.rank, r.tol_used);
}

void bind_linalg(py::module_& root) {
  py::module_ m = root.def_submodule("linalg", "Sparse factorisations (SuiteSparse).");

  m.def(
      "sparse_qr_lstsq_dense",
      [](const py::array& A, const py::array& B, double tol) {
        MatX a = as_matrix(A, "A");
        MatX b = as_matrix(B, "b", a.rows());
        auto r = without_gil([&] { return linalg::sparse_qr_lstsq(a, b, tol); });
        return lstsq_result(r);
      },
      py::arg("A"), py::arg("B"), py::arg("tol") = -2.0,
      "Rank-revealing least squares with SuiteSparseQR on a dense (m, n) A and (m, k) B.\n"
      "Returns (X (n, k), rank, tol_used).");

  m.def(
      "sparse_qr_lstsq_csc",
      [](py::ssize_t rows, py::ssize_t cols,
         const py::array_t<SparseIndex, py::array::c_style>& indptr,
         const py::array_t<SparseIndex, py::array::c_style>& indices, const py::array& data,
         const py::array& B, double tol) {
        SparseMatrix A = csc_from_arrays(rows, cols, indptr, indices, data, "A");
        MatX b = as_matrix(B, "b", rows);
        auto r = without_gil([&] { return linalg::sparse_qr_lstsq(A, b, tol); });
        return lstsq_result(r);
      },
      py::arg("rows"), py::arg("cols"), py::arg("indptr"), py::arg("indices"), py::arg("data"),
      py::arg("B"), py::arg("tol") = -2.0,
      "Rank-revealing least squares with SuiteSparseQR on a CSC matrix.\n"
      "Returns (X (n, k), rank, tol_used).");

  py::class_<linalg::CholeskyFactor> chol(m, "CholeskyFactor",
                                          "CHOLMOD sparse LLᵀ / LDLᵀ factor of a symmetric matrix "
                                          "(lower triangle read).");
  py::enum_<linalg::CholeskyFactor::Kind>(chol, "Kind")
      .value("LLT", linalg::CholeskyFactor::Kind::LLT)
      .value("LDLT", linalg::CholeskyFactor::Kind::LDLT);
  chol.def(py::init([](py::ssize_t n, const py::array_t<SparseIndex, py::array::c_style>& indptr,
                       const py::array_t<SparseIndex, py::array::c_style>& indices,
                       const py::array& data, linalg::CholeskyFactor::Kind kind) {
             SparseMatrix A = csc_from_arrays(n, n, indptr, indices, data, "A");
             return without_gil([&] { return std::make_unique<linalg::CholeskyFactor>(A, kind); });
           }),
           py::arg("n"), py::arg("indptr"), py::arg("indices"), py::arg("data"),
           py::arg("kind") = linalg::CholeskyFactor::Kind::LLT)
      .def(
          "refactorize",
          [](linalg::CholeskyFactor& f, const py::array_t<SparseIndex, py::array::c_style>& indptr,
             const py::array_t<SparseIndex, py::array::c_style>& indices, const py::array& data) {
            SparseMatrix A = csc_from_arrays(f.rows(), f.rows(), indptr, indices, data, "A");
            without_gil([&] { f.refactorize(A); });
          },
          py::arg("indptr"), py::arg("indices"), py::arg("data"),
          "Factorise a new matrix with the same sparsity pattern.")
      .def(
          "solve",
          [](const linalg::CholeskyFactor& f, const py::array& B) {
            MatX b = as_matrix(B, "b", f.rows());
            return without_gil([&] { return f.solve(b); });
          },
          py::arg("b"), "Solve A X = B for a (n, k) float64 B.")
      .def("log_determinant", &linalg::CholeskyFactor::log_determinant)
      .def_property_readonly("n", &linalg::CholeskyFactor::rows)
      .def_property_readonly("kind", &linalg::CholeskyFactor::kind);
}

}  // namespace

SOFTKOOP_BINDINGS(0, bind_linalg);

}  // namespace softkoop::bindings
