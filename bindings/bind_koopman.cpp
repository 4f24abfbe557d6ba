// softkoop._core.koopman: EDMD dictionary, batch and online fits, linear rollouts
// (cpp/include/softkoop/koopman/). Thin layer: arrays are checked here, policy (scalers,
// warnings, defaults) lives in python/softkoop/edmd.py and linear_model.py.
#include "softkoop/koopman/bilinear_model.hpp"
#include "softkoop/koopman/dictionary.hpp"
#include "softkoop/koopman/edmd.hpp"
#include "softkoop/koopman/linear_model.hpp"
#include "softkoop/koopman/rls.hpp"

#include <cmath>
#include <cstdint>
#include <cstring>
#include <sstream>

#include "common.hpp"
#include "registry.hpp"

namespace softkoop::bindings {
namespace {

using namespace softkoop::koopman;

RbfKind parse_rbf(const std::string& s) {
  if (s == "none") return RbfKind::None;
  if (s == "thin_plate") return RbfKind::ThinPlate;
  if (s == "gaussian") return RbfKind::Gaussian;
  throw InvalidArgument("rbf: expected 'none', 'thin_plate' or 'gaussian', got '" + s + "'");
}

std::string rbf_name(RbfKind k) {
  switch (k) {
    case RbfKind::ThinPlate: return "thin_plate";
    case RbfKind::Gaussian: return "gaussian";
    default: return "none";
  }
}

// A C-contiguous float64 2-D array with the given number of columns, as a row-major map.
TrajectoryMap row_map(const py::array& a, const std::string& name, Index cols) {
  check_array(a, name.c_str(), {-1, static_cast<py::ssize_t>(cols)});
  if (!(a.flags() & py::array::c_style))
    throw InvalidArgument(name + ": expected a C-contiguous array (np.ascontiguousarray)");
  return TrajectoryMap(static_cast<const double*>(a.data()), a.shape(0), a.shape(1));
}

std::vector<Trajectory> trajectories(const Dictionary& dict, const py::list& Ys,
                                     const py::list& Us) {
  if (Ys.size() != Us.size())
    throw InvalidArgument("Y, U: expected the same number of trajectories, got " +
                          std::to_string(Ys.size()) + " and " + std::to_string(Us.size()));
  std::vector<Trajectory> out;
  out.reserve(Ys.size());
  for (size_t i = 0; i < Ys.size(); ++i) {
    // Only real arrays: a converted temporary would not outlive this call's maps.
    if (!py::isinstance<py::array>(Ys[i]) || !py::isinstance<py::array>(Us[i]))
      throw InvalidArgument("Y[" + std::to_string(i) + "], U[" + std::to_string(i) +
                            "]: expected numpy arrays");
    py::array y = Ys[i].cast<py::array>();
    py::array u = Us[i].cast<py::array>();
    auto Y = row_map(y, "Y[" + std::to_string(i) + "]", dict.n_outputs());
    auto U = row_map(u, "U[" + std::to_string(i) + "]", dict.n_inputs());
    out.push_back(Trajectory{Y, U});
  }
  return out;
}

// Finiteness of a C-ordered (rows, cols) buffer; the message names the first bad index so the
// Python fast paths (which skip numpy-side checks) report like softkoop._validation.
void require_finite_buffer(const double* x, Index rows, Index cols, const char* name) {
  // First a branch-free scan (an OR over "exponent bits all ones", which the compiler
  // vectorises), then the exact search only if something is NaN or inf.
  constexpr std::uint64_t kExp = 0x7ff0000000000000ULL;
  std::uint64_t bad = 0;
  for (Index i = 0; i < rows * cols; ++i) {
    std::uint64_t b;
    std::memcpy(&b, x + i, sizeof b);
    bad |= static_cast<std::uint64_t>((b & kExp) == kExp);
  }
  if (bad == 0) return;
  for (Index i = 0; i < rows * cols; ++i)
    if (!std::isfinite(x[i])) {
      std::ostringstream os;
      os << name << ": contains NaN or inf (first at index (" << i / cols << ", " << i % cols
         << ")); remove or impute non-finite values";
      throw InvalidArgument(os.str());
    }
}

// A new C-ordered float64 array straight from numpy's C API: py::array_t's shape constructor
// builds its shape and stride vectors on the heap, a visible share of a one-step rollout.
py::array_t<double> new_f64_array(int ndim, const Index* shape) {
  const auto& api = py::detail::npy_api::get();
  Py_intptr_t dims[2] = {0, 0};
  for (int k = 0; k < ndim; ++k) dims[k] = static_cast<Py_intptr_t>(shape[k]);
  PyObject* descr = api.PyArray_DescrFromType_(py::detail::npy_api::NPY_DOUBLE_);
  if (descr == nullptr) throw py::error_already_set();
  // Steals the reference to descr.
  PyObject* a =
      api.PyArray_NewFromDescr_(api.PyArray_Type_, descr, ndim, dims, nullptr, nullptr, 0, nullptr);
  if (a == nullptr) throw py::error_already_set();
  return py::reinterpret_steal<py::array_t<double>>(a);
}

py::array_t<double> rowmajor_out(Index rows, Index cols) {
  const Index shape[2] = {rows, cols};
  return new_f64_array(2, shape);
}

// A C-contiguous native float64 ndarray, tested at C level (PyArray_Check, EquivTypes, flags)
// without the Python attribute look-ups of check_array: a single-step rollout is so short that
// per-call argument handling would dominate it.
// Read straight from the array and descriptor structs (py::isinstance<array_t<double>> builds
// and compares a dtype object on every call). Non-native byte order and unaligned buffers are
// left to the converting path.
bool is_f64_c(const py::handle& h) {
  using api_t = py::detail::npy_api;
  if (!api_t::get().PyArray_Check_(h.ptr())) return false;
  const auto* a = py::detail::array_proxy(h.ptr());
  const auto* d = py::detail::array_descriptor_proxy(a->descr);
  constexpr int need = api_t::NPY_ARRAY_C_CONTIGUOUS_ | api_t::NPY_ARRAY_ALIGNED_;
  return d->type_num == api_t::NPY_DOUBLE_ && d->byteorder == '=' && (a->flags & need) == need;
}

// Shape check for an array known to be float64: 1-D of `rows` (cols < 0) or 2-D with `cols`
// columns; the message matches the Python layer's ("U: expected shape (T, 3), got (4, 2)").
void check_shape_fast(const py::array& a, const char* name, Index rows, Index cols) {
  const bool ok =
      cols < 0 ? (a.ndim() == 1 && a.shape(0) == rows) : (a.ndim() == 2 && a.shape(1) == cols);
  if (ok) return;
  std::ostringstream os;
  os << name << ": expected shape ";
  if (cols < 0)
    os << "(" << rows << ",)";
  else
    os << "(T, " << cols << ")";
  os << ", got " << shape_str(a);
  throw InvalidArgument(os.str());
}

// Below this many multiply-adds a rollout finishes in microseconds: releasing and re-taking
// the GIL would cost more than it frees.
constexpr Index kGilFreeWork = 1 << 16;

// RuntimeWarning if a rollout overflowed (an unstable model, or inputs far too large). Once a
// state entry is inf or NaN, the learned rows (dense in the whole state) carry NaN to every
// later sample, so the last sample of each rollout tells (O(p) per rollout, under the GIL).
void warn_if_overflowed(const double* y, Index rollouts, Index samples, Index p) {
  for (Index b = 0; b < rollouts; ++b) {
    const double* last = y + ((b + 1) * samples - 1) * p;
    for (Index i = 0; i < p; ++i)
      if (!std::isfinite(last[i])) {
        std::ostringstream os;
        os << "LinearModel.simulate: the rollout";
        if (rollouts > 1) os << " of batch entry " << b;
        os << " overflowed to inf/NaN within " << samples - 1
           << " steps (an unstable model, spectral radius of A > 1, or inputs far outside the "
              "training range); "
              "shorten the horizon, stabilise the model or check the inputs";
        if (PyErr_WarnEx(PyExc_RuntimeWarning, os.str().c_str(), 1) != 0)
          throw py::error_already_set();
        return;
      }
  }
}

// Checked, contiguous float64 z0 (N,), U (T, m) -> Y (T+1, p).
py::array_t<double> rollout(const LinearRollout& r, const py::array& z0, const py::array& U) {
  const Index T = U.shape(0), N = r.n_state();
  const auto* z = static_cast<const double*>(z0.data());
  const auto* u = static_cast<const double*>(U.data());
  require_finite_buffer(z, 1, N, "z0");
  require_finite_buffer(u, T, r.n_inputs(), "U");
  auto out = rowmajor_out(T + 1, r.n_outputs());
  auto* y = reinterpret_cast<double*>(py::detail::array_proxy(out.ptr())->data);
  if (T * N * (N + r.n_inputs()) < kGilFreeWork)
    r.simulate(z, u, T, y);
  else
    without_gil([&] { r.simulate(z, u, T, y); });
  warn_if_overflowed(y, 1, T + 1, r.n_outputs());
  return out;
}

// Checked, C-contiguous float64 Z0 (B, N), U (B, T, m) -> Y (B, T+1, p) for any rollout class
// with n_state/n_inputs/n_outputs and simulate_batch (LinearRollout, BilinearRollout).
template <class Rollout>
py::array_t<double> batch_rollout(const Rollout& r, const py::array& Z0, const py::array& U,
                                  int threads) {
  check_array(Z0, "Z0", {-1, static_cast<py::ssize_t>(r.n_state())});
  check_array(U, "U", {Z0.shape(0), -1, static_cast<py::ssize_t>(r.n_inputs())});
  if (!(Z0.flags() & py::array::c_style) || !(U.flags() & py::array::c_style))
    throw InvalidArgument("Z0, U: must be C-contiguous");
  const Index batch = Z0.shape(0), T = U.shape(1);
  require_finite_buffer(static_cast<const double*>(Z0.data()), batch, r.n_state(), "Z0");
  require_finite_buffer(static_cast<const double*>(U.data()), batch * T, r.n_inputs(), "U");
  py::array_t<double> out({static_cast<py::ssize_t>(batch), static_cast<py::ssize_t>(T + 1),
                           static_cast<py::ssize_t>(r.n_outputs())});
  double* y = out.mutable_data();
  without_gil([&] {
    r.simulate_batch(static_cast<const double*>(Z0.data()), static_cast<const double*>(U.data()),
                     batch, T, y, threads);
  });
  warn_if_overflowed(y, batch, T + 1, r.n_outputs());
  return out;
}

void bind_koopman(py::module_& root) {
  py::module_ m =
      root.def_submodule("koopman", "EDMD with control and delays, online RLS, rollouts.");

  py::class_<Dictionary>(m, "Dictionary",
                         "psi(zeta) = [zeta; monomials deg 2..P; RBFs; 1] on the Bruder delay "
                         "state zeta = [y_k..y_{k-d}, u_{k-1}..u_{k-d}] (scaled coordinates).")
      .def(py::init([](Index p, Index mm, Index d, Index degree, const std::string& rbf,
                       py::object centres, double shape) {
             DictionarySpec s;
             s.n_outputs = p;
             s.n_inputs = mm;
             s.delays = d;
             s.degree = degree;
             s.rbf = parse_rbf(rbf);
             if (!centres.is_none()) {
               py::array c = centres.cast<py::array>();
               s.rbf_centres = as_matrix(c, "rbf_centres");
             }
             s.rbf_shape = shape;
             return Dictionary(std::move(s));
           }),
           py::arg("n_outputs"), py::arg("n_inputs"), py::arg("delays"), py::arg("degree") = 1,
           py::arg("rbf") = "none", py::arg("rbf_centres") = py::none(), py::arg("rbf_shape") = 1.0)
      .def_property_readonly("n_outputs", &Dictionary::n_outputs)
      .def_property_readonly("n_inputs", &Dictionary::n_inputs)
      .def_property_readonly("delays", &Dictionary::delays)
      .def_property_readonly("degree", [](const Dictionary& d) { return d.spec().degree; })
      .def_property_readonly("rbf", [](const Dictionary& d) { return rbf_name(d.spec().rbf); })
      .def_property_readonly("rbf_centres",
                             [](const Dictionary& d) { return d.spec().rbf_centres; })
      .def_property_readonly("rbf_shape", [](const Dictionary& d) { return d.spec().rbf_shape; })
      .def_property_readonly("n_zeta", &Dictionary::n_zeta)
      .def_property_readonly("n_monomials", &Dictionary::n_monomials)
      .def_property_readonly("n_rbf", &Dictionary::n_rbf)
      .def_property_readonly("n_features", &Dictionary::n_features)
      .def("monomial_exponents", &Dictionary::monomial_exponents, py::arg("j"))
      .def(
          "lift",
          [](const Dictionary& d, const py::array& Z) {
            auto Zm = row_map(Z, "zeta", d.n_zeta());  // (K, n_zeta) C-order = n_zeta x K col-major
            Eigen::Map<const MatX> Zc(Zm.data(), d.n_zeta(), Zm.rows());
            auto out = rowmajor_out(Zm.rows(), d.n_features());
            Eigen::Map<MatX> P(out.mutable_data(), d.n_features(), Zm.rows());
            without_gil([&] { d.lift_columns(Zc, P); });
            return out;
          },
          py::arg("zeta"), "psi of each row of zeta (K, n_zeta) -> (K, N).")
      .def(
          "delay_state",
          [](const Dictionary& d, const py::array& yh, const py::array& uh) {
            auto Y = row_map(yh, "y_hist", d.n_outputs());
            auto U = row_map(uh, "u_hist", d.n_inputs());
            return d.delay_state(Y, U);
          },
          py::arg("y_hist"), py::arg("u_hist"),
          "zeta from y_hist (d+1, p) and u_hist (d, m), both oldest first.")
      .def(
          "lift_trajectory",
          [](const Dictionary& d, const py::array& y, const py::array& u) {
            auto Y = row_map(y, "Y", d.n_outputs());
            auto U = row_map(u, "U", d.n_inputs());
            if (U.rows() != Y.rows()) throw InvalidArgument("U: expected as many rows as Y");
            const Index K = Y.rows() - d.delays();
            if (K < 1)
              throw InvalidArgument("Y: needs at least d + 1 samples to form one delay state");
            auto out = rowmajor_out(K, d.n_features());
            Eigen::Map<MatX> P(out.mutable_data(), d.n_features(), K);
            without_gil([&] {
              MatX Z(d.n_zeta(), K);
              d.delay_states(Y, U, d.delays(), K, Z);
              d.lift_columns(Z, P);
            });
            return out;
          },
          py::arg("Y"), py::arg("U"),
          "psi(zeta_k) for k = d .. T-1 of one trajectory -> (T-d, N).");

  m.def(
      "fit_edmd",
      [](const Dictionary& dict, const py::list& Ys, const py::list& Us, double alpha,
         bool structured, const std::string& solver, const std::string& output_map,
         bool fallback_to_qr, double rcond_min) {
        EdmdOptions opt;
        opt.alpha = alpha;
        opt.structured = structured;
        if (solver == "cholesky")
          opt.solver = Solver::Cholesky;
        else if (solver == "qr")
          opt.solver = Solver::QR;
        else
          throw InvalidArgument("solver: expected 'cholesky' or 'qr', got '" + solver + "'");
        if (output_map == "select")
          opt.output_map = OutputMap::Select;
        else if (output_map == "lstsq")
          opt.output_map = OutputMap::LeastSquares;
        else
          throw InvalidArgument("C: expected 'select' or 'lstsq', got '" + output_map + "'");
        opt.fallback_to_qr = fallback_to_qr;
        opt.rcond_min = rcond_min;
        auto trajs = trajectories(dict, Ys, Us);
        EdmdResult r = without_gil([&] { return fit_edmd(dict, trajs, opt); });
        py::dict out;
        out["A"] = r.A;
        out["B"] = r.B;
        out["C"] = r.C;
        out["learned_rows"] = r.learned_rows;
        out["n_pairs"] = r.n_pairs;
        out["n_regressors"] = r.n_regressors;
        out["rank"] = r.rank;
        out["rcond"] = r.rcond;
        out["solver_used"] = r.solver_used;
        out["refined"] = r.refined;
        out["warnings"] = r.warnings;
        return out;
      },
      py::arg("dictionary"), py::arg("Y"), py::arg("U"), py::arg("alpha") = 0.0,
      py::arg("structured") = true, py::arg("solver") = "cholesky", py::arg("C") = "select",
      py::arg("fallback_to_qr") = true, py::arg("rcond_min") = 1e-12,
      "Batch EDMD fit on lists of C-contiguous (T_i, p) / (T_i, m) float64 trajectories "
      "(scaled). Returns a dict with A, B, C, learned_rows, n_pairs, rank, rcond, solver_used, "
      "warnings.");

  m.def(
      "gram",
      [](const Dictionary& dict, const py::list& Ys, const py::list& Us, bool structured) {
        auto trajs = trajectories(dict, Ys, Us);
        check_trajectories(dict, trajs);
        auto rows = learned_rows(dict, structured);
        MatX G, H;
        without_gil([&] { accumulate_gram(dict, trajs, rows, 2048, G, H); });
        return py::make_tuple(G, H);
      },
      py::arg("dictionary"), py::arg("Y"), py::arg("U"), py::arg("structured") = true,
      "Gram matrices (G = sum v v^T, H = sum w v^T) of the regression (for tests and tools).");

  py::class_<LinearRollout>(m, "LinearRollout", "z+ = A z + B u, y = C z rollouts.")
      .def(py::init([](const py::array& A, const py::array& B, const py::array& C) {
             MatX a = as_matrix(A, "A");
             MatX b = as_matrix(B, "B", a.rows());
             MatX c = as_matrix(C, "C", -1, a.rows());
             return LinearRollout(std::move(a), std::move(b), std::move(c));
           }),
           py::arg("A"), py::arg("B"), py::arg("C"))
      .def_property_readonly("output_is_selection", &LinearRollout::output_is_selection)
      .def_static(
          "kernel_isa", [] { return std::string(dense_rows_isa()); },
          "Kernel of the learned rows' product on this CPU: 'avx512', 'avx2' or 'baseline'.")
      .def_property_readonly("n_copy_rows", &LinearRollout::n_copy_rows)
      .def(
          "simulate",
          [](const LinearRollout& r, const py::array& z0, const py::array& U) {
            check_array(z0, "z0", {static_cast<py::ssize_t>(r.n_state())});
            row_map(U, "U", r.n_inputs());
            if (!(z0.flags() & py::array::c_style)) throw InvalidArgument("z0: must be contiguous");
            return rollout(r, z0, U);
          },
          py::arg("z0"), py::arg("U"), "z0 (N,), U (T, m) -> Y (T+1, p).")
      .def(
          "simulate_ready",
          [](const LinearRollout& r, const py::handle& z0, const py::handle& U) -> py::object {
            // The lean path of LinearModel.simulate: None unless both arguments are already
            // C-contiguous float64 ndarrays (the caller then converts and calls simulate);
            // shapes and finiteness are still checked and raise ValueError.
            if (!is_f64_c(z0) || !is_f64_c(U)) return py::none();
            auto z = py::reinterpret_borrow<py::array>(z0);
            auto u = py::reinterpret_borrow<py::array>(U);
            check_shape_fast(z, "z0", r.n_state(), -1);
            check_shape_fast(u, "U", -1, r.n_inputs());
            return rollout(r, z, u);
          },
          py::arg("z0"), py::arg("U"),
          "simulate(z0, U) if both are C-contiguous float64 arrays, else None (no conversion).")
      .def(
          "step_ready",
          [](const LinearRollout& r, const py::handle& z0, const py::handle& u0) -> py::object {
            if (!is_f64_c(z0) || !is_f64_c(u0)) return py::none();
            auto z = py::reinterpret_borrow<py::array>(z0);
            auto u = py::reinterpret_borrow<py::array>(u0);
            check_shape_fast(z, "z", r.n_state(), -1);
            check_shape_fast(u, "u", r.n_inputs(), -1);
            const auto* zp = static_cast<const double*>(z.data());
            const auto* up = static_cast<const double*>(u.data());
            require_finite_buffer(zp, 1, r.n_state(), "z");
            require_finite_buffer(up, 1, r.n_inputs(), "u");
            const Index n = r.n_state();
            auto out = new_f64_array(1, &n);
            r.step(zp, up, reinterpret_cast<double*>(py::detail::array_proxy(out.ptr())->data));
            return std::move(out);
          },
          py::arg("z"), py::arg("u"),
          "A z + B u for C-contiguous float64 z (N,), u (m,); None for other argument types.")
      .def(
          "simulate_batch",
          [](const LinearRollout& r, const py::array& Z0, const py::array& U, int threads) {
            return batch_rollout(r, Z0, U, threads);
          },
          py::arg("Z0"), py::arg("U"), py::arg("threads") = 1,
          "Z0 (B, N), U (B, T, m) -> Y (B, T+1, p).")
      .def(
          "final_state",
          [](const LinearRollout& r, const py::array& z0, const py::array& U) {
            check_array(z0, "z0", {static_cast<py::ssize_t>(r.n_state())});
            auto Um = row_map(U, "U", r.n_inputs());
            return r.final_state(static_cast<const double*>(z0.data()), Um.data(), Um.rows());
          },
          py::arg("z0"), py::arg("U"));

  py::class_<BilinearRollout>(
      m, "BilinearRollout",
      "z+ = A z + B u + sum_j u_j H_j z, y = C z rollouts (bilinear Koopman).")
      .def(py::init(
               [](const py::array& A, const py::array& B, const py::array& H, const py::array& C) {
                 MatX a = as_matrix(A, "A");
                 MatX b = as_matrix(B, "B", a.rows());
                 MatX h = as_matrix(H, "H", -1, a.rows());
                 MatX c = as_matrix(C, "C", -1, a.rows());
                 return BilinearRollout(a, std::move(b), h, std::move(c));
               }),
           py::arg("A"), py::arg("B"), py::arg("H"), py::arg("C"),
           "A (N, N), B (N, m), H (m N, N) = [H_1; ...; H_m] stacked by rows, C (p, N).")
      .def(
          "step",
          [](const BilinearRollout& r, const py::array& z, const py::array& u) {
            check_array(z, "z", {static_cast<py::ssize_t>(r.n_state())});
            check_array(u, "u", {static_cast<py::ssize_t>(r.n_inputs())});
            if (!(z.flags() & py::array::c_style) || !(u.flags() & py::array::c_style))
              throw InvalidArgument("z, u: must be C-contiguous");
            const auto* zp = static_cast<const double*>(z.data());
            const auto* up = static_cast<const double*>(u.data());
            require_finite_buffer(zp, 1, r.n_state(), "z");
            require_finite_buffer(up, 1, r.n_inputs(), "u");
            py::array_t<double> out(static_cast<py::ssize_t>(r.n_state()));
            r.step(zp, up, out.mutable_data());
            return out;
          },
          py::arg("z"), py::arg("u"), "z (N,), u (m,) -> z_next (N,).")
      .def(
          "simulate_batch",
          [](const BilinearRollout& r, const py::array& Z0, const py::array& U, int threads) {
            return batch_rollout(r, Z0, U, threads);
          },
          py::arg("Z0"), py::arg("U"), py::arg("threads") = 1,
          "Z0 (B, N), U (B, T, m) -> Y (B, T+1, p); SimulationDiverged on a non-finite state.");

  py::class_<OnlineEdmd>(m, "OnlineEdmd", "Recursive least squares EDMD (forgetting / window).")
      .def(py::init<Dictionary, bool, double, double, Index>(), py::arg("dictionary"),
           py::arg("structured") = true, py::arg("alpha") = 0.0, py::arg("forgetting") = 1.0,
           py::arg("window") = 0)
      .def(
          "fit",
          [](OnlineEdmd& o, const py::list& Ys, const py::list& Us) {
            auto trajs = trajectories(o.dictionary(), Ys, Us);
            without_gil([&] { o.fit(trajs); });
          },
          py::arg("Y"), py::arg("U"))
      .def("reset_prior", &OnlineEdmd::reset_prior)
      .def(
          "partial_fit",
          [](OnlineEdmd& o, const py::list& Ys, const py::list& Us) {
            auto trajs = trajectories(o.dictionary(), Ys, Us);
            without_gil([&] { o.partial_fit(trajs); });
          },
          py::arg("Y"), py::arg("U"))
      .def_property_readonly("A", &OnlineEdmd::A)
      .def_property_readonly("B", &OnlineEdmd::B)
      .def_property_readonly("learned_rows", &OnlineEdmd::learned_rows)
      .def_property_readonly("theta", [](const OnlineEdmd& o) { return o.rls().theta(); })
      .def_property_readonly("inverse_gram",
                             [](const OnlineEdmd& o) { return o.rls().inverse_gram(); })
      .def_property_readonly("n_updates", [](const OnlineEdmd& o) { return o.rls().n_updates(); });
}

}  // namespace

SOFTKOOP_BINDINGS(20, bind_koopman);

}  // namespace softkoop::bindings
