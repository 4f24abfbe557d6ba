#pragma once
// A system of Cosserat rods stepped together: rods, their forcings, constraints and dampers
// (attached by rod index, run in registration order), and joints between rods. The stepper is
// PyElastica 1.0.0's PositionVerlet (docs/theory/rod.md §5), bit-for-bit deterministic.
//
// Life cycle: add rods, then interactions/constraints/dampers, then finalize() (applies the
// constraints once, values then rates, as PyElastica's finalize does); then step(). Copying a
// system deep-copies everything (used for batch simulation and state snapshots). Nothing in
// step() allocates.

#include <array>
#include <memory>
#include <string>
#include <utility>
#include <vector>

#include "softkoop/rod/damper.hpp"
#include "softkoop/rod/interaction.hpp"
#include "softkoop/rod/rod.hpp"

namespace softkoop::rod {

class RodSystem {
 public:
  RodSystem() = default;
  RodSystem(const RodSystem& other);
  RodSystem& operator=(const RodSystem& other);
  RodSystem(RodSystem&&) = default;
  RodSystem& operator=(RodSystem&&) = default;

  /// Add a rod (validated); returns its index.
  int add_rod(const RodSpec& spec, const std::string& name = "");
  /// Add a free rigid body (validated); returns its index. The steppers drift and kick it with
  /// the rods; interactions reach it through Interaction::apply_with_bodies.
  int add_body(const RigidBody& body, const std::string& name = "");
  std::vector<RigidBody>& bodies() { return bodies_; }
  const std::vector<RigidBody>& bodies() const { return bodies_; }
  /// Add a forcing or joint; returns the offset of its inputs in the system's input vector.
  int add_interaction(std::unique_ptr<Interaction> obj);
  void add_constraint(int rod, std::unique_ptr<Constraint> bc);
  void add_damper(int rod, std::unique_ptr<Damper> damper);
  /// Enable the legacy per-length internal damping (§4.2) on a rod (ν per element [kg/(m·s)]).
  void set_legacy_damping(int rod, const VecX& nu_force, const VecX& nu_torque);

  /// Apply the constraints once (values, then rates) and freeze the configuration.
  void finalize();
  bool finalized() const { return finalized_; }

  /// One PositionVerlet step of size dt [s] (§5). Advances time() by dt.
  /// `workspace` = false: the step may leave the rods' diagnostic workspace arrays (tangents,
  /// σ, κ, n, m_c, ė, Voronoi dilatation, a, α; RodKernelView::workspace; and F_int, τ_int for a
  /// lone rod whose kick is undamped or folds its damper, RodKernelView::stencils_deferred)
  /// unwritten, for a loop whose next step overwrites them before anyone can read them. The
  /// state and every other array are bit-identical either way. Ignored (always written) when an
  /// interaction reads the workspace (Interaction::reads_workspace, e.g. a front-end Python
  /// forcing).
  void step(double dt, bool workspace = true);
  /// false: every forcing runs as its own pass through F_ext (no GravityForces formed inside
  /// the kick, and an undamped lone rod stores F_int and τ_int before its kick; a lone rod
  /// whose kick folds its damper still defers its stencils, as it does without this switch);
  /// true (the default): a rod's lone GravityForces is formed inside the kick and an undamped
  /// lone rod's stencils are deferred to the kick. The results are bit-identical either way;
  /// the switch is there to test that.
  void set_fused_passes(bool on) { fused_passes_ = on; }
  bool fused_passes() const { return fused_passes_; }
  /// True if finalize() found rod `rod`'s GravityForces foldable into its kick (while
  /// fused_passes(), the kick adds m·g itself: to F_ext as it reads it once Python holds a view
  /// of F_ext, in place of F_ext otherwise).
  bool kick_forms_gravity(int rod) const {
    return rod >= 0 && rod < static_cast<int>(gravity_folded_.size()) && gravity_folded_[rod];
  }
  /// One PEFRL step (§5). Dampers run at every dynamic stage (PyElastica semantics).
  void step_pefrl(double dt, bool workspace = true);
  /// n PositionVerlet steps, bit-identical to n calls of step(dt, i == n − 1) each followed by
  /// check_finite_after_step() every `check_every` steps and after the last. Between steps the
  /// drift that ends one and the drift that starts the next rotate the directors in one pass
  /// (Rod::begin_drift_pair), when every constraint only overwrites directors
  /// (Constraint::overwrites_directors_only). After a SimulationDiverged the directors may hold
  /// the next step's first drift (the positions and rates are those of the failing step).
  void steps(double dt, long n, long check_every = 1);
  /// n PEFRL steps with the same contract: the diagnostic workspace written on the last step
  /// only, check_finite_after_step() every `check_every` steps and after the last.
  void steps_pefrl(double dt, long n, long check_every = 1);

