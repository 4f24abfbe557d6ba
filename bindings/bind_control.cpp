// softkoop._core.control: dense QP, condensed/sparse MPC and DARE (cpp/.../control/*.hpp).
// Thin layer: shape checks, GIL release for long calls; policy lives in softkoop/control.py.
#include "softkoop/control/condensed.hpp"
#include "softkoop/control/condensed_ltv.hpp"
#include "softkoop/control/lqr.hpp"
#include "softkoop/control/mpc.hpp"
#include "softkoop/control/qp.hpp"
#include "softkoop/control/sparse_mpc.hpp"

#include "common.hpp"
#include "registry.hpp"

namespace softkoop::bindings {
namespace {

using namespace softkoop::control;

std::vector<ActiveRow> to_active(const std::vector<std::pair<int, int>>& ws) {
  std::vector<ActiveRow> out;
  out.reserve(ws.size());
  for (const auto& [row, side] : ws) out.push_back(ActiveRow{row, side});
  return out;
}

py::list from_active(const std::vector<ActiveRow>& ws) {
  py::list out;
  for (const auto& a : ws) out.append(py::make_tuple(a.row, a.side));
  return out;
}

QPSettings make_settings(int max_iter, double primal_tol, QPMethod method = QPMethod::DualActiveSet) {
  QPSettings s;
  s.method = method;
  if (max_iter < 1) throw InvalidArgument("max_iter: must be >= 1");
  if (!(primal_tol > 0)) throw InvalidArgument("primal_tol: must be > 0");
  s.max_iter = max_iter;
  s.primal_tol = primal_tol;
  return s;
}

VecX opt_vector(const py::object& o, const char* name, py::ssize_t size) {
  if (o.is_none()) return VecX();
  py::array a = py::array::ensure(o);
  if (!a) throw InvalidArgument(std::string(name) + ": expected a float64 array");
  return VecX(as_vector(a, name, size));
}

MatX opt_matrix(const py::object& o, const char* name, py::ssize_t cols) {
  if (o.is_none()) return MatX();
  py::array a = py::array::ensure(o);
  if (!a) throw InvalidArgument(std::string(name) + ": expected a float64 array");
  return MatX(as_matrix(a, name, -1, cols));
}

void bind_control(py::module_& root) {
  py::module_ m = root.def_submodule(
      "control", "Dense QP (dual active set), condensed and sparse MPC, DARE/LQR.");

  py::enum_<QPStatus>(m, "QPStatus")
      .value("solved", QPStatus::Solved)
      .value("infeasible", QPStatus::Infeasible)
      .value("iteration_limit", QPStatus::IterationLimit);

  py::enum_<QPMethod>(m, "QPMethod")
      .value("dual_active_set", QPMethod::DualActiveSet)
      .value("primal_dual", QPMethod::PrimalDualActiveSet);

  py::class_<QPResult>(m, "QPResult", "Solution of a QP: x, signed multipliers, status, KKT.")
      .def_readonly("x", &QPResult::x)
      .def_readonly("multipliers", &QPResult::lambda)
      .def_readonly("status", &QPResult::status)
      .def_readonly("iterations", &QPResult::iterations)
      .def_readonly("fallback", &QPResult::fallback)
      .def_readonly("objective", &QPResult::objective)
      .def_property_readonly("active", [](const QPResult& r) { return from_active(r.active); })
      .def_property_readonly("kkt", [](const QPResult& r) {
        py::dict d;
        d["stationarity"] = r.kkt.stationarity;
        d["primal"] = r.kkt.primal;
        d["dual"] = r.kkt.dual;
        d["complementarity"] = r.kkt.complementarity;
        return d;
      });

  py::class_<DenseQP>(m, "DenseQP",
                      "min ½xᵀHx + fᵀx s.t. lower ≤ Gx ≤ upper; H, G fixed, factorised once.")
      .def(py::init([](const py::array& H, const py::array& G, int max_iter, double primal_tol,
                       QPMethod method) {
             MatX h = as_matrix(H, "H");
             MatX g = as_matrix(G, "G", -1, h.cols());
             auto s = make_settings(max_iter, primal_tol, method);
             return without_gil([&] { return std::make_unique<DenseQP>(h, g, s); });
           }),
           py::arg("H"), py::arg("G"), py::arg("max_iter") = 2000, py::arg("primal_tol") = 1e-10,
           py::arg("method") = QPMethod::DualActiveSet)
      .def(
          "solve",
          [](DenseQP& qp, const py::array& f, const py::array& lower, const py::array& upper,
             const std::vector<std::pair<int, int>>& warm_start) {
            auto fv = as_vector(f, "f", qp.n());
            auto lv = as_vector(lower, "lower", qp.n_constraints());
            auto uv = as_vector(upper, "upper", qp.n_constraints());
            auto ws = to_active(warm_start);
            return without_gil([&] { return qp.solve(fv, lv, uv, ws); });
          },
          py::arg("f"), py::arg("lower"), py::arg("upper"),
          py::arg("warm_start") = std::vector<std::pair<int, int>>{})
      .def(
          "unconstrained",
          [](const DenseQP& qp, const py::array& f) {
            return qp.unconstrained(as_vector(f, "f", qp.n()));
          },
          py::arg("f"))
      .def_property_readonly("n", &DenseQP::n)
      .def_property_readonly("n_constraints", &DenseQP::n_constraints);

  py::class_<CondensedMPC>(m, "CondensedMPC", "Condensed MPC data (H, M1, M2, M3, G, bounds).")
      .def_readonly("H", &CondensedMPC::H)
      .def_readonly("M1", &CondensedMPC::M1)
      .def_readonly("M2", &CondensedMPC::M2)
      .def_readonly("M3", &CondensedMPC::M3)
      .def_property_readonly("G", [](const CondensedMPC& c) { return MatX(c.G); })
      .def_readonly("lower0", &CondensedMPC::lower0)
      .def_readonly("upper0", &CondensedMPC::upper0)
      .def_readonly("rows_per_stage", &CondensedMPC::rows_per_stage)
      .def_readonly("horizon", &CondensedMPC::horizon)
      .def(
          "linear_term",
          [](const CondensedMPC& c, const py::array& z0, const py::array& r,
             const py::array& u_prev) {
            VecX f(c.n_variables());
            c.linear_term(as_vector(z0, "z0", c.N), as_vector(r, "reference", c.p * c.horizon),
                          as_vector(u_prev, "u_prev", c.m), f);
            return f;
          },
          py::arg("z0"), py::arg("reference"), py::arg("u_prev"))
      .def(
          "bounds",
          [](const CondensedMPC& c, const py::array& z0, const py::array& u_prev, bool has_u_prev) {
            VecX lo(c.n_constraints()), up(c.n_constraints());
            c.bounds(as_vector(z0, "z0", c.N), as_vector(u_prev, "u_prev", c.m), has_u_prev, lo,
                     up);
            return py::make_tuple(lo, up);
          },
          py::arg("z0"), py::arg("u_prev"), py::arg("has_u_prev"));

  m.def(
      "condense",
      [](const py::array& A, const py::array& B, const py::array& C, const py::array& Q,
         const py::array& Q_terminal, const py::array& R, const py::object& R_delta,
         const py::object& u_min, const py::object& u_max, const py::object& du_max,
         const py::object& E, const py::object& F, const py::object& b, Index horizon) {
        MatX a = as_matrix(A, "A"), bb = as_matrix(B, "B"), c = as_matrix(C, "C");
        MPCWeights w{as_matrix(Q, "Q"), as_matrix(Q_terminal, "Q_terminal"), as_matrix(R, "R"),
                     opt_matrix(R_delta, "R_delta", -1)};
        MPCConstraints k{opt_vector(u_min, "u_min", -1),   opt_vector(u_max, "u_max", -1),
                         opt_vector(du_max, "du_max", -1), opt_matrix(E, "E", -1),
                         opt_matrix(F, "F", -1),           opt_vector(b, "b", -1)};
        return without_gil([&] { return condense(a, bb, c, w, k, horizon); });
      },
      py::arg("A"), py::arg("B"), py::arg("C"), py::arg("Q"), py::arg("Q_terminal"), py::arg("R"),
      py::arg("R_delta") = py::none(), py::arg("u_min") = py::none(), py::arg("u_max") = py::none(),
      py::arg("du_max") = py::none(), py::arg("E") = py::none(), py::arg("F") = py::none(),
      py::arg("b") = py::none(), py::arg("horizon") = 25,
      "Build the condensed MPC problem (scaled coordinates); see condensed.hpp.");

  py::class_<MPCController>(m, "MPCController", "Receding-horizon dense MPC with warm start.")
      .def(py::init([](const CondensedMPC& c, int max_iter, double primal_tol) {
             auto s = make_settings(max_iter, primal_tol);
             return without_gil([&] { return std::make_unique<MPCController>(c, s); });
           }),
           py::arg("problem"), py::arg("max_iter") = 2000, py::arg("primal_tol") = 1e-10)
      .def(
          "solve",
          [](MPCController& c, const py::array& z0, const py::array& r, const py::array& u_prev,
             bool has_u_prev, bool warm) {
            const auto& pb = c.problem();
            auto z = as_vector(z0, "z0", pb.N);
            auto rr = as_vector(r, "reference", pb.p * pb.horizon);
            auto up = as_vector(u_prev, "u_prev", pb.m);
            return without_gil([&]() -> QPResult { return c.solve(z, rr, up, has_u_prev, warm); });
          },
          py::arg("z0"), py::arg("reference"), py::arg("u_prev"), py::arg("has_u_prev"),
          py::arg("warm_start") = true, py::return_value_policy::copy)
      .def("reset", &MPCController::reset)
      .def_property_readonly("f", &MPCController::last_f)
      .def_property_readonly("lower", &MPCController::last_lower)
      .def_property_readonly("upper", &MPCController::last_upper)
      .def(
          "run_receding_horizon",
          [](MPCController& c, const py::array& A, const py::array& B, const py::array& z0,
             const py::array& refs, const py::array& u_prev, bool has_u_prev, Index steps,
             const py::object& disturbance) {
            const auto& pb = c.problem();
            MatX a = as_matrix(A, "A_plant", pb.N, pb.N), b = as_matrix(B, "B_plant", pb.N, pb.m);
            VecX z = as_vector(z0, "z0", pb.N);
            MatX r = as_matrix(refs, "references", pb.p * pb.horizon, steps);
            VecX up = as_vector(u_prev, "u_prev", pb.m);
            MatX d = opt_matrix(disturbance, "disturbance", -1);
            RecedingHorizonLog log = without_gil(
                [&] { return run_receding_horizon(c, a, b, z, r, up, has_u_prev, steps, d); });
            py::dict out;
            out["u"] = log.u;
            out["f"] = log.f;
            out["lower"] = log.lower;
            out["upper"] = log.upper;
            out["solutions"] = log.solutions;
            out["solve_seconds"] = log.solve_seconds;
            out["step_seconds"] = log.step_seconds;
            out["status"] = log.status;
            out["iterations"] = log.iterations;
            return out;
          },
          py::arg("A_plant"), py::arg("B_plant"), py::arg("z0"), py::arg("references"),
          py::arg("u_prev"), py::arg("has_u_prev"), py::arg("steps"),
          py::arg("disturbance") = py::none(),
          "Pure C++ closed loop on a linear plant; returns per-step QP data and timings.");

  py::class_<SparseMPC>(m, "SparseMPC", "Non-condensed MPC: interior point on CHOLMOD LDLᵀ.")
      .def(py::init([](const py::array& A, const py::array& B, const py::array& C,
                       const py::array& Q, const py::array& Q_terminal, const py::array& R,
                       const py::object& R_delta, const py::object& u_min, const py::object& u_max,
                       const py::object& du_max, const py::object& E, const py::object& F,
                       const py::object& b, Index horizon, double tol, int max_iter) {
             MatX a = as_matrix(A, "A"), bb = as_matrix(B, "B"), c = as_matrix(C, "C");
             MPCWeights w{as_matrix(Q, "Q"), as_matrix(Q_terminal, "Q_terminal"), as_matrix(R, "R"),
                          opt_matrix(R_delta, "R_delta", -1)};
             MPCConstraints k{opt_vector(u_min, "u_min", -1),   opt_vector(u_max, "u_max", -1),
                              opt_vector(du_max, "du_max", -1), opt_matrix(E, "E", -1),
                              opt_matrix(F, "F", -1),           opt_vector(b, "b", -1)};
             SparseMPCSettings s;
             s.tol = tol;
             s.max_iter = max_iter;
             return without_gil(
                 [&] { return std::make_unique<SparseMPC>(a, bb, c, w, k, horizon, s); });
           }),
           py::arg("A"), py::arg("B"), py::arg("C"), py::arg("Q"), py::arg("Q_terminal"),
           py::arg("R"), py::arg("R_delta") = py::none(), py::arg("u_min") = py::none(),
           py::arg("u_max") = py::none(), py::arg("du_max") = py::none(), py::arg("E") = py::none(),
           py::arg("F") = py::none(), py::arg("b") = py::none(), py::arg("horizon") = 25,
           py::arg("tol") = 1e-10, py::arg("max_iter") = 100)
      .def(
          "solve",
          [](SparseMPC& s, const py::array& z0, const py::array& r, const py::array& u_prev,
             bool has_u_prev) {
            VecX z = as_vector(z0, "z0", s.n_state());
            VecX rr = as_vector(r, "reference", s.n_outputs() * s.horizon());
            VecX up = as_vector(u_prev, "u_prev", s.n_inputs());
            SparseMPCResult res = without_gil([&] { return s.solve(z, rr, up, has_u_prev); });
            py::dict out;
            out["U"] = res.U;
            out["status"] = res.status;
            out["iterations"] = res.iterations;
            out["polished"] = res.polished;
            out["primal_residual"] = res.primal_residual;
            out["dual_residual"] = res.dual_residual;
            out["gap"] = res.gap;
            return out;
          },
          py::arg("z0"), py::arg("reference"), py::arg("u_prev"), py::arg("has_u_prev"))
      .def_property_readonly("kkt_size", &SparseMPC::kkt_size);

  m.def(
      "condense_ltv",
      [](const py::array& A, const py::array& B, const py::array& c, const py::array& C,
         const py::array& y0, const py::array& z0) {
        MatX a = as_matrix(A, "A"), b = as_matrix(B, "B"), cc = as_matrix(c, "c"),
             C_ = as_matrix(C, "C"), y = as_matrix(y0, "y0");
        VecX z = as_vector(z0, "z0", a.cols());
        LTVPrediction pr = without_gil([&] { return condense_ltv(a, b, cc, C_, y, z); });
        return py::make_tuple(pr.Gamma, pr.free);
      },
      py::arg("A"), py::arg("B"), py::arg("c"), py::arg("C"), py::arg("y0"), py::arg("z0"),
      "LTV condensing: A (T N, N), B (T N, m), c (N, T), C ((T+1) p, N), y0 (p, T+1), z0 (N,) "
      "-> (Gamma (p T, m T), free (p T,)); see condensed_ltv.hpp.");
  m.def(
      "solve_dare",
      [](const py::array& A, const py::array& B, const py::array& Q, const py::array& R, bool check,
         bool radius, int max_iter, double tol) {
        MatX a = as_matrix(A, "A"), b = as_matrix(B, "B"), q = as_matrix(Q, "Q"),
             r = as_matrix(R, "R");
        DARESettings s;
        s.max_iter = max_iter;
        s.tol = tol;
        DAREResult res = without_gil([&] { return solve_dare(a, b, q, r, check, radius, s); });
        return py::make_tuple(res.P, res.K, res.iterations, res.residual, res.closed_loop_radius);
      },
      py::arg("A"), py::arg("B"), py::arg("Q"), py::arg("R"), py::arg("check_stabilizable") = true,
      py::arg("compute_radius") = false, py::arg("max_iter") = 100, py::arg("tol") = 1e-13,
      "DARE by doubling; returns (P, K, iterations, residual, closed_loop_radius).");
  m.def(
      "is_stabilizable",
      [](const py::array& A, const py::array& B, double tol) {
        MatX a = as_matrix(A, "A"), b = as_matrix(B, "B", a.rows());
        return without_gil([&] { return is_stabilizable(a, b, tol); });
      },
      py::arg("A"), py::arg("B"), py::arg("tol") = 1e-9);
}

}  // namespace

SOFTKOOP_BINDINGS(40, bind_control);

}  // namespace softkoop::bindings
