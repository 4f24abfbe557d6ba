// RodSystem: registration, PositionVerlet / PEFRL stepping (docs/theory/rod.md §5), stability
// estimate (§9).
#include "softkoop/rod/system.hpp"

#include <algorithm>
#include <cmath>
#include <sstream>

#include "softkoop/common/checks.hpp"
#include "softkoop/common/errors.hpp"
#include "softkoop/rod/forcing.hpp"
#include "softkoop/rod/joint.hpp"

namespace softkoop::rod {

RodSystem::RodSystem(const RodSystem& o)
    : rods_(o.rods_), bodies_(o.bodies_), body_names_(o.body_names_), names_(o.names_), input_offsets_(o.input_offsets_),
      soa_shared_(o.soa_shared_), kick_damper_(o.kick_damper_), kick_damped_(o.kick_damped_),
      gravity_fold_(o.gravity_fold_), gravity_folded_(o.gravity_folded_),
      interaction_fold_rod_(o.interaction_fold_rod_), fused_passes_(o.fused_passes_),
      n_inputs_(o.n_inputs_), time_(o.time_), steps_(o.steps_), finalized_(o.finalized_),
      workspace_always_(o.workspace_always_), drift_finite_(o.drift_finite_),
      drift_step_(o.drift_step_), drift_pairs_(o.drift_pairs_) {
  interactions_.reserve(o.interactions_.size());
  for (const auto& p : o.interactions_) interactions_.push_back(p->clone());
  for (const auto& c : o.constraints_) constraints_.emplace_back(c.first, c.second->clone());
  for (const auto& d : o.dampers_) dampers_.emplace_back(d.first, d.second->clone());
}

RodSystem& RodSystem::operator=(const RodSystem& o) {
  if (this != &o) {
    RodSystem tmp(o);
    *this = std::move(tmp);
  }
  return *this;
}

void RodSystem::require_open(const char* what) const {
  require(!finalized_,
          std::string(what) + ": the system is finalized; add everything before finalize()");
}

int RodSystem::add_rod(const RodSpec& spec, const std::string& name) {
  require_open("add_rod");
  const std::string nm = name.empty() ? "rod " + std::to_string(rods_.size()) : name;
  validate_spec(spec, nm);
  rods_.emplace_back(spec);
  names_.push_back(nm);
  return static_cast<int>(rods_.size()) - 1;
}

int RodSystem::add_body(const RigidBody& body, const std::string& name) {
  require_open("add_body");
  const std::string label = name.empty() ? "rigid body " + std::to_string(bodies_.size()) : name;
  body.validate(label);
  bodies_.push_back(body);
  body_names_.push_back(label);
  return static_cast<int>(bodies_.size()) - 1;
}

int RodSystem::add_interaction(std::unique_ptr<Interaction> obj) {
  require_open("add_interaction");
  for (int r : obj->rods())
    require(r >= 0 && r < n_rods(),
            obj->name() + ": rod index " + std::to_string(r) + " out of range");
  const int offset = n_inputs_;
  input_offsets_.push_back(offset);
  n_inputs_ += obj->n_inputs();
  interactions_.push_back(std::move(obj));
  return offset;
}

void RodSystem::add_constraint(int rod, std::unique_ptr<Constraint> bc) {
  require_open("add_constraint");
  require(rod >= 0 && rod < n_rods(),
          "constraint: rod index " + std::to_string(rod) + " out of range");
  constraints_.emplace_back(rod, std::move(bc));
}

void RodSystem::add_damper(int rod, std::unique_ptr<Damper> damper) {
  require_open("add_damper");
  require(rod >= 0 && rod < n_rods(), "damper: rod index " + std::to_string(rod) + " out of range");
  dampers_.emplace_back(rod, std::move(damper));
}

void RodSystem::set_legacy_damping(int rod, const VecX& nu_force, const VecX& nu_torque) {
  require_open("set_legacy_damping");
  require(rod >= 0 && rod < n_rods(), "legacy damping: rod index out of range");
  Rod& r = rods_[rod];
  require(nu_force.size() == r.n_elems && nu_torque.size() == r.n_elems,
          "nu: expected one dissipation constant per element");
  require(nu_force.allFinite() && nu_torque.allFinite() && nu_force.minCoeff() >= 0 &&
              nu_torque.minCoeff() >= 0,
          "nu: dissipation constants must be finite and >= 0");
  r.legacy_nu_force = nu_force;
  r.legacy_nu_torque = nu_torque;
}

void RodSystem::finalize() {
  if (finalized_) return;
  require(!rods_.empty(), "finalize: the system has no rods");
  size_t soa = 0;
  for (const Rod& r : rods_) soa = std::max(soa, r.soa_scratch.size());
  soa_shared_.assign(soa, 1.0);
  // Fold a rod's damper into its kick where that is bit-identical to running it after the
  // rate constraints: the rod's only damper, a protocol with per-entry factors, and
  // constraints that commute with the scaling (Constraint::rates_commute_with_scaling).
  kick_damper_.assign(rods_.size(), -1);
  kick_damped_.assign(rods_.size(), 0);
  std::vector<int> n_dampers(rods_.size(), 0);
  std::vector<char> commuting(rods_.size(), 1);
  for (const auto& d : dampers_) ++n_dampers[d.first];
  for (const auto& c : constraints_)
    if (!c.second->rates_commute_with_scaling()) commuting[c.first] = 0;
  for (size_t i = 0; i < dampers_.size(); ++i) {
    const int r = dampers_[i].first;
    const auto* a = dynamic_cast<const AnalyticalLinearDamper*>(dampers_[i].second.get());
    kernels::KickDamping probe;
    if (a && n_dampers[r] == 1 && commuting[r] && a->kick_damping(probe))
      kick_damper_[r] = static_cast<int>(i);
  }
  drift_finite_.assign(rods_.size(), 0);
  drift_pairs_ = true;
  for (const auto& c : constraints_)
    drift_pairs_ = drift_pairs_ && c.second->overwrites_directors_only();
  workspace_always_ = false;
  for (const auto& p : interactions_) workspace_always_ = workspace_always_ || p->reads_workspace();
  // Rod::external_forces_idle: F_ext is zero now and nothing will add to it.
  for (Rod& r : rods_)
    r.external_forces_idle = !r.external_forces_exposed() && r.external_forces.isZero(0.0);
  for (const auto& p : interactions_)
    if (p->writes_forces())
      for (int i : p->rods()) rods_[i].external_forces_idle = false;
  fold_gravity();
  constrain_values();
  // PyElastica's finalize applies the boundary conditions only (no dampers).
  for (auto& c : constraints_) c.second->constrain_rates(rods_[c.first], time_);
  finalized_ = true;
}

void RodSystem::fold_gravity() {
  // A rod's GravityForces can be formed inside its kick when it is the only interaction adding
  // forces to the rod: F_ext is then exactly (F_ext + m·g) at the kick, in whatever order the
  // interactions run, and if F_ext is zero at finalize and never exposed it stays zero (the
  // kick forms 0 + m·g). Not when an interaction may read the workspace (a front-end hook could
  // look at F_ext in between).
  const size_t n = rods_.size();
  gravity_fold_.assign(n, {0.0, 0.0, 0.0});
  gravity_folded_.assign(n, 0);
  interaction_fold_rod_.assign(interactions_.size(), -1);
  if (workspace_always_) return;
  std::vector<int> writers(n, 0), gravity_of(n, -1);
  for (size_t i = 0; i < interactions_.size(); ++i) {
    const Interaction& p = *interactions_[i];
    if (!p.writes_forces()) continue;
    for (int r : p.rods()) ++writers[r];
    if (const auto* g = dynamic_cast<const GravityForces*>(&p)) gravity_of[g->rod()] = int(i);
  }
  for (size_t r = 0; r < n; ++r) {
    const int i = gravity_of[r];
    rods_[r].external_forces_gravity_only = false;
    if (i < 0 || writers[r] != 1) continue;
    rods_[r].external_forces_gravity_only =
        !rods_[r].external_forces_exposed() && rods_[r].external_forces.isZero(0.0);
    const Vec3& g = static_cast<const GravityForces&>(*interactions_[i]).gravity();
    gravity_fold_[r] = {g[0], g[1], g[2]};
    gravity_folded_[r] = 1;
    interaction_fold_rod_[i] = static_cast<int>(r);
  }
}

void RodSystem::set_inputs(const double* u) {
  for (size_t i = 0; i < interactions_.size(); ++i)
    if (interactions_[i]->n_inputs() > 0) interactions_[i]->set_inputs(u + input_offsets_[i]);
}

void RodSystem::reset_actuators() {
  for (auto& p : interactions_) p->reset();
}

void RodSystem::constrain_values() {
  for (auto& c : constraints_) c.second->constrain_values(rods_[c.first], time_);
}

void RodSystem::constrain_rates_and_dampen() {
  for (auto& c : constraints_) c.second->constrain_rates(rods_[c.first], time_);
  for (size_t i = 0; i < dampers_.size(); ++i) {
    const int r = dampers_[i].first;
    if (kick_damped_[r] && kick_damper_[r] == static_cast<int>(i)) continue;  // done in the kick
    dampers_[i].second->dampen_rates(rods_[r]);
  }
}

void RodSystem::kinematic(double prefac) {
  for (Rod& r : rods_) r.update_kinematics(prefac);
  for (RigidBody& b : bodies_) b.update_kinematics(prefac);
}

void RodSystem::last_kinematic(double prefac) {
  for (size_t i = 0; i < rods_.size(); ++i)
    drift_finite_[i] = rods_[i].update_kinematics_checked(prefac);
  for (RigidBody& b : bodies_) b.update_kinematics(prefac);
}

void RodSystem::dynamic(double dt, bool consume_external, bool workspace) {
  constrain_values();
  workspace = workspace || workspace_always_;
  double* soa = soa_shared_.empty() ? nullptr : soa_shared_.data();
  auto folded = [&](size_t i, kernels::KickDamping& kd) {
    const int d = kick_damper_[i];
    return d >= 0 &&
           static_cast<const AnalyticalLinearDamper*>(dampers_[d].second.get())->kick_damping(kd);
  };
  // A lone rod leaves its F_int/τ_int stencils to the kick (RodKernelView::stencils_deferred)
  // when the kick is undamped or folds a damper with shared ω factors: with several rods the
  // next rod's force sweep overwrites the shared scratch before this rod's kick reads it. The
  // plain sequence (fused_passes_ off) defers only for the damped kick.
  for (size_t i = 0; i < rods_.size(); ++i) {
    kernels::KickDamping kd;
    const bool fold = folded(i, kd);
    const bool defer =
        rods_.size() == 1 && (fold ? kd.shared01 : fused_passes_ && kick_damper_[i] < 0);
    rods_[i].compute_internal_forces_and_torques(soa, workspace, defer);
  }
  // A folded GravityForces (fold_gravity) is formed by its rod's kick on PositionVerlet kicks,
  // which consume F_ext (PEFRL's stages accumulate it: there it is applied as usual).
  const bool fold_gravity = fused_passes_ && consume_external;
  auto gravity_in_kick = [&](int r) { return fold_gravity && r >= 0 && gravity_folded_[r]; };
  if (bodies_.empty()) {
    for (size_t i = 0; i < interactions_.size(); ++i)
      if (!gravity_in_kick(interaction_fold_rod_[i])) interactions_[i]->apply(rods_, time_);
  } else {
    for (size_t i = 0; i < interactions_.size(); ++i)
      if (!gravity_in_kick(interaction_fold_rod_[i]))
        interactions_[i]->apply_with_bodies(rods_, bodies_, time_);
  }
  for (size_t i = 0; i < rods_.size(); ++i) {
    kernels::KickDamping kd;
    const bool fold = folded(i, kd);
    const int r = static_cast<int>(i);
    kick_damped_[i] = rods_[i].update_dynamics(dt, consume_external, fold ? &kd : nullptr,
                                               workspace,
                                               gravity_in_kick(r) ? gravity_fold_[i].data() : nullptr);
  }
  for (RigidBody& b : bodies_) {
    b.update_dynamics(dt);
    if (consume_external) b.zero_external();
  }
  constrain_rates_and_dampen();
}

void RodSystem::step(double dt, bool workspace) {
  if (!finalized_)
    throw InvalidArgument("step: call finalize() first");  // no string built per step
  kinematic(0.5 * dt);
  time_ += 0.5 * dt;
  // The one dynamic stage zeroes F_ext, C_ext once the kick has read them: nothing after it
  // adds to them, so this is the end-of-step zeroing without a separate pass over every rod.
  dynamic(dt, true, workspace);
  last_kinematic(0.5 * dt);
  time_ += 0.5 * dt;
  constrain_values();
  ++steps_;
  drift_step_ = steps_;
}

void RodSystem::plain_steps(double dt, long n, long check_every, bool pefrl) {
  if (!finalized_) throw InvalidArgument("steps: call finalize() first");
  require(check_every >= 1, "check_every: must be >= 1");
  for (long i = 0; i < n; ++i) {
    const bool last = i + 1 == n;
    if (pefrl)
      step_pefrl(dt, last);
    else
      step(dt, last);
    if ((i + 1) % check_every == 0 || last) check_finite_after_step();
  }
}

void RodSystem::steps_pefrl(double dt, long n, long check_every) {
  plain_steps(dt, n, check_every, true);
}

void RodSystem::steps(double dt, long n, long check_every) {
  if (!drift_pairs_ || !bodies_.empty() || n < 2) {  // a body has no fused drift pair
    plain_steps(dt, n, check_every, false);
    return;
  }
  require(check_every >= 1, "check_every: must be >= 1");  // drift_pairs_ implies finalized
  const double half = 0.5 * dt;
  kinematic(half);
  time_ += half;
  for (long i = 0;; ++i) {
    const bool last = i + 1 == n;
    dynamic(dt, true, last);
    if (last) {
      last_kinematic(half);
      time_ += half;
      constrain_values();
      ++steps_;
      drift_step_ = steps_;
      check_finite_after_step();
      return;
    }
    // Step i's last drift, with the directors' part of step i + 1's first drift: the state
    // after step i is complete except for the directors, which nothing reads before the next
    // force evaluation. A constrained director gets its stored value from constrain_values
    // here and again at the start of dynamic(), as with separate drifts.
    for (size_t r = 0; r < rods_.size(); ++r) drift_finite_[r] = rods_[r].begin_drift_pair(half);
    time_ += half;
    constrain_values();
    ++steps_;
    drift_step_ = steps_;
    if ((i + 1) % check_every == 0) check_finite_after_step();
    for (size_t r = 0; r < rods_.size(); ++r) rods_[r].finish_drift_pair(half);
    time_ += half;
  }
}

void RodSystem::step_pefrl(double dt, bool workspace) {
  if (!finalized_)
    throw InvalidArgument("step: call finalize() first");  // no string built per step
  constexpr double xi = 0.1786178958448091e0;
  constexpr double lambda = -0.2123418310626054e0;
  constexpr double chi = -0.6626458266981849e-1;
  const double lambda_dash = 0.5 * (1.0 - 2.0 * lambda);
  const double xi_chi_dash = 1.0 - 2.0 * (xi + chi);
  const double kin[5] = {xi * dt, chi * dt, xi_chi_dash * dt, chi * dt, xi * dt};
  const double dyn[4] = {lambda_dash * dt, lambda * dt, lambda * dt, lambda_dash * dt};
  for (int s = 0; s < 4; ++s) {
    kinematic(kin[s]);
    time_ += kin[s];
    dynamic(dyn[s], false,
            workspace);  // PyElastica zeroes the external loads once per step, not per stage
  }
  last_kinematic(kin[4]);
  time_ += kin[4];
  constrain_values();
  for (Rod& r : rods_) r.zero_external();
  for (RigidBody& b : bodies_) b.zero_external();
  ++steps_;
  drift_step_ = steps_;
}

void RodSystem::check_finite() const {
  for (int i = 0; i < n_rods(); ++i)
    if (!rods_[i].is_finite()) throw_diverged(i);
  check_bodies_finite();
}

void RodSystem::check_bodies_finite() const {
  for (size_t j = 0; j < bodies_.size(); ++j)
    if (!bodies_[j].is_finite()) {
      std::ostringstream os;
      os << "simulation diverged at step " << steps_ << " (t = " << time_ << " s): "
         << body_names_[j] << " has a non-finite position/velocity/orientation. Reduce dt or "
         << "check the contact stiffness and forces.";
      throw SimulationDiverged(os.str(), steps_, time_, -1);
    }
}

void RodSystem::check_finite_after_step() const {
  const bool fresh = drift_step_ == steps_;
  for (int i = 0; i < n_rods(); ++i)
    if (!(fresh && drift_finite_[i]) && !rods_[i].is_finite()) throw_diverged(i);
  check_bodies_finite();
}

void RodSystem::throw_diverged(int i) const {
  std::ostringstream os;
  os << "simulation diverged at step " << steps_ << " (t = " << time_ << " s): " << names_[i]
     << " has non-finite positions/velocities";
  std::vector<std::string> joints;
  for (size_t j = 0; j < interactions_.size(); ++j) {
    const auto rs = interactions_[j]->rods();
    if (rs.size() == 2 && (rs[0] == i || rs[1] == i))
      joints.push_back(interactions_[j]->name() + " #" + std::to_string(j) + " (rods " +
                       std::to_string(rs[0]) + "-" + std::to_string(rs[1]) + ")");
  }
  if (!joints.empty()) {
    os << "; attached joints:";
    for (auto& s : joints) os << " " << s;
  }
  os << ". Reduce dt (stable estimate " << stable_dt() << " s) or check forces/inputs.";
  throw SimulationDiverged(os.str(), steps_, time_, i);
}

void RodSystem::check_time_step(double dt) const {
  for (const auto& d : dampers_) {
    const auto* a = dynamic_cast<const AnalyticalLinearDamper*>(d.second.get());
    if (a && std::abs(a->time_step() - dt) > 1e-12 * dt) {
      std::ostringstream os;
      os << "dt: the damper on " << names_[d.first]
         << " was built for time_step = " << a->time_step()
         << " s but the system steps with dt = " << dt
         << " s; rebuild the damper with the actual dt";
      throw InvalidArgument(os.str());
    }
  }
}

double RodSystem::stable_dt() const {
  constexpr double kPi = 3.14159265358979323846;
  // Per rod: ω² = max_k (c/l̂_k)² + (c_s/r_k)², c² = S33/(ρA), c_s² = max(S11, S22)/(ρA) (rod.md §9).
  std::vector<double> w2(rods_.size(), 0.0);
  for (size_t i = 0; i < rods_.size(); ++i) {
    const Rod& r = rods_[i];
    for (int k = 0; k < r.n_elems; ++k) {
      const double A = r.volume[k] / r.rest_lengths[k];
      const double rhoA = r.density[k] * A;
      const double c2 = r.shear_matrix[k](2, 2) / rhoA;
      const double cs2 = std::max(r.shear_matrix[k](0, 0), r.shear_matrix[k](1, 1)) / rhoA;
      const double rad2 = A / kPi;
      const double l = r.rest_lengths[k];
      w2[i] = std::max(w2[i], c2 / (l * l) + cs2 / rad2);
    }
  }
  double wmax = 0.0;
  for (double w : w2) wmax = std::max(wmax, w);
  // Joints (rod.md §7.1): ω² ≈ 2k/m_node per joint; a node shared by several joints (a grid junction)
  // feels their sum, so each joint's term is scaled by the number of joints at its busiest end.
  std::vector<std::vector<int>> joints_at(rods_.size());
  for (size_t i = 0; i < rods_.size(); ++i) joints_at[i].assign(rods_[i].n_nodes(), 0);
  for (const auto& p : interactions_)
    if (const auto* j = dynamic_cast<const FreeJoint*>(p.get())) {
      ++joints_at[j->first().rod][j->first().node];
      ++joints_at[j->second().rod][j->second().node];
    }
  for (const auto& p : interactions_) {
    const double jw = p->stiffness_omega2(rods_);
    if (jw <= 0) continue;
    double base = 0.0, shared = 1.0;
    for (int r : p->rods()) base = std::max(base, w2[r]);
    if (const auto* j = dynamic_cast<const FreeJoint*>(p.get()))
      shared = std::max(joints_at[j->first().rod][j->first().node],
                        joints_at[j->second().rod][j->second().node]);
    wmax = std::max(wmax, base + shared * jw);
  }
  return 1.0 / std::sqrt(wmax);
}

int RodSystem::total_nodes() const {
  int n = 0;
  for (const Rod& r : rods_) n += r.n_nodes();
  return n;
}

int RodSystem::total_elems() const {
  int n = 0;
  for (const Rod& r : rods_) n += r.n_elems;
  return n;
}

}  // namespace softkoop::rod
