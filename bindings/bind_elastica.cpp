// softkoop._core.elastica: the engine behind softkoop.elastica (PyElastica 1.0.0 front end).
// A thin builder over rod::RodSystem: rods from explicit PyElastica-layout arrays, forcings,
// constraints, dampers and joints by rod index in the order the Python layer decides, live
// zero-copy state views, and the C++ time loop (GIL released). No algorithms here.
#include <algorithm>
#include <array>
#include <cmath>
#include <cstring>
#include <memory>
#include <string>
#include <vector>

#include "softkoop/rod/constraint.hpp"
#include "softkoop/rod/contact_cylinder_plane.hpp"
#include "softkoop/rod/contact_plane.hpp"
#include "softkoop/rod/contact_rigid_body.hpp"
#include "softkoop/rod/contact_rod.hpp"
#include "softkoop/rod/damper.hpp"
#include "softkoop/rod/forcing.hpp"
#include "softkoop/rod/frontend_hooks.hpp"
#include "softkoop/rod/helical_buckling_bc.hpp"
#include "softkoop/rod/joint.hpp"
#include "softkoop/rod/laplace_dissipation_filter.hpp"
#include "softkoop/rod/restart_constraints.hpp"
#include "softkoop/rod/rigid_body.hpp"
#include "softkoop/rod/rigid_body_forcing.hpp"
#include "softkoop/rod/rigid_body_gravity.hpp"
#include "softkoop/rod/ring_periodic_boundary.hpp"
#include "softkoop/rod/sinusoidal_endpoint_forces.hpp"
#include "softkoop/rod/slender_body_theory.hpp"
#include "softkoop/rod/system.hpp"

#include "common.hpp"
#include "registry.hpp"

namespace softkoop::bindings {
namespace {

using rod::Mat3R;
using rod::RodSystem;

// (3, N) numpy -> Matrix3Xd
Mat3X to_mat3x(const py::array& a, const char* name, py::ssize_t n) {
  return Mat3X(as_matrix(a, name, 3, n));
}

// (3, 3, N) numpy (PyElastica director layout) -> N row-major blocks
std::vector<Mat3R> to_blocks(const py::array& a, const char* name, py::ssize_t n) {
  check_array(a, name, {3, 3, n});
  auto u = a.unchecked<double, 3>();
  std::vector<Mat3R> out(static_cast<size_t>(n));
  for (py::ssize_t k = 0; k < n; ++k)
    for (int i = 0; i < 3; ++i)
      for (int j = 0; j < 3; ++j) out[k](i, j) = u(i, j, k);
  return out;
}

Vec3 to_vec3(const py::array& a, const char* name) { return Vec3(as_vector(a, name, 3)); }

/// Re-derive a rod's hot-path caches (diagonals of S, B, J, J⁻¹, reciprocals of the rest
/// lengths and masses, the diagonal-path flag) from its constant arrays. PyElastica reads
/// mass, inertia, shear/bend matrices and rest lengths at every step, so a script may edit
/// them through the views at any time; the engine's caches must follow. Same-size
/// assignments: no buffer moves, so the kernel view's cached pointers stay valid.
void refresh_constants(rod::Rod& r) {
  auto is_diag = [](const std::vector<Mat3R>& Ms) {
    for (const Mat3R& M : Ms)
      if (M(0, 1) != 0 || M(0, 2) != 0 || M(1, 0) != 0 || M(1, 2) != 0 || M(2, 0) != 0 ||
          M(2, 1) != 0)
        return false;
    return true;
  };
  r.diagonal_ = is_diag(r.shear_matrix) && is_diag(r.bend_matrix) && is_diag(r.mass_moi) &&
                is_diag(r.inv_mass_moi);
  for (int k = 0; k < r.n_elems; ++k) {
    r.S_diag.col(k) = r.shear_matrix[k].diagonal();
    r.J_diag.col(k) = r.mass_moi[k].diagonal();
    r.Jinv_diag.col(k) = r.inv_mass_moi[k].diagonal();
  }
  for (int j = 0; j < r.n_voronoi(); ++j) r.B_diag.col(j) = r.bend_matrix[j].diagonal();
  r.inv_rest_lengths = r.rest_lengths.cwiseInverse();
  r.inv_rest_voronoi_lengths = r.rest_voronoi_lengths.cwiseInverse();
  r.inv_mass = r.mass.cwiseInverse();
}

/// Calls f(pointer, count) for each constant array refresh_constants derives caches from.
/// (std::vector<Mat3R> is contiguous 9-double blocks, as the views assume.)
template <class F>
void for_each_constant(rod::Rod& r, F&& f) {
  for (std::vector<Mat3R>* m : {&r.mass_moi, &r.inv_mass_moi, &r.shear_matrix, &r.bend_matrix})
    f(m->empty() ? nullptr : (*m)[0].data(), 9 * m->size());
  for (VecX* v : {&r.mass, &r.rest_lengths, &r.rest_voronoi_lengths})
    f(v->data(), size_t(v->size()));
}

/// True if a constant array of `r` differs from `snapshot` (byte-wise), which then takes the
/// current values. A memcmp sweep is several times cheaper than re-deriving the caches, so a
/// run that starts with nothing edited (the usual step loop) pays little for the check.
bool constants_changed(rod::Rod& r, std::vector<double>& snapshot) {
  size_t total = 0;
  for_each_constant(r, [&](const double*, size_t n) { total += n; });
  bool changed = snapshot.size() != total;
  size_t off = 0;
  if (!changed)
    for_each_constant(r, [&](const double* p, size_t n) {
      if (!changed && n && std::memcmp(p, snapshot.data() + off, n * sizeof(double)) != 0)
        changed = true;
      off += n;
    });
  if (changed) {
    snapshot.resize(total);
    off = 0;
    for_each_constant(r, [&](const double* p, size_t n) {
      if (n) std::memcpy(snapshot.data() + off, p, n * sizeof(double));
      off += n;
    });
  }
  return changed;
}

/// The compiled simulator. Owns the RodSystem; views returned by `view` keep it alive.
struct Engine {
  RodSystem sys;
  std::vector<std::vector<double>> snapshots;  // per rod, see constants_changed
  // `step` calls held back (rod::StepQueue) while no Python object can see the state: every
  // method that reads or writes it runs them first (flush). Enabled by hold_steps_while_unshared.
  rod::StepQueue held;
  bool radius_after_held = false;  // update_radii after running the held steps
  bool holding = false;
  // A script that reads the state after every step gains nothing from holding and pays its
  // bookkeeping: after a held step was run on its own the next `backoff` steps run at once
  // (doubling up to kMaxBackoff while that repeats, 0 again after a longer run).
  static constexpr long kMaxBackoff = 64;
  long backoff = 0, run_at_once = 0;
  // Every array the front end handed to Python code (weakly) and its reference count then: a
  // further reference means Python code may read the memory at any time, so no step is held.
  std::vector<std::pair<py::weakref, Py_ssize_t>> shared;

