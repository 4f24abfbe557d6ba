// softkoop._core.rod: thin bindings over the Cosserat rod engine (cpp/include/softkoop/rod/).
// Layout at the boundary: node fields (n_nodes, 3), element fields (n_elems, 3), directors
// (n_elems, 3, 3) with rows d1, d2, d3 — the transposes of PyElastica's (3, N) arrays. Live
// views are strided views of the engine's structure-of-arrays storage (rod.hpp).
#include <atomic>
#include <chrono>
#include <cmath>
#include <limits>
#include <thread>

#include "common.hpp"
#include "registry.hpp"
#include "softkoop/common/errors.hpp"
#include "softkoop/rod/constraint.hpp"
#include "softkoop/rod/damper.hpp"
#include "softkoop/rod/forcing.hpp"
#include "softkoop/rod/joint.hpp"
#include "softkoop/rod/simulate.hpp"
#include "softkoop/rod/system.hpp"

namespace softkoop::bindings {
namespace {

using rod::Mat3R;
using rod::RodSystem;

// Accept any array-like (lists from the Python layer, numba-created arrays); dtype and shape
// are checked by common.hpp's as_vector/as_matrix afterwards.
py::array f64(const py::object& x) {
  py::array a = py::array::ensure(x);
  if (!a) throw InvalidArgument("expected an array of numbers");
  return a;
}

Vec3 vec3(const py::array& a0, const char* name) {
  py::array a = f64(a0);
  auto v = as_vector(a, name, 3);
  Vec3 out(v[0], v[1], v[2]);
  if (!out.allFinite()) throw InvalidArgument(std::string(name) + ": must be finite");
  return out;
}

// (N, 3) numpy -> 3 x N
Mat3X field(const py::array& a0, const char* name, py::ssize_t n) {
  py::array a = f64(a0);
  auto m = as_matrix(a, name, n, 3);
  Mat3X out = m.transpose();
  if (!out.allFinite()) throw InvalidArgument(std::string(name) + ": contains NaN or inf");
  return out;
}

std::vector<Mat3R> matrices(const py::array& a0, const char* name, py::ssize_t n) {
  py::array a = f64(a0);
  check_array(a, name, {n, 3, 3});
  auto arr = py::array_t<double, py::array::c_style | py::array::forcecast>::ensure(a);
  std::vector<Mat3R> out(static_cast<size_t>(arr.shape(0)));
  const double* p = arr.data();
  for (size_t k = 0; k < out.size(); ++k) out[k] = Eigen::Map<const Mat3R>(p + 9 * k);
  return out;
}

VecX per_element(const py::object& x, const char* name, int n) {
  py::array a = f64(x);
  if (a.ndim() == 0) {
    double v = a.cast<double>();
    return VecX::Constant(n, v);
  }
  auto v = as_vector(a, name, n);
  return VecX(v);
}

const rod::Rod& rod_at(const RodSystem& s, int i) {
  if (i < 0 || i >= s.n_rods())
    throw InvalidArgument("rod: index " + std::to_string(i) + " out of range (system has " +
                          std::to_string(s.n_rods()) + " rods)");
  return s.rods()[i];
}

// Zero-copy writable view of a 3 x N structure-of-arrays field as (N, 3) (strides (8, 8N)),
// tied to the owning system.
py::array view3(py::object owner, rod::Field3& m) {
  return py::array_t<double>({m.cols(), Index(3)},
                             {Index(sizeof(double)), Index(m.cols() * sizeof(double))}, m.data(),
                             owner);
}

// Zero-copy writable (n_elems, 3, 3) view of the (9, n_elems) director field.
py::array view_dirs(py::object owner, rod::Field9& d) {
  const Index n = d.cols();
  return py::array_t<double>(
      {n, Index(3), Index(3)},
      {Index(sizeof(double)), Index(3 * n * sizeof(double)), Index(n * sizeof(double))}, d.data(),
      owner);
}

py::array copy_mats(const std::vector<Mat3R>& d) {
  py::array_t<double> out({static_cast<py::ssize_t>(d.size()), py::ssize_t(3), py::ssize_t(3)});
  double* p = out.mutable_data();
  for (size_t k = 0; k < d.size(); ++k) Eigen::Map<Mat3R>(p + 9 * k) = d[k];
  return out;
}

py::array copy3(const rod::Field3& m) {
  py::array_t<double> out({m.cols(), Index(3)});
  Eigen::Map<Mat3X>(out.mutable_data(), 3, m.cols()) = m;
  return out;
}

py::array copyv(const VecX& v) {
  py::array_t<double> out(v.size());
  Eigen::Map<VecX>(out.mutable_data(), v.size()) = v;
  return out;
}

rod::DampingProtocol protocol_from(const std::string& s) {
  if (s == "damping_constant") return rod::DampingProtocol::DampingConstant;
  if (s == "uniform") return rod::DampingProtocol::Uniform;
  if (s == "physical") return rod::DampingProtocol::Physical;
  throw InvalidArgument("protocol: expected 'damping_constant', 'uniform' or 'physical', got '" +
                        s + "'");
}

rod::Stepper stepper_from(const std::string& s) {
  if (s == "PositionVerlet") return rod::Stepper::PositionVerlet;
  if (s == "PEFRL") return rod::Stepper::PEFRL;
  if (s == "implicit") return rod::Stepper::Implicit;
  throw InvalidArgument("stepper: expected 'PositionVerlet', 'PEFRL' or 'implicit', got '" + s +
                        "'");
}

py::dict implicit_stats_dict(const rod::ImplicitStats& st) {
  py::dict d;
  d["steps"] = st.steps;
  d["rejected"] = st.rejected;
  d["newton_iterations"] = st.newton;
  d["jacobians"] = st.jacobians;
  d["residuals"] = st.residuals;
  d["min_dt"] = st.min_dt;
  d["max_error"] = st.max_error;
  return d;
}

std::vector<std::pair<int, int>> tracking_pairs(const py::array& a) {
  auto arr = py::array_t<long long, py::array::c_style | py::array::forcecast>::ensure(a);
  if (!arr || arr.ndim() != 2 || arr.shape(1) != 2)
    throw InvalidArgument(
        "tracking: expected an integer array of shape (n_tracking, 2) of (rod, node)");
  std::vector<std::pair<int, int>> out;
  for (py::ssize_t i = 0; i < arr.shape(0); ++i)
    out.emplace_back(static_cast<int>(arr.at(i, 0)), static_cast<int>(arr.at(i, 1)));
  return out;
}

struct Buffers {
  py::array_t<double> t, tracking, positions, velocities, directors;
};

// Allocate outputs with a leading batch dimension when B >= 0, and point `rec` into them.
Buffers allocate(const RodSystem& s, long B, long T, rod::Recording& rec, bool pos, bool vel,
                 bool dirs) {
  Buffers b;
  const py::ssize_t S = T + 1, nt = static_cast<py::ssize_t>(rec.tracking.size());
  auto shape = [&](std::vector<py::ssize_t> tail) {
    std::vector<py::ssize_t> sh;
    if (B >= 0) sh.push_back(B);
    sh.push_back(S);
    sh.insert(sh.end(), tail.begin(), tail.end());
    return sh;
  };
  b.t = py::array_t<double>(shape({}));
  rec.t = b.t.mutable_data();
  b.tracking = py::array_t<double>(shape({nt, 3}));
  rec.tracking_out = b.tracking.mutable_data();
  if (pos) {
    b.positions = py::array_t<double>(shape({s.total_nodes(), 3}));
    rec.positions = b.positions.mutable_data();
  }
  if (vel) {
    b.velocities = py::array_t<double>(shape({s.total_nodes(), 3}));
    rec.velocities = b.velocities.mutable_data();
  }
  if (dirs) {
    b.directors = py::array_t<double>(shape({s.total_elems(), 3, 3}));
    rec.directors = b.directors.mutable_data();
  }
  return b;
}

py::dict to_dict(const Buffers& b, bool pos, bool vel, bool dirs) {
  py::dict d;
  d["t"] = b.t;
  d["tracking"] = b.tracking;
  if (pos) d["positions"] = b.positions;
  if (vel) d["velocities"] = b.velocities;
  if (dirs) d["directors"] = b.directors;
  return d;
}

void bind_rod(py::module_& root) {
  py::module_ m = root.def_submodule(
      "rod",
      "Cosserat rod engine (PyElastica 1.0.0 semantics): systems of rods, forcings, "
      "boundary conditions, dampers, joints, sampled and batch simulation.");

  py::class_<RodSystem> cls(m, "RodSystem",
                            "A system of Cosserat rods stepped together with PositionVerlet.\n"
                            "Add rods, then forcings/constraints/dampers/joints by rod index (FIFO "
                            "order), then finalize().");
  cls.def(py::init<>())
      .def(
          "add_straight_rod",
          [](RodSystem& s, int n_elements, const py::array& start, const py::array& direction,
             const py::array& normal, double base_length, const py::object& radius,
             const py::object& density, double youngs_modulus, double shear_modulus, double alpha_c,
             const py::object& rest_sigma, const py::object& rest_kappa, const std::string& name) {
            if (n_elements < 2)
              throw InvalidArgument("n_elements: a rod needs at least 2 elements, got " +
                                    std::to_string(n_elements));
            auto spec = rod::straight_rod_spec(
                n_elements, vec3(start, "start"), vec3(direction, "direction"),
                vec3(normal, "normal"), base_length, per_element(radius, "base_radius", n_elements),
                per_element(density, "density", n_elements), youngs_modulus, shear_modulus,
                alpha_c);
            if (!rest_sigma.is_none())
              spec.rest_sigma = field(py::array::ensure(rest_sigma), "rest_sigma", n_elements);
            if (!rest_kappa.is_none())
              spec.rest_kappa = field(py::array::ensure(rest_kappa), "rest_kappa", n_elements - 1);
            return s.add_rod(spec, name);
          },
          py::arg("n_elements"), py::arg("start"), py::arg("direction"), py::arg("normal"),
          py::arg("base_length"), py::arg("base_radius"), py::arg("density"), py::kw_only(),
          py::arg("youngs_modulus"), py::arg("shear_modulus"), py::arg("alpha_c") = 27.0 / 28.0,
          py::arg("rest_sigma") = py::none(), py::arg("rest_kappa") = py::none(),
          py::arg("name") = "",
          "Add a straight rod (PyElastica straight_rod geometry). Returns the rod index.")
      .def(
          "add_rod",
          [](RodSystem& s, const py::array& positions, const py::array& directors,
             const py::object& radius, const py::object& density, double E, double G,
             double alpha_c, const py::object& rest_sigma, const py::object& rest_kappa,
             const py::object& shear_matrix, const py::object& bend_matrix,
             const std::string& name) {
            check_array(directors, "directors", {-1, 3, 3});
            const int ne = static_cast<int>(directors.shape(0));
            if (ne < 2) throw InvalidArgument("directors: a rod needs at least 2 elements");
            rod::RodSpec spec;
            spec.positions = field(positions, "positions", ne + 1);
            spec.directors = matrices(directors, "directors", ne);
            spec.radius = per_element(radius, "radius", ne);
            spec.density = per_element(density, "density", ne);
            spec.youngs_modulus = E;
            spec.shear_modulus = G;
            spec.alpha_c = alpha_c;
            if (!rest_sigma.is_none())
              spec.rest_sigma = field(py::array::ensure(rest_sigma), "rest_sigma", ne);
            if (!rest_kappa.is_none())
              spec.rest_kappa = field(py::array::ensure(rest_kappa), "rest_kappa", ne - 1);
            if (!shear_matrix.is_none())
              spec.shear_matrix = matrices(py::array::ensure(shear_matrix), "shear_matrix", ne);
            if (!bend_matrix.is_none())
              spec.bend_matrix = matrices(py::array::ensure(bend_matrix), "bend_matrix", ne - 1);
            return s.add_rod(spec, name);
          },
          py::arg("positions"), py::arg("directors"), py::arg("radius"), py::arg("density"),
          py::kw_only(), py::arg("youngs_modulus"), py::arg("shear_modulus"),
          py::arg("alpha_c") = 27.0 / 28.0, py::arg("rest_sigma") = py::none(),
          py::arg("rest_kappa") = py::none(), py::arg("shear_matrix") = py::none(),
          py::arg("bend_matrix") = py::none(), py::arg("name") = "",
          "Add a rod from explicit arrays: positions (n_nodes, 3), directors (n_elems, 3, 3) rows "
          "d1,d2,d3,\n"
          "radius/density scalar or (n_elems,), rest_sigma (n_elems, 3), rest_kappa (n_elems-1, "
          "3),\n"
          "shear_matrix (n_elems, 3, 3), bend_matrix (n_elems-1, 3, 3) override the moduli.")
      .def(
          "set_legacy_damping",
          [](RodSystem& s, int r, const py::object& nu, const py::object& nu_t) {
            const int ne = rod_at(s, r).n_elems;
            VecX a = per_element(nu, "nu", ne);
            VecX b = nu_t.is_none() ? a : per_element(nu_t, "nu_for_torques", ne);
            s.set_legacy_damping(r, a, b);
          },
          py::arg("rod"), py::arg("nu"), py::arg("nu_for_torques") = py::none(),
          "Legacy (PyElastica <= 0.2.4) per-length internal damping nu [kg/(m s)] "
          "(docs/theory/rod.md §4.2).")
      .def(
          "add_gravity",
          [](RodSystem& s, int r, const py::array& g) {
            return s.add_interaction(
                std::make_unique<rod::GravityForces>(r, vec3(g, "acc_gravity")));
          },
          py::arg("rod"), py::arg("acc_gravity"))
      .def(
          "add_uniform_forces",
          [](RodSystem& s, int r, double force, const py::array& dir) {
            return s.add_interaction(
                std::make_unique<rod::UniformForces>(r, force * vec3(dir, "direction")));
          },
          py::arg("rod"), py::arg("force"), py::arg("direction"),
          "PyElastica UniformForces (total force).")
      .def(
          "add_uniform_torques",
          [](RodSystem& s, int r, double torque, const py::array& dir) {
            return s.add_interaction(
                std::make_unique<rod::UniformTorques>(r, torque * vec3(dir, "direction")));
          },
          py::arg("rod"), py::arg("torque"), py::arg("direction"),
          "PyElastica UniformTorques (lab-frame total).")
      .def(
          "add_endpoint_forces",
          [](RodSystem& s, int r, const py::array& fs, const py::array& fe, double ramp) {
            return s.add_interaction(std::make_unique<rod::EndpointForces>(
                r, vec3(fs, "start_force"), vec3(fe, "end_force"), ramp));
          },
          py::arg("rod"), py::arg("start_force"), py::arg("end_force"), py::arg("ramp_up_time"))
      .def(
          "add_muscle_torques",
          [](RodSystem& s, int r, const py::array& beta, const py::array& sarr, double period,
             double wave_number, double phase_shift, const py::array& dir, double ramp) {
            const int ne = rod_at(s, r).n_elems;
            VecX b(as_vector(f64(beta), "beta", ne)), sv(as_vector(f64(sarr), "s", ne));
            return s.add_interaction(std::make_unique<rod::MuscleTorques>(
                r, b, sv, period, wave_number, phase_shift, vec3(dir, "direction"), ramp));
          },
          py::arg("rod"), py::arg("beta"), py::arg("s"), py::arg("period"), py::arg("wave_number"),
          py::arg("phase_shift"), py::arg("direction"), py::arg("ramp_up_time"),
          "PyElastica MuscleTorques with the envelope beta(s_k) pre-evaluated at s = "
          "cumsum(rest_lengths)/L.")
      .def(
          "add_spline_muscle_torques",
          [](RodSystem& s, int r, int n_cp, double base_length, double scale, int component,
             double max_rate, const std::string& profile) {
            const int ne = rod_at(s, r).n_elems;
            rod::MuscleProfile p;
            if (profile == "current")
              p = rod::MuscleProfile::Current;
            else if (profile == "material")
              p = rod::MuscleProfile::Material;
            else
              throw py::value_error(
                  "profile: expected 'material' (rest arclength) or 'current' (current "
                  "arclength), got '" +
                  profile + "'");
            return s.add_interaction(std::make_unique<rod::SplineMuscleTorques>(
                r, n_cp, base_length, scale, component, max_rate, ne, p));
          },
          py::arg("rod"), py::arg("n_control_points"), py::arg("base_length"),
          py::arg("torque_scale"), py::arg("component"),
          py::arg("max_rate") = std::numeric_limits<double>::infinity(),
          py::arg("profile") = "current",
          "Spline muscle torques (docs/theory/rod.md §8); returns the offset of its "
          "n_control_points inputs. profile: 'current' "
          "evaluates the spline at the current arclength whenever an input changes, 'material' at "
          "the rest "
          "arclength (a fixed linear map of the inputs).")
      .def(
          "add_actuated_uniform_force",
          [](RodSystem& s, int r, const py::array& dir, double scale) {
            rod_at(s, r);
            return s.add_interaction(
                std::make_unique<rod::ActuatedUniformForce>(r, vec3(dir, "direction"), scale));
          },
          py::arg("rod"), py::arg("direction"), py::arg("scale"),
          "UniformForces with total force scale*u*direction, u the next input; returns its input "
          "offset.")
      .def(
          "add_one_end_fixed",
          [](RodSystem& s, int r) {
            s.add_constraint(r, std::make_unique<rod::OneEndFixedBC>(rod_at(s, r)));
          },
          py::arg("rod"), "OneEndFixedBC: node 0 and element 0 clamped at their current values.")
      .def(
          "add_fixed_constraint",
          [](RodSystem& s, int r, std::vector<int> nodes, std::vector<int> elems) {
            s.add_constraint(r,
                             std::make_unique<rod::GeneralConstraint>(
                                 rod_at(s, r), nodes, elems, std::array<bool, 3>{true, true, true},
                                 std::array<bool, 3>{true, true, true}, true));
          },
          py::arg("rod"), py::arg("node_indices"), py::arg("element_indices"))
      .def(
          "add_general_constraint",
          [](RodSystem& s, int r, std::vector<int> nodes, std::vector<int> elems,
             std::array<bool, 3> tsel, std::array<bool, 3> rsel) {
            s.add_constraint(r, std::make_unique<rod::GeneralConstraint>(rod_at(s, r), nodes, elems,
                                                                         tsel, rsel, false));
          },
          py::arg("rod"), py::arg("node_indices"), py::arg("element_indices"),
          py::arg("translational_constraint_selector"), py::arg("rotational_constraint_selector"))
      .def(
          "add_damper",
          [](RodSystem& s, int r, const std::string& protocol, double dt, double gamma,
             double gamma2) {
            s.add_damper(r, std::make_unique<rod::AnalyticalLinearDamper>(
                                rod_at(s, r), protocol_from(protocol), gamma, gamma2, dt));
          },
          py::arg("rod"), py::arg("protocol"), py::arg("time_step"), py::arg("gamma"),
          py::arg("gamma2") = 0.0,
          "AnalyticalLinearDamper: protocol 'damping_constant' (gamma), 'uniform' (gamma) or "
          "'physical'\n"
          "(gamma = translational, gamma2 = rotational).")
      .def(
          "add_free_joint",
          [](RodSystem& s, int r1, int i1, int r2, int i2, double k, double nu) {
            auto a = rod::resolve_joint_end(s.rods(), r1, i1, "first_rod");
            auto b = rod::resolve_joint_end(s.rods(), r2, i2, "second_rod");
            return s.add_interaction(std::make_unique<rod::FreeJoint>(a, b, k, nu));
          },
          py::arg("first_rod"), py::arg("first_connect_idx"), py::arg("second_rod"),
          py::arg("second_connect_idx"), py::arg("k"), py::arg("nu"))
      .def(
          "add_hinge_joint",
          [](RodSystem& s, int r1, int i1, int r2, int i2, double k, double nu, double kt,
             const py::array& n) {
            auto a = rod::resolve_joint_end(s.rods(), r1, i1, "first_rod");
            auto b = rod::resolve_joint_end(s.rods(), r2, i2, "second_rod");
            return s.add_interaction(
                std::make_unique<rod::HingeJoint>(a, b, k, nu, kt, vec3(n, "normal_direction")));
          },
          py::arg("first_rod"), py::arg("first_connect_idx"), py::arg("second_rod"),
          py::arg("second_connect_idx"), py::arg("k"), py::arg("nu"), py::arg("kt"),
          py::arg("normal_direction"))
      .def(
          "add_fixed_joint",
          [](RodSystem& s, int r1, int i1, int r2, int i2, double k, double nu, double kt,
             double nut, const py::object& rest) {
            auto a = rod::resolve_joint_end(s.rods(), r1, i1, "first_rod");
            auto b = rod::resolve_joint_end(s.rods(), r2, i2, "second_rod");
            Mat3R R = Mat3R::Identity();
            if (!rest.is_none()) {
              auto m3 = as_matrix(f64(rest), "rest_rotation_matrix", 3, 3);
              R = m3;
            }
            return s.add_interaction(std::make_unique<rod::FixedJoint>(a, b, k, nu, kt, nut, R));
          },
          py::arg("first_rod"), py::arg("first_connect_idx"), py::arg("second_rod"),
          py::arg("second_connect_idx"), py::arg("k"), py::arg("nu"), py::arg("kt"),
          py::arg("nut") = 0.0, py::arg("rest_rotation_matrix") = py::none())
      .def(
          "relative_rotation",
          [](const RodSystem& s, int r1, int i1, int r2, int i2) {
            auto a = rod::resolve_joint_end(s.rods(), r1, i1, "first_rod");
            auto b = rod::resolve_joint_end(s.rods(), r2, i2, "second_rod");
            return Eigen::Matrix3d(rod::relative_rotation(s.rods(), a, b));
          },
          py::arg("first_rod"), py::arg("first_idx"), py::arg("second_rod"), py::arg("second_idx"),
          "C1·C2ᵀ of the current frames (PyElastica get_relative_rotation_two_systems).")
      .def("finalize", &RodSystem::finalize)
      .def_property_readonly("finalized", &RodSystem::finalized)
      .def(
          "step",
          [](RodSystem& s, double dt, long n, const std::string& stepper) {
            if (!(dt > 0) || !std::isfinite(dt))
              throw InvalidArgument("dt: must be finite and > 0");
            if (n < 1) throw InvalidArgument("n: must be >= 1");
            if (!s.finalized()) throw InvalidArgument("step: call finalize() first");
            s.check_time_step(dt);
            const auto st = stepper_from(stepper);
            if (st == rod::Stepper::Implicit) {  // n steps of at most dt, adaptive below it
              rod::ImplicitMidpoint implicit(s);
              without_gil([&] {
                implicit.advance(dt * static_cast<double>(n), dt);
                implicit.refresh_workspace();
              });
              return s.time();
            }
            // Only the last step's diagnostic workspace can be seen from Python (steps()).
            without_gil([&] {
              st == rod::Stepper::PositionVerlet ? s.steps(dt, n) : s.steps_pefrl(dt, n);
            });
            return s.time();
          },
          py::arg("dt"), py::arg("n") = 1, py::arg("stepper") = "PositionVerlet",
          "Advance n steps of size dt; returns the new time. Raises SimulationDiverged on NaN. "
          "With\n"
          "stepper='implicit', advance n·dt by implicit midpoint steps of at most dt.")
      .def(
          "set_inputs",
          [](RodSystem& s, const py::array& u) {
            auto v = as_vector(f64(u), "u", s.n_inputs());
            VecX c(v);
            if (!c.allFinite()) throw InvalidArgument("u: contains NaN or inf");
            s.set_inputs(c.data());
          },
          py::arg("u"))
      .def("reset_actuators", &RodSystem::reset_actuators)
      .def_property_readonly("n_inputs", &RodSystem::n_inputs)
      .def_property_readonly("n_rods", &RodSystem::n_rods)
      .def_property_readonly("total_nodes", &RodSystem::total_nodes)
      .def_property_readonly("total_elems", &RodSystem::total_elems)
      .def_property("time", &RodSystem::time, &RodSystem::set_time)
      .def_property("step_count", &RodSystem::step_count, &RodSystem::set_step_count)
      .def("stable_dt", &RodSystem::stable_dt,
           "Stability estimate [s] including joint stiffness (docs/theory/rod.md §9).")
      .def(
          "n_elems", [](const RodSystem& s, int r) { return rod_at(s, r).n_elems; }, py::arg("rod"))
      .def(
          "copy", [](const RodSystem& s) { return RodSystem(s); },
          "Deep copy (state, caches, everything).")
      .def("__copy__", [](const RodSystem& s) { return RodSystem(s); })
      .def(
          "__deepcopy__", [](const RodSystem& s, py::object) { return RodSystem(s); },
          py::arg("memo"))
      .def(
          "assign", [](RodSystem& s, const RodSystem& other) { s = other; }, py::arg("other"),
          "Overwrite this system with a copy of `other` (views taken before become invalid).");

  // Zero-copy live state views (valid while the system lives and no rod is added).
  auto live = [&cls](const char* name, rod::Field3 rod::Rod::*member, const char* doc) {
    cls.def(
        name,
        [member](py::object self, int r) {
          RodSystem& s = self.cast<RodSystem&>();
          rod_at(s, r);
          if (!s.finalized()) throw InvalidArgument("state views need a finalized system");
          // Python may write it from now on (Rod::external_forces_idle)
          if (member == &rod::Rod::external_forces) s.rods()[r].expose_external_forces();
          return view3(self, s.rods()[r].*member);
        },
        py::arg("rod") = 0, doc);
  };
  live("position", &rod::Rod::position, "Live (n_nodes, 3) view of node positions [m] (lab).");
  live("velocity", &rod::Rod::velocity, "Live (n_nodes, 3) view of node velocities [m/s] (lab).");
  live("omega", &rod::Rod::omega, "Live (n_elems, 3) view of angular velocities [rad/s] (local).");
  live("external_forces", &rod::Rod::external_forces,
       "Live (n_nodes, 3) external forces [N] (lab).");
  live("external_torques", &rod::Rod::external_torques,
       "Live (n_elems, 3) external torques [N m] (local).");
  cls.def(
      "director",
      [](py::object self, int r) {
        RodSystem& s = self.cast<RodSystem&>();
        rod_at(s, r);
        if (!s.finalized()) throw InvalidArgument("state views need a finalized system");
        return view_dirs(self, s.rods()[r].director);
      },
      py::arg("rod") = 0, "Live (n_elems, 3, 3) view of directors (rows d1, d2, d3).");
  cls.def(
      "rod_data",
      [](const RodSystem& s, int r) {
        const rod::Rod& R = rod_at(s, r);
        py::dict d;
        d["rest_lengths"] = copyv(R.rest_lengths);
        d["rest_voronoi_lengths"] = copyv(R.rest_voronoi_lengths);
        d["mass"] = copyv(R.mass);
        d["volume"] = copyv(R.volume);
        d["lengths"] = copyv(R.lengths);
        d["radius"] =
            copyv((R.volume.array() / R.lengths.array() / 3.14159265358979323846).sqrt().matrix());
        d["dilatation"] = copyv(R.dilatation);
        d["mass_second_moment_of_inertia"] = copy_mats(R.mass_moi);
        d["shear_matrix"] = copy_mats(R.shear_matrix);
        d["bend_matrix"] = copy_mats(R.bend_matrix);
        d["sigma"] = copy3(R.sigma);
        d["kappa"] = copy3(R.kappa);
        d["internal_forces"] = copy3(R.internal_forces);
        d["internal_torques"] = copy3(R.internal_torques);
        d["energy"] =
            py::dict(py::arg("translational") = R.translational_energy(),
                     py::arg("rotational") = R.rotational_energy(),
                     py::arg("bending") = R.bending_energy(), py::arg("shear") = R.shear_energy());
        return d;
      },
      py::arg("rod") = 0, "Copies of a rod's model constants, strains and energies (diagnostics).");

  py::class_<rod::ImplicitMidpoint>(
      m, "ImplicitStepper",
      "The implicit stepper of a finalized system (its rods and joints): implicit midpoint or\n"
      "Rosenbrock-W, chosen by `integrator`. It is kept between simulate calls\n"
      "(simulate(..., stepper='implicit', implicit_stepper=it)) so that its factored Jacobian\n"
      "and adaptive step survive from one call to the next.")
      .def(py::init([](RodSystem& s, const std::string& integrator, int rosenbrock_refresh,
                       bool corotated_jacobian) {
             if (!s.finalized()) throw InvalidArgument("system: call finalize() first");
             rod::ImplicitOptions opt;
             if (integrator == "rosenbrock")
               opt.integrator = rod::ImplicitOptions::Integrator::RosenbrockW;
             else if (integrator != "midpoint")
               throw InvalidArgument("integrator: expected 'midpoint' or 'rosenbrock', got '" +
                                     integrator + "'");
             if (rosenbrock_refresh < 1)
               throw InvalidArgument("rosenbrock_refresh: must be >= 1 (steps per matrix)");
             opt.rosenbrock_refresh = rosenbrock_refresh;
             opt.corotated_jacobian = corotated_jacobian;
             return std::make_unique<rod::ImplicitMidpoint>(s, opt);
           }),
           py::arg("system"), py::arg("integrator") = "midpoint",
           py::arg("rosenbrock_refresh") = 10, py::arg("corotated_jacobian") = true,
           py::keep_alive<1, 2>(),
           "integrator: 'midpoint' (implicit midpoint rule, Newton) or 'rosenbrock' (the\n"
           "two-stage Rosenbrock-W method ROS2, steps of dt under an error control, lone rods\n"
           "without joints;\n"
           "rosenbrock_refresh: steps between refreshes of its matrix;\n"
           "corotated_jacobian: midpoint, lone rods: reuse the factored Jacobian rotated with\n"
           "the elements since it was built (docs/implicit.md), else as it was built).")
      .def_property_readonly(
          "stats", [](const rod::ImplicitMidpoint& im) { return implicit_stats_dict(im.stats()); },
          "Counters since construction: steps, rejected, newton_iterations, jacobians, "
          "residuals, min_dt, max_error (Rosenbrock-W: largest error estimate of an accepted step).");

  m.def(
      "simulate",
      [](RodSystem& s, const py::array& U, long steps_per_sample, double dt,
         const py::array& tracking, bool pos, bool vel, bool dirs, const std::string& stepper,
         py::object progress, rod::ImplicitMidpoint* implicit_stepper) {
        check_array(f64(U), "U", {-1, s.n_inputs()});
        auto Uc = py::array_t<double, py::array::c_style | py::array::forcecast>::ensure(U);
        rod::SimulationOptions opt;
        opt.steps_per_sample = steps_per_sample;
        opt.dt = dt;
        opt.stepper = stepper_from(stepper);
        rod::ImplicitStats stats;
        opt.implicit_stats = &stats;
        if (implicit_stepper && opt.stepper != rod::Stepper::Implicit)
          throw InvalidArgument("implicit_stepper: only with stepper='implicit'");
        opt.implicit_stepper = implicit_stepper;
        rod::Recording rec;
        rec.tracking = tracking_pairs(tracking);
        rod::check_tracking(s, rec.tracking);
        const long T = static_cast<long>(Uc.shape(0));
        Buffers b = allocate(s, -1, T, rec, pos, vel, dirs);
        // Always a callback, even without `progress`: it is what checks for Ctrl-C (every few
        // samples, see rod::simulate), so a long callback-free simulate stays interruptible.
        ProgressCallback cb = progress_adapter(progress);
        const double* u = Uc.data();
        without_gil([&] { rod::simulate(s, u, T, opt, rec, cb); });
        py::dict d = to_dict(b, pos, vel, dirs);
        if (opt.stepper == rod::Stepper::Implicit) d["implicit_stats"] = implicit_stats_dict(stats);
        return d;
      },
      py::arg("system"), py::arg("U"), py::arg("steps_per_sample"), py::arg("dt"),
      py::arg("tracking"), py::arg("record_positions") = false,
      py::arg("record_velocities") = false, py::arg("record_directors") = false,
      py::arg("stepper") = "PositionVerlet", py::arg("progress") = py::none(),
      py::arg("implicit_stepper") = nullptr,
      "Advance `system` in place through schedule U (T, n_inputs) (zero-order hold); returns a "
      "dict of\n"
      "arrays with T+1 samples: t, tracking (T+1, n_tracking, 3) and the requested records (with\n"
      "stepper='implicit' also implicit_stats: steps, rejected, newton_iterations, jacobians, "
      "residuals,\n"
      "min_dt). implicit_stepper: an ImplicitStepper on `system` to continue with (it keeps its\n"
      "Jacobian between calls; its counters accumulate).");

  m.def(
      "simulate_batch",
      [](const RodSystem& s, const py::array& U, long steps_per_sample, double dt,
         const py::array& tracking, bool pos, bool vel, bool dirs, const std::string& stepper,
         int threads, py::object progress) {
        check_array(f64(U), "U", {-1, -1, s.n_inputs()});
        auto Uc = py::array_t<double, py::array::c_style | py::array::forcecast>::ensure(U);
        rod::SimulationOptions opt;
        opt.steps_per_sample = steps_per_sample;
        opt.dt = dt;
        opt.stepper = stepper_from(stepper);
        rod::Recording rec;
        rec.tracking = tracking_pairs(tracking);
        rod::check_tracking(s, rec.tracking);
        const long B = static_cast<long>(Uc.shape(0)), T = static_cast<long>(Uc.shape(1));
        Buffers b = allocate(s, B, T, rec, pos, vel, dirs);
        std::vector<rod::ImplicitStats> stats(opt.stepper == rod::Stepper::Implicit ? B : 0);
        const double* u = Uc.data();
        // Workers run on a helper thread; this (main) thread polls every 50 ms with the GIL to
        // report progress and honour Ctrl-C (signals are only delivered to the main thread).
        std::atomic<long> done{0};
        std::atomic<bool> cancel{false}, finished{false};
        std::exception_ptr err;
        // The Python exception that stopped the batch (KeyboardInterrupt from a signal, or what
        // the callback raised), held as the error_already_set that fetched it and rethrown after
        // the worker joined with the GIL held, so Python sees the original exception.
        std::exception_ptr py_err;
        {
          py::gil_scoped_release nogil;
          std::thread worker([&] {
            try {
              rod::simulate_batch(
                  s, u, B, T, opt, rec, threads,
                  [&](long d) {
                    done.store(d);
                    return true;
                  },
                  &cancel, stats.data());
            } catch (...) {
              err = std::current_exception();
            }
            finished.store(true);
          });
          long reported = -1;
          bool interrupted = false;
          // The first poll is immediate (progress(0, B): a callback that stops at once stops the
          // batch however short it is); then every 50 ms, woken early when the workers finish.
          while (!finished.load()) {
            {
              py::gil_scoped_acquire gil;
              try {
                if (PyErr_CheckSignals() != 0) throw py::error_already_set();
                const long d = done.load();
                if (!progress.is_none() && d != reported) {
                  reported = d;
                  py::object r = progress(d, B);
                  if (!r.is_none() && !r.cast<bool>()) cancel.store(true);
                }
              } catch (...) {  // error_already_set, or a cast error of the callback's result
                py_err = std::current_exception();
                cancel.store(true);
                interrupted = true;
              }
              if (interrupted) break;
            }
            for (int i = 0; i < 10 && !finished.load(); ++i)
              std::this_thread::sleep_for(std::chrono::milliseconds(5));
          }
          worker.join();
        }
        if (py_err) std::rethrow_exception(py_err);
        if (!progress.is_none()) progress(done.load(), B);
        if (err) std::rethrow_exception(err);
        py::dict d = to_dict(b, pos, vel, dirs);
        if (opt.stepper == rod::Stepper::Implicit) {
          py::list per;
          for (const auto& st : stats) per.append(implicit_stats_dict(st));
          d["implicit_stats"] = per;
        }
        return d;
      },
      py::arg("system"), py::arg("U"), py::arg("steps_per_sample"), py::arg("dt"),
      py::arg("tracking"), py::arg("record_positions") = false,
      py::arg("record_velocities") = false, py::arg("record_directors") = false,
      py::arg("stepper") = "PositionVerlet", py::arg("threads") = 0,
      py::arg("progress") = py::none(),
      "Simulate B independent copies of `system` (unchanged) under U (B, T, n_inputs) on C++ "
      "threads with\n"
      "the GIL released; progress(done, B) is called from the main thread; Ctrl-C cancels.\n"
      "With stepper='implicit' also implicit_stats: one counter dict per trajectory.");
}

}  // namespace

SOFTKOOP_BINDINGS(10, bind_rod);

}  // namespace softkoop::bindings