  /// Control inputs (size n_inputs()), distributed to the actuated forcings in order.
  int n_inputs() const { return n_inputs_; }
  void set_inputs(const double* u);
  /// Restore caches of actuated forcings (spline state) to their initial state.
  void reset_actuators();

  /// Throw SimulationDiverged naming the first rod (and its joints) with non-finite state.
  void check_finite() const;
  /// check_finite() for the state step()/step_pefrl() just left, with nothing changed since:
  /// a rod whose last drift's running sum of x, v, ω was finite is finite (its constraints
  /// only write their stored finite values afterwards), so only the others are tested, exactly
  /// as check_finite() does. Same outcome, without another pass over the state.
  void check_finite_after_step() const;
  /// Throw InvalidArgument if a damper was built for another time step than dt.
  void check_time_step(double dt) const;
  /// §9 estimate of the largest stable dt, including joint stiffness (§7.1).
  double stable_dt() const;

  double time() const { return time_; }
  void set_time(double t) { time_ = t; }
  long step_count() const { return steps_; }
  void set_step_count(long s) { steps_ = s; }

  std::vector<Rod>& rods() { return rods_; }
  const std::vector<Rod>& rods() const { return rods_; }
  int n_rods() const { return static_cast<int>(rods_.size()); }
  const std::string& rod_name(int i) const { return names_[i]; }
  int total_nodes() const;
  int total_elems() const;
  const std::vector<std::unique_ptr<Interaction>>& interactions() const { return interactions_; }
  /// (rod, constraint) and (rod, damper) pairs in registration order (the implicit stepper
  /// applies them itself).
  const std::vector<std::pair<int, std::unique_ptr<Constraint>>>& constraints() const {
    return constraints_;
  }
  const std::vector<std::pair<int, std::unique_ptr<Damper>>>& dampers() const { return dampers_; }

 private:
  // steps() / steps_pefrl() without the fused drifts: n single steps and their checks.
  void plain_steps(double dt, long n, long check_every, bool pefrl);
  void require_open(const char* what) const;
  void constrain_values();
  void constrain_rates_and_dampen();
  void kinematic(double prefac);
  /// The step's last drift: kinematic() that records which rods are certainly finite.
  void last_kinematic(double prefac);
  [[noreturn]] void throw_diverged(int rod) const;
  void check_bodies_finite() const;
  /// consume_external: zero each rod's F_ext, C_ext after its kick (PositionVerlet).
  /// workspace: see step().
  void dynamic(double dt, bool consume_external, bool workspace);
  /// finalize(): which rods' GravityForces their kick forms (gravity_fold_).
  void fold_gravity();

  std::vector<Rod> rods_;
  std::vector<RigidBody> bodies_;  // free rigid bodies (none in a rods-only system)
  std::vector<std::string> body_names_;
  std::vector<std::string> names_;
  std::vector<std::unique_ptr<Interaction>> interactions_;
  std::vector<int> input_offsets_;
  std::vector<std::pair<int, std::unique_ptr<Constraint>>> constraints_;
  std::vector<std::pair<int, std::unique_ptr<Damper>>> dampers_;
  std::vector<double>
      soa_shared_;  // SoA scratch shared by all rods (Rod::compute_internal_forces_and_torques)
  // Per rod: index in dampers_ of the damper folded into the kick (-1: none; set by finalize()
  // when it is the rod's only damper and all its constraints commute with the scaling), and
  // whether the last kick applied it (the scalar path does not; the damper then runs as usual).
  std::vector<int> kick_damper_;
  std::vector<char> kick_damped_;
  // Per rod: the g of a GravityForces folded into the kick (set by finalize() when it is the
  // only interaction adding forces to the rod, Rod::update_dynamics `gravity`), and whether
  // there is one; per interaction: the rod whose kick it is folded into (-1: none). The fold
  // runs on PositionVerlet kicks (F_ext consumed); with F_ext exposed the kick reads it and adds
  // m·g.
  std::vector<std::array<double, 3>> gravity_fold_;
  std::vector<char> gravity_folded_;
  std::vector<int> interaction_fold_rod_;
  bool fused_passes_ = true;
  int n_inputs_ = 0;
  double time_ = 0.0;
  long steps_ = 0;
  bool finalized_ = false;
  bool workspace_always_ = false;   // an interaction reads the workspace (set by finalize())
  std::vector<char> drift_finite_;  // per rod, from last_kinematic(); valid right after a step
  long drift_step_ = -1;            // steps_ after the step that set drift_finite_
  // steps(): whether the drift pair can be fused (Constraint::overwrites_directors_only).
  bool drift_pairs_ = false;
};

}  // namespace softkoop::rod