  /// Run the held steps (GIL released), then the radius they would have left. They run in
  /// pieces of kSignalEvery steps with a Ctrl-C check between them (signals reach only the
  /// main thread, under the GIL); pieces give the state of one run (StepQueue::run). Ctrl-C
  /// drops the steps not yet run and raises KeyboardInterrupt.
  void flush() {
    if (held.empty()) return;
    backoff = held.size() == 1 ? std::min(std::max(2 * backoff, 1L), kMaxBackoff) : 0;
    run_at_once = backoff;
    constexpr long kSignalEvery = 100;
    while (!held.empty()) {
      without_gil([&] { held.run(sys, kSignalEvery); });
      if (PyErr_CheckSignals() != 0) {
        held.clear();
        throw py::error_already_set();
      }
    }
    if (radius_after_held) update_radii();
  }
  /// True if no array handed out has gained a reference, and none has a weak reference but
  /// the engine's own (GIL held). weakref.ref(a) without a callback returns the engine's
  /// reference object itself, so a user's copy shows in that object's count; any other weak
  /// reference (callback, proxy) is a second entry in the array's list. A raw address taken
  /// from the array (ctypes, __array_interface__) cannot be seen: docs/elastica.md.
  bool unshared() const {
    for (const auto& [ref, count] : shared) {
      PyObject* o = PyWeakref_GetObject(ref.ptr());
      if (o == Py_None) continue;
      if (Py_REFCNT(o) != count || Py_REFCNT(ref.ptr()) != 1 || other_weakrefs(o)) return false;
    }
    return true;
  }
  static bool other_weakrefs(PyObject* o) {
    const Py_ssize_t offset = Py_TYPE(o)->tp_weaklistoffset;  // > 0 for numpy.ndarray
    if (offset <= 0) return false;
    auto* head = *reinterpret_cast<PyWeakReference**>(reinterpret_cast<char*>(o) + offset);
    return head != nullptr && head->wr_next != nullptr;
  }
  /// Before a run: caches follow the (possibly edited) constant arrays of every rod. A change
  /// while steps are held cannot come from Python (any access flushes first); it runs them with
  /// the caches they were queued with.
  /// The comparison and the rebuild run with the GIL released.
  void refresh_all() {
    snapshots.resize(sys.rods().size());
    std::vector<char> changed(snapshots.size());
    const bool any = without_gil([&] {
      bool found = false;
      for (size_t i = 0; i < snapshots.size(); ++i)
        found |= (changed[i] = constants_changed(sys.rods()[i], snapshots[i])) != 0;
      return found;
    });
    if (!any) return;
    flush();
    without_gil([&] {
      for (size_t i = 0; i < snapshots.size(); ++i)
        if (changed[i]) refresh_constants(sys.rods()[i]);
    });
  }
  /// After a run (and before a Python forcing): radius = sqrt(V / (π l)) from the current
  /// lengths, as PyElastica recomputes it in every internal-force evaluation.
  void update_radii() {
    for (rod::Rod& r : sys.rods()) r.update_radius();
  }

  rod::Rod& rod_at(int i) {
    if (i < 0 || i >= sys.n_rods())
      throw InvalidArgument("rod index " + std::to_string(i) + " out of range");
    return sys.rods()[i];
  }
};

py::array view_of(Engine& e, py::handle owner, int rod_idx, const std::string& name) {
  rod::Rod& r = e.rod_at(rod_idx);
  e.flush();
  const py::ssize_t d = sizeof(double);
  auto vec = [&](rod::Field3& m) {  // structure of arrays: plain C-ordered (3, N) view
    return py::array(py::dtype::of<double>(), {py::ssize_t(3), py::ssize_t(m.cols())},
                     {py::ssize_t(m.cols()) * d, d}, m.data(), owner);
  };
  auto dirs = [&](rod::Field9& m) {  // (9, N) field = C-ordered (3, 3, N)
    const py::ssize_t n = m.cols();
    return py::array(py::dtype::of<double>(), {py::ssize_t(3), py::ssize_t(3), n},
                     {3 * n * d, n * d, d}, m.data(), owner);
  };
  auto blocks = [&](std::vector<Mat3R>& b) {
    return py::array(py::dtype::of<double>(),
                     {py::ssize_t(3), py::ssize_t(3), py::ssize_t(b.size())}, {3 * d, d, 9 * d},
                     b.empty() ? nullptr : b[0].data(), owner);
  };
  auto scalar = [&](VecX& v) {
    return py::array(py::dtype::of<double>(), {py::ssize_t(v.size())}, {d}, v.data(), owner);
  };
  if (name == "position_collection") return vec(r.position);
  if (name == "velocity_collection") return vec(r.velocity);
  if (name == "acceleration_collection") return vec(r.acceleration);
  if (name == "omega_collection") return vec(r.omega);
  if (name == "alpha_collection") return vec(r.alpha);
  if (name == "tangents") return vec(r.tangents);
  if (name == "sigma") return vec(r.sigma);
  if (name == "kappa") return vec(r.kappa);
  if (name == "rest_sigma") return vec(r.rest_sigma);
  if (name == "rest_kappa") return vec(r.rest_kappa);
  if (name == "internal_stress") return vec(r.internal_stress);
  if (name == "internal_couple") return vec(r.internal_couple);
  if (name == "internal_forces") return vec(r.internal_forces);
  if (name == "internal_torques") return vec(r.internal_torques);
  if (name == "external_forces") {
    r.expose_external_forces();  // Python may write it from now on (Rod::external_forces_idle)
    return vec(r.external_forces);
  }
  if (name == "external_torques") return vec(r.external_torques);
  if (name == "director_collection") return dirs(r.director);
  if (name == "mass_second_moment_of_inertia") return blocks(r.mass_moi);
  if (name == "inv_mass_second_moment_of_inertia") return blocks(r.inv_mass_moi);
  if (name == "shear_matrix") return blocks(r.shear_matrix);
  if (name == "bend_matrix") return blocks(r.bend_matrix);
  if (name == "radius") return scalar(r.radius);
  if (name == "density") return scalar(r.density);
  if (name == "volume") return scalar(r.volume);
  if (name == "mass") return scalar(r.mass);
  if (name == "lengths") return scalar(r.lengths);
  if (name == "rest_lengths") return scalar(r.rest_lengths);
  if (name == "dilatation") return scalar(r.dilatation);
  if (name == "dilatation_rate") return scalar(r.dilatation_rate);
  if (name == "voronoi_dilatation") return scalar(r.voronoi_dilatation);
  if (name == "rest_voronoi_lengths") return scalar(r.rest_voronoi_lengths);
  throw InvalidArgument("view: unknown rod attribute '" + name + "'");
}

/// Raise InvalidArgument unless `body` indexes one of the engine's free rigid bodies; `arg` is
/// the argument's name in the error.
void check_body(const Engine& e, int body, const char* arg = "body") {
  const int n = static_cast<int>(e.sys.bodies().size());
  if (body < 0 || body >= n)
    throw InvalidArgument(std::string(arg) + ": index " + std::to_string(body) +
                          " out of range [0, " + std::to_string(n) +
                          "); pass the index add_rigid_body returned");
}

/// Add a rigid-body forcing after checking the body index (InvalidArgument if out of range).
void add_body_forcing(Engine& e, int body, rod::RigidBodyForcing f) {
  check_body(e, body);
  e.sys.add_interaction(std::make_unique<rod::RigidBodyForcing>(std::move(f)));
}

/// Zero-copy numpy view of a free body's array in PyElastica's (3, 1) / (3, 3, 1) layout.
py::array body_view_of(Engine& e, py::handle owner, int body, const std::string& name) {
  check_body(e, body);
  e.flush();
  rod::RigidBody& b = e.sys.bodies()[body];
  const py::ssize_t d = sizeof(double);
  auto vec = [&](Vec3& v) {
    return py::array(py::dtype::of<double>(), {py::ssize_t(3), py::ssize_t(1)}, {d, d}, v.data(),
                     owner);
  };
  auto mat = [&](Mat3R& m) {
    return py::array(py::dtype::of<double>(), {py::ssize_t(3), py::ssize_t(3), py::ssize_t(1)},
                     {3 * d, d, d}, m.data(), owner);
  };
  if (name == "position_collection") return vec(b.position);
  if (name == "velocity_collection") return vec(b.velocity);
  if (name == "acceleration_collection") return vec(b.acceleration);
  if (name == "omega_collection") return vec(b.omega);
  if (name == "alpha_collection") return vec(b.alpha);
  if (name == "external_forces") return vec(b.external_forces);
  if (name == "external_torques") return vec(b.external_torques);
  if (name == "director_collection") return mat(b.directors);
  if (name == "mass_second_moment_of_inertia") return mat(b.inertia);
  if (name == "inv_mass_second_moment_of_inertia") return mat(b.inv_inertia);
  throw InvalidArgument("body_view: unknown rigid body attribute '" + name + "'");
}

void bind_elastica(py::module_& root) {
  py::module_ m = root.def_submodule(
      "elastica", "Engine of softkoop.elastica (PyElastica 1.0.0 scripts on the C++ rod system).");

  py::class_<Engine>(m, "Engine",
                     "A RodSystem assembled from a PyElastica-style description. Use the "
                     "softkoop.elastica front end rather than this class directly.")
      .def(py::init<>())
      .def(
          "add_rod",
          [](Engine& e, const py::array& position, const py::array& directors,
             const py::array& radius, const py::array& density, double E, double G, double alpha_c,
             const py::array& rest_sigma, const py::array& rest_kappa,
             const py::array& shear_matrix, const py::array& bend_matrix, const std::string& name) {
            check_array(position, "position", {3, -1});
            const py::ssize_t n_nodes = position.shape(1);
            const py::ssize_t n = n_nodes - 1;
            if (n < 2) throw InvalidArgument(name + ": a rod needs at least 2 elements");
            rod::RodSpec s;
            s.positions = to_mat3x(position, "position", n_nodes);
            s.directors = to_blocks(directors, "directors", n);
            s.radius = as_vector(radius, "radius", n);
            s.density = as_vector(density, "density", n);
            s.youngs_modulus = E;
            s.shear_modulus = G;
            s.alpha_c = alpha_c;
            s.rest_sigma = to_mat3x(rest_sigma, "rest_sigma", n);
            s.rest_kappa = to_mat3x(rest_kappa, "rest_kappa", n - 1);
            s.shear_matrix = to_blocks(shear_matrix, "shear_matrix", n);
            s.bend_matrix = to_blocks(bend_matrix, "bend_matrix", n - 1);
            return e.sys.add_rod(s, name);
          },
          py::arg("position"), py::arg("directors"), py::arg("radius"), py::arg("density"),
          py::arg("youngs_modulus"), py::arg("shear_modulus"), py::arg("alpha_c"),
          py::arg("rest_sigma"), py::arg("rest_kappa"), py::arg("shear_matrix"),
          py::arg("bend_matrix"), py::arg("name"),
          "Add a rod from PyElastica-layout arrays ((3, n+1) positions, (3, 3, n) directors, "
          "...); returns its index.")
      .def(
          "add_gravity",
          [](Engine& e, int rod, const py::array& g) {
            e.sys.add_interaction(
                std::make_unique<rod::GravityForces>(rod, to_vec3(g, "acc_gravity")));
          },
          py::arg("rod"), py::arg("acc_gravity"), "GravityForces: F_i += m_i g (lab, [m/s²]).")
      .def(
          "add_uniform_forces",
          [](Engine& e, int rod, const py::array& f) {
            e.sys.add_interaction(std::make_unique<rod::UniformForces>(rod, to_vec3(f, "force")));
          },
          py::arg("rod"), py::arg("total_force"), "UniformForces with total force (lab, [N]).")
      .def(
          "add_uniform_torques",
          [](Engine& e, int rod, const py::array& t) {
            e.sys.add_interaction(std::make_unique<rod::UniformTorques>(rod, to_vec3(t, "torque")));
          },
          py::arg("rod"), py::arg("total_torque"), "UniformTorques with total torque (lab, [N·m]).")
      .def(
          "add_endpoint_forces",
          [](Engine& e, int rod, const py::array& fs, const py::array& fe, double ramp) {
            e.sys.add_interaction(std::make_unique<rod::EndpointForces>(
                rod, to_vec3(fs, "start_force"), to_vec3(fe, "end_force"), ramp));
          },
          py::arg("rod"), py::arg("start_force"), py::arg("end_force"), py::arg("ramp_up_time"),
          "EndpointForces (lab, [N]), ramped over ramp_up_time [s].")
      .def(
          "add_muscle_torques",
          [](Engine& e, int rod, const py::array& beta, const py::array& s, double period,
             double wave_number, double phase_shift, const py::array& direction, double ramp) {
            const py::ssize_t n = e.rod_at(rod).n_elems;
            e.sys.add_interaction(std::make_unique<rod::MuscleTorques>(
                rod, VecX(as_vector(beta, "my_spline", n)), VecX(as_vector(s, "s", n)), period,
                wave_number, phase_shift, to_vec3(direction, "direction"), ramp));
          },
          py::arg("rod"), py::arg("my_spline"), py::arg("s"), py::arg("period"),
          py::arg("wave_number"), py::arg("phase_shift"), py::arg("direction"),
          py::arg("ramp_up_time"),
          "PyElastica MuscleTorques; my_spline and s (n_elems,) as PyElastica precomputes them.")
      .def(
          "add_spline_muscle_torques",
          [](Engine& e, int rod, int n_points, double base_length, double scale, int component,
             double max_rate) {
            const int n = e.rod_at(rod).n_elems;
            return e.sys.add_interaction(std::make_unique<rod::SplineMuscleTorques>(
                rod, n_points, base_length, scale, component, max_rate, n));
          },
          py::arg("rod"), py::arg("n_control_points"), py::arg("base_length"),
          py::arg("torque_scale"), py::arg("component"), py::arg("max_rate"),
          "MuscleTorquesWithVaryingBetaSplines; returns the offset of its control points in the "
          "system input vector (see set_inputs).")
      .def(
          "add_hook_forcing",
          [](Engine& e, int rod, py::object fn, const std::string& name) {
            e.rod_at(rod);
            auto holder = std::make_shared<PyCallable>(std::move(fn));
            Engine* engine = &e;  // owned by its Python object, which outlives the run
            rod::HookForcing::Fn call = [holder, engine, rod](double time) {
              engine->sys.rods()[rod].update_radius();  // the forcing may read rod.radius
              py::gil_scoped_acquire gil;
              if (PyErr_CheckSignals() != 0) throw py::error_already_set();
              holder->get()(time);
            };
            e.sys.add_interaction(std::make_unique<rod::HookForcing>(rod, std::move(call), name));
          },
          py::arg("rod"), py::arg("fn"), py::arg("name"),
          "Python forcing `fn(time)` called at every dynamic stage (slow path).")
      .def(
          "add_rod_plane_contact",
          [](Engine& e, int rod, const py::array& origin, const py::array& normal, double k,
             double nu) {
            const rod::Plane plane{to_vec3(origin, "plane_origin"),
                                   to_vec3(normal, "plane_normal")};
            e.sys.add_interaction(
                std::make_unique<rod::RodPlaneContact>(rod, e.rod_at(rod).n_elems, plane, k, nu));
          },
          py::arg("rod"), py::arg("plane_origin"), py::arg("plane_normal"), py::arg("k"),
          py::arg("nu"),
          "RodPlaneContact: plane origin (3,) [m], unit normal (3,), k [N/m], nu [N·s/m].")
      .def(
          "add_rod_plane_contact_anisotropic",
          [](Engine& e, int rod, const py::array& origin, const py::array& normal, double k,
             double nu, double slip_velocity_tol, const py::array& static_mu,
             const py::array& kinetic_mu) {
            const rod::Plane plane{to_vec3(origin, "plane_origin"),
                                   to_vec3(normal, "plane_normal")};
            const rod::AnisotropicFriction mu{slip_velocity_tol,
                                              to_vec3(static_mu, "static_mu_array"),
                                              to_vec3(kinetic_mu, "kinetic_mu_array")};
            e.sys.add_interaction(std::make_unique<rod::RodPlaneContact>(rod, e.rod_at(rod).n_elems,
                                                                         plane, k, nu, mu));
          },
          py::arg("rod"), py::arg("plane_origin"), py::arg("plane_normal"), py::arg("k"),
          py::arg("nu"), py::arg("slip_velocity_tol"), py::arg("static_mu_array"),
          py::arg("kinetic_mu_array"),
          "RodPlaneContactWithAnisotropicFriction; mu arrays [forward, backward, sideways].")
      .def(
          "add_rod_rod_contact",
          [](Engine& e, int rod_one, int rod_two, double k, double nu) {
            e.rod_at(rod_one);
            e.rod_at(rod_two);
            e.sys.add_interaction(std::make_unique<rod::RodRodContact>(rod_one, rod_two, k, nu));
          },
          py::arg("rod_one"), py::arg("rod_two"), py::arg("k"), py::arg("nu"),
          "RodRodContact between two rods: k [N/m], nu [N·s/m].")
      .def(
          "add_rod_self_contact",
          [](Engine& e, int rod, double k, double nu) {
            e.rod_at(rod);
            e.sys.add_interaction(std::make_unique<rod::RodSelfContact>(rod, k, nu));
          },
          py::arg("rod"), py::arg("k"), py::arg("nu"),
          "RodSelfContact of one rod: k [N/m], nu [N·s/m].")
      .def(
          "add_rigid_body",
          [](Engine& e, const std::string& shape, const py::array& position,
             const py::array& velocity, const py::array& omega, const py::array& directors,
             double mass, const py::array& inertia, const py::array& inv_inertia, double radius,
             double length, const std::string& name) {
            rod::RigidBody b;
            if (shape == "Cylinder")
              b.shape = rod::RigidBody::Shape::Cylinder;
            else if (shape == "Sphere")
              b.shape = rod::RigidBody::Shape::Sphere;
            else
              throw InvalidArgument("shape: 'Cylinder' or 'Sphere', got '" + shape + "'");
            b.position = to_vec3(position, "rigid body position");
            b.velocity = to_vec3(velocity, "rigid body velocity");
            b.omega = to_vec3(omega, "rigid body omega");
            b.directors = Mat3R(as_matrix(directors, "rigid body directors", 3, 3));
            b.mass = mass;
            b.inertia = Mat3R(as_matrix(inertia, "mass_second_moment_of_inertia", 3, 3));
            b.inv_inertia =
                Mat3R(as_matrix(inv_inertia, "inv_mass_second_moment_of_inertia", 3, 3));
            b.radius = radius;
            b.length = length;
            return e.sys.add_body(b, name);
          },
          py::arg("shape"), py::arg("position"), py::arg("velocity"), py::arg("omega"),
          py::arg("directors"), py::arg("mass"), py::arg("inertia"), py::arg("inv_inertia"),
          py::arg("radius"), py::arg("length"), py::arg("name") = "",
          "Add a free rigid body ('Cylinder' | 'Sphere'): position, velocity (3,) [m, m/s, lab], "
          "omega (3,) [rad/s, body frame], directors (3, 3) (rows d1, d2, d3), mass [kg], "
          "inertia and its inverse (3, 3) [kg·m², body frame], radius and length [m]. Returns "
          "its body index.")
      .def(
          "add_rigid_body_gravity",
          [](Engine& e, int body, const py::array& g) {
            check_body(e, body);
            e.sys.add_interaction(
                std::make_unique<rod::RigidBodyGravity>(body, to_vec3(g, "acc_gravity")));
          },
          py::arg("body"), py::arg("acc_gravity"),
          "GravityForces on a free rigid body: acc_gravity (3,) [m/s²].")
      .def(
          "add_rigid_body_endpoint_forces",
          [](Engine& e, int body, const py::array& start, const py::array& end, double ramp) {
            add_body_forcing(
                e, body,
                rod::RigidBodyForcing::endpoint_forces(body, to_vec3(start, "start_force"),
                                                       to_vec3(end, "end_force"), ramp));
          },
          py::arg("body"), py::arg("start_force"), py::arg("end_force"), py::arg("ramp_up_time"),
          "EndpointForces on a free rigid body: start_force, end_force (3,) [N, lab], both on "
          "its one node, ramped over ramp_up_time [s].")
      .def(
          "add_rigid_body_uniform_forces",
          [](Engine& e, int body, const py::array& force) {
            add_body_forcing(e, body,
                             rod::RigidBodyForcing::uniform_forces(body, to_vec3(force, "force")));
          },
          py::arg("body"), py::arg("force"),
          "UniformForces on a free rigid body: force (3,) [N, lab] (PyElastica's end-node "
          "halves cancel it).")
      .def(
          "add_rigid_body_uniform_torques",
          [](Engine& e, int body, const py::array& torque) {
            add_body_forcing(
                e, body, rod::RigidBodyForcing::uniform_torques(body, to_vec3(torque, "torque")));
          },
          py::arg("body"), py::arg("torque"),
          "UniformTorques on a free rigid body: torque (3,) [N·m, lab].")
      .def(
          "add_rigid_body_endpoint_forces_sinusoidal",
          [](Engine& e, int body, double start_mag, double end_mag, double ramp,
             const py::array& normal, const py::array& roll) {
            add_body_forcing(e, body,
                             rod::RigidBodyForcing::endpoint_forces_sinusoidal(
                                 body, start_mag, end_mag, ramp, to_vec3(normal, "normal"),
                                 to_vec3(roll, "roll")));
          },
          py::arg("body"), py::arg("start_force_mag"), py::arg("end_force_mag"),
          py::arg("ramp_up_time"), py::arg("normal"), py::arg("roll"),
          "EndpointForcesSinusoidal on a free rigid body: magnitudes [N], ramp_up_time [s], "
          "normal and roll (3,) as PyElastica's.")
      .def(
          "add_cylinder_plane_contact",
          [](Engine& e, int body, const py::array& origin, const py::array& normal, double k,
             double nu) {
            check_body(e, body);
            e.sys.add_interaction(std::make_unique<rod::CylinderPlaneContact>(
                body, to_vec3(origin, "plane origin"), to_vec3(normal, "plane normal"), k, nu));
          },
          py::arg("body"), py::arg("origin"), py::arg("normal"), py::arg("k"), py::arg("nu"),
          "CylinderPlaneContact of a free cylinder with a plane: origin (3,) [m], unit normal "
          "(3,), k [N/m], nu [N·s/m].")
      .def(
          "body_view",
          [](py::object self, int body, const std::string& name) {
            return body_view_of(self.cast<Engine&>(), self, body, name);
          },
          py::arg("body"), py::arg("name"),
          "Zero-copy numpy view of a free rigid body's array ((3, 1) or (3, 3, 1)).")
      .def(
          "add_rod_rigid_body_contact",
          [](Engine& e, int rod, const std::string& shape, const py::array& center,
             const py::array& directors, double radius, double length, double k, double nu,
             double velocity_damping, double friction, int free_body) {
            e.rod_at(rod);
            if (free_body >= 0) check_body(e, free_body, "free_body");
            rod::StaticBody b;
            if (shape == "Cylinder")
              b.shape = rod::StaticBody::Shape::Cylinder;
            else if (shape == "Sphere")
              b.shape = rod::StaticBody::Shape::Sphere;
            else
              throw InvalidArgument("shape: 'Cylinder' or 'Sphere', got '" + shape + "'");
            b.center = to_vec3(center, "rigid body position");
            b.directors = Mat3R(as_matrix(directors, "rigid body directors", 3, 3));
            b.radius = radius;
            b.length = length;
            e.sys.add_interaction(std::make_unique<rod::RodRigidBodyContact>(
                rod, b, k, nu, velocity_damping, friction, free_body));
          },
          py::arg("rod"), py::arg("shape"), py::arg("center"), py::arg("directors"),
          py::arg("radius"), py::arg("length"), py::arg("k"), py::arg("nu"),
          py::arg("velocity_damping_coefficient"), py::arg("friction_coefficient"),
          py::arg("free_body") = -1,
          "RodCylinderContact / RodSphereContact with a static body: shape 'Cylinder' | "
          "'Sphere', centre (3,) [m], directors (3, 3) (rows d1, d2, d3), radius and length [m], "
          "k [N/m], nu [N·s/m]; free_body >= 0: the free rigid body of that index "
          "(add_rigid_body), "
          "which then receives the reaction.")
      .def(
          "add_one_end_fixed",
          [](Engine& e, int rod, const py::array& x0, const py::array& Q0) {
            e.rod_at(rod);
            check_array(Q0, "fixed_directors", {3, 3});
            Mat3R Q = Mat3R(as_matrix(Q0, "fixed_directors", 3, 3));
            e.sys.add_constraint(
                rod, std::make_unique<rod::OneEndFixedBC>(to_vec3(x0, "fixed_position"), Q));
          },
          py::arg("rod"), py::arg("fixed_position"), py::arg("fixed_directors"),
          "OneEndFixedBC: node 0 / element 0 held at the given position (3,) and directors (3, 3).")
      .def(
          "add_general_constraint",
          [](Engine& e, int rod, std::vector<int> nodes, std::vector<int> elems,
             std::array<bool, 3> tsel, std::array<bool, 3> rsel, bool restore_directors) {
            const rod::Rod& r = e.rod_at(rod);
            for (int& i : nodes) {
              if (i < 0) i += r.n_nodes();
              if (i < 0 || i >= r.n_nodes())
                throw InvalidArgument("constrained_position_idx: node index out of range");
            }
            for (int& i : elems) {
              if (i < 0) i += r.n_elems;
              if (i < 0 || i >= r.n_elems)
                throw InvalidArgument("constrained_director_idx: element index out of range");
            }
            e.sys.add_constraint(rod, std::make_unique<rod::GeneralConstraint>(
                                          r, nodes, elems, tsel, rsel, restore_directors));
          },
          py::arg("rod"), py::arg("nodes"), py::arg("elements"), py::arg("translational_selector"),
          py::arg("rotational_selector"), py::arg("restore_directors"),
          "GeneralConstraint (restore_directors=False) or FixedConstraint (all True).")
      .def(
          "add_analytical_damper",
          [](Engine& e, int rod, const std::string& protocol, double g1, double g2, double dt) {
            rod::DampingProtocol p;
            if (protocol == "damping_constant")
              p = rod::DampingProtocol::DampingConstant;
            else if (protocol == "uniform")
              p = rod::DampingProtocol::Uniform;
            else if (protocol == "physical")
              p = rod::DampingProtocol::Physical;
            else
              throw InvalidArgument("protocol: unknown damping protocol '" + protocol + "'");
            e.sys.add_damper(
                rod, std::make_unique<rod::AnalyticalLinearDamper>(e.rod_at(rod), p, g1, g2, dt));
          },
          py::arg("rod"), py::arg("protocol"), py::arg("constant"), py::arg("rotational_constant"),
          py::arg("time_step"),
          "AnalyticalLinearDamper; protocol 'damping_constant' | 'uniform' | 'physical'.")
      .def(
          "add_endpoint_forces_sinusoidal",
          [](Engine& e, int rod, double fs, double fe, double ramp, const py::array& normal,
             const py::array& roll) {
            e.rod_at(rod);
            e.sys.add_interaction(std::make_unique<rod::EndpointForcesSinusoidal>(
                rod, fs, fe, ramp, to_vec3(normal, "normal_direction"),
                to_vec3(roll, "roll_direction")));
          },
          py::arg("rod"), py::arg("start_force_mag"), py::arg("end_force_mag"),
          py::arg("ramp_up_time"), py::arg("normal_direction"), py::arg("roll_direction"),
          "EndpointForcesSinusoidal: magnitudes [N], ramp_up_time [s], normal and roll "
          "directions (3,) (roll = normal x tangent).")
      .def(
          "add_slender_body_theory",
          [](Engine& e, int rod, double mu) {
            e.rod_at(rod);
            e.sys.add_interaction(std::make_unique<rod::SlenderBodyTheory>(rod, mu));
          },
          py::arg("rod"), py::arg("dynamic_viscosity"),
          "SlenderBodyTheory drag with dynamic viscosity [Pa s].")
      .def(
          "add_helical_buckling_bc",
          [](Engine& e, int rod, double twisting_time, const py::array& x_start,
             const py::array& x_end, const py::array& Q_start, const py::array& Q_end,
             const py::array& shrink, const py::array& omega) {
            e.rod_at(rod);
            e.sys.add_constraint(rod,
                                 std::make_unique<rod::HelicalBucklingBC>(
                                     twisting_time, to_vec3(x_start, "final_start_position"),
                                     to_vec3(x_end, "final_end_position"),
                                     Mat3R(as_matrix(Q_start, "final_start_directors", 3, 3)),
                                     Mat3R(as_matrix(Q_end, "final_end_directors", 3, 3)),
                                     to_vec3(shrink, "shrink_vel"), to_vec3(omega, "ang_vel")));
          },
          py::arg("rod"), py::arg("twisting_time"), py::arg("final_start_position"),
          py::arg("final_end_position"), py::arg("final_start_directors"),
          py::arg("final_end_directors"), py::arg("shrink_vel"), py::arg("ang_vel"),
          "HelicalBucklingBC from the end data PyElastica derives ((3,) vectors, (3, 3) "
          "directors).")
      .def(
          "add_laplace_filter",
          [](Engine& e, int rod, int order) {
            e.sys.add_damper(rod,
                             std::make_unique<rod::LaplaceDissipationFilter>(e.rod_at(rod), order));
          },
          py::arg("rod"), py::arg("filter_order"), "LaplaceDissipationFilter of the given order.")
      .def(
          "add_ring_boundary",
          [](Engine& e, int rod) {
            auto sync = std::make_unique<rod::RingPeriodicBoundary>(e.rod_at(rod));
            const rod::RingPeriodicBoundary* p = sync.get();
            e.sys.add_constraint(rod, std::move(sync));
            e.sys.add_damper(rod, std::make_unique<rod::RingGhostRates>(p));
          },
          py::arg("rod"),
          "Ghost synchronisation of a ring rod stored padded (n + 2 elements); call after every "
          "other constraint and damper of the system is added.")
      .def(
          "constrain_after_restart",
          [](Engine& e, double time) {
            e.flush();
            rod::constrain_after_restart(e.sys, time);
          },
          py::arg("time"),
          "Constraints' values then rates at time [s], then every damper once (load_state).")
      .def(
          "add_joint",
          [](Engine& e, const std::string& kind, int rod1, int idx1, int rod2, int idx2, double k,
             double nu, double kt, double nut, const py::array& vec_or_matrix) {
            auto a = rod::resolve_joint_end(e.sys.rods(), rod1, idx1, kind + " first_connect_idx");
            auto b = rod::resolve_joint_end(e.sys.rods(), rod2, idx2, kind + " second_connect_idx");
            if (kind == "FreeJoint") {
              e.sys.add_interaction(std::make_unique<rod::FreeJoint>(a, b, k, nu));
            } else if (kind == "HingeJoint") {
              e.sys.add_interaction(std::make_unique<rod::HingeJoint>(
                  a, b, k, nu, kt, to_vec3(vec_or_matrix, "normal_direction")));
            } else if (kind == "FixedJoint") {
              Mat3R R = Mat3R(as_matrix(vec_or_matrix, "rest_rotation_matrix", 3, 3));
              e.sys.add_interaction(std::make_unique<rod::FixedJoint>(a, b, k, nu, kt, nut, R));
            } else {
              throw InvalidArgument("joint kind: unknown joint '" + kind + "'");
            }
          },
          py::arg("kind"), py::arg("rod1"), py::arg("index1"), py::arg("rod2"), py::arg("index2"),
          py::arg("k"), py::arg("nu"), py::arg("kt"), py::arg("nut"), py::arg("vector_or_matrix"),
          "FreeJoint | HingeJoint (normal_direction (3,)) | FixedJoint (rest rotation (3, 3)).")
      .def(
          "finalize", [](Engine& e) { e.sys.finalize(); },
          "Apply the constraints once (values, then rates) and freeze the configuration.")
      .def_property_readonly("n_inputs", [](const Engine& e) { return e.sys.n_inputs(); })
      .def(
          "set_inputs",
          [](Engine& e, const py::array& u) {
            e.flush();
            auto v = VecX(as_vector(u, "inputs", e.sys.n_inputs()));
            e.sys.set_inputs(v.data());
          },
          py::arg("u"), "Control points of all spline muscle forcings (n_inputs,).")
      .def_property(
          "time",
          [](Engine& e) {
            e.flush();
            return e.sys.time();
          },
          [](Engine& e, double t) {
            e.flush();
            e.sys.set_time(t);
          })
      .def_property(
          "step_count",
          [](Engine& e) {
            e.flush();
            return e.sys.step_count();
          },
          [](Engine& e, long s) {
            e.flush();
            e.sys.set_step_count(s);
          })
      .def_property_readonly("n_rods", [](const Engine& e) { return e.sys.n_rods(); })
      .def(
          "stable_dt", [](const Engine& e) { return e.sys.stable_dt(); },
          "Estimate of the largest stable dt [s] (docs/theory/rod.md §9).")
      .def(
          "check_time_step", [](const Engine& e, double dt) { e.sys.check_time_step(dt); },
          py::arg("dt"), "ValueError if a damper was built for another time step.")
      .def(
          "advance",
          [](Engine& e, long n_steps, double dt, bool pefrl) {
            e.flush();
            const auto st =
                pefrl ? rod::FrontendStepper::PEFRL : rod::FrontendStepper::PositionVerlet;
            // Runs of kSignalEvery steps with a Ctrl-C check between them (signals reach only
            // the main thread, under the GIL). The state after the runs is bit-identical to one
            // long run: n steps equal n single steps (RodSystem::steps), and kSignalEvery is a
            // multiple of advance's finiteness check interval, so the checks fall on the same steps.
            constexpr long kSignalEvery = 20000;
            if (n_steps <= kSignalEvery)
              return without_gil([&] { return rod::advance(e.sys, n_steps, dt, st); });
            double t = e.sys.time();
            for (long left = n_steps; left > 0; left -= kSignalEvery) {
              const long n = std::min(left, kSignalEvery);
              t = without_gil([&] { return rod::advance(e.sys, n, dt, st); });
              if (PyErr_CheckSignals() != 0) throw py::error_already_set();
            }
            return t;
          },
          py::arg("n_steps"), py::arg("dt"), py::arg("pefrl") = false,
          "Run n_steps steps in C++ with the GIL released; returns the time. Call "
          "refresh_constants first if the rods' constant arrays may have been written, and "
          "update_radius after it if the radius is read.")
      .def(
          "step",
          [](Engine& e, double time, double dt, bool pefrl, bool update_radius) {
            // PyElastica's `stepper.step(sim, time, dt)` in one call: a script's own Python loop
            // calls it once per step, so the time assignment, the step, the radius and the
            // callbacks' step index round(time / dt) (ties to even, as Python's round) share one
            // crossing.
            if (!(dt > 0.0 && std::isfinite(dt)))
              throw InvalidArgument("dt: must be a finite number > 0, got " + std::to_string(dt));
            if (!std::isfinite(time))
              throw InvalidArgument("time: must be finite, got " + std::to_string(time));
            // Held back while nothing can see the state (see Engine::held); the queue is cut
            // every kMaxHeld steps so that a divergence is reported within that many steps.
            constexpr long kMaxHeld = 1000;
            if (e.run_at_once > 0) {
              --e.run_at_once;
            } else if (e.holding && !pefrl && e.sys.bodies().empty() && e.unshared()) {
              if (!e.held.continues(time, dt) || e.held.size() >= kMaxHeld) e.flush();
              e.radius_after_held = update_radius;
              const double t = e.held.push(time, dt);
              return py::make_tuple(t, static_cast<long long>(std::nearbyint(t / dt)), true);
            }
            e.flush();
            const auto st =
                pefrl ? rod::FrontendStepper::PEFRL : rod::FrontendStepper::PositionVerlet;
            const double t = without_gil([&] {
              e.sys.set_time(time);
              return rod::advance(e.sys, 1, dt, st);
            });
            if (update_radius) e.update_radii();
            return py::make_tuple(t, static_cast<long long>(std::nearbyint(t / dt)), false);
          },
          py::arg("time"), py::arg("dt"), py::arg("pefrl") = false,
          py::arg("update_radius") = false,
          "One step of size dt [s] from time [s], then the radius if update_radius; returns "
          "(new time [s], round(new time / dt), held). held: the step is queued and runs, "
          "bit-identically, when a method of the engine next reads or writes the state (see "
          "hold_steps_while_unshared; flush runs it explicitly). The refresh_constants rule of "
          "advance applies.")
      .def(
          "hold_steps_while_unshared",
          [](Engine& e, const py::list& views) {
            for (py::handle v : views)  // the list's own reference is not a user's
              e.shared.emplace_back(py::weakref(v), Py_REFCNT(v.ptr()) - 1);
            e.holding = true;
          },
          py::arg("views"),
          "Let `step` hold PositionVerlet steps back (no free rigid bodies, no Python forcing) "
          "while each array in views (distinct objects, each passed once) has no reference "
          "beyond those it has now. The caller makes every Python read or write of the state "
          "call flush first; a reference Python code keeps to an array (or a view of it) stops "
          "the holding.")
      .def("flush", &Engine::flush, "Run the held steps (see step).")
      .def_property_readonly(
          "held_steps", [](const Engine& e) { return e.held.size(); },
          "Number of steps held back (see step); reading it runs none.")
      .def(
          "update_radius",
          [](Engine& e) {
            e.flush();
            e.update_radii();
          },
          "radius = sqrt(volume / lengths / π) of every rod, from the current lengths (what "
          "PyElastica recomputes in every internal-force evaluation).")
      .def(
          "refresh_constants", [](Engine& e) { e.refresh_all(); },
          "Re-derive the engine's caches from the rods' constant arrays (mass, inertia, "
          "shear/bend matrices, rest lengths) where they changed since the last call.")
      .def(
          "recompute_geometry",
          [](Engine& e) {
            e.flush();
            e.refresh_all();
            for (rod::Rod& r : e.sys.rods()) r.compute_geometry_and_strains();
            e.update_radii();
          },
          "Lengths, tangents, dilatations, strains and radius from the current positions and "
          "directors (PyElastica evaluates them when finalize builds its memory block).")
      .def(
          "view",
          [](py::object self, int rod, const std::string& name) {
            return view_of(self.cast<Engine&>(), self, rod, name);
          },
          py::arg("rod"), py::arg("name"),
          "Zero-copy numpy view of a rod attribute in PyElastica layout.");
}

SOFTKOOP_BINDINGS(15, bind_elastica);

}  // namespace
}  // namespace softkoop::bindings
