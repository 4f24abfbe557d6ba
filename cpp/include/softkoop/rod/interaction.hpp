#pragma once
// Base classes of everything attached to a RodSystem. One virtual call per object per stage
// (never per element). Objects are cloned when a system is copied (batch simulation gives each
// trajectory its own system), so any mutable cache lives inside the object.

#include <memory>
#include <string>
#include <vector>

#include "softkoop/rod/rigid_body.hpp"
#include "softkoop/rod/rod.hpp"

namespace softkoop::rod {

/// Adds to external forces/torques during `synchronize` (theory/rod.md §5 step 4): forcings and joints, run
/// in registration (FIFO) order as in PyElastica 1.0.0.
class Interaction {
 public:
  virtual ~Interaction() = default;
  virtual std::unique_ptr<Interaction> clone() const = 0;
  /// Accumulate into rods[...].external_forces (lab, nodes) / external_torques (local, elements).
  virtual void apply(std::vector<Rod>& rods, double time) = 0;
  /// apply() for a system with free rigid bodies; an object that acts on a body overrides it
  /// and accumulates into bodies[...].external_forces (lab) / external_torques (body frame).
  virtual void apply_with_bodies(std::vector<Rod>& rods, std::vector<RigidBody>& /*bodies*/,
                                 double time) {
    apply(rods, time);
  }
  /// Number of control inputs this object reads (0 for passive forcings and joints).
  virtual int n_inputs() const { return 0; }
  /// Set the control inputs (n_inputs() values). Called between steps.
  virtual void set_inputs(const double* /*u*/) {}
  /// Reset internal caches to the freshly constructed state (new trajectory).
  virtual void reset() {}
  /// Rods touched (for error messages and the stability estimate).
  virtual std::vector<int> rods() const = 0;
  /// Squared angular frequency this object adds at the rods it touches (theory/rod.md §9, §7.1); 0 if none.
  virtual double stiffness_omega2(const std::vector<Rod>& /*rods*/) const { return 0.0; }
  virtual std::string name() const = 0;
  /// True if apply() may read a rod's diagnostic workspace (tangents, σ, κ, n, m_c, ė, a, α...;
  /// RodKernelView::workspace): then every step writes it. The core's forcings and joints read
  /// only the state, lengths, dilatation and internal forces; a front-end hook may read anything.
  virtual bool reads_workspace() const { return false; }
  /// False if apply() never adds to external_forces (a torque-only forcing). A rod that no
  /// interaction adds forces to, and whose external forces were never handed out to Python,
  /// has F_ext ≡ 0: its kick then skips adding and re-zeroing it (Rod::external_forces_idle).
  virtual bool writes_forces() const { return true; }
};

/// Boundary condition (docs/theory/rod.md §6): values after each half drift, rates after each kick.
class Constraint {
 public:
  virtual ~Constraint() = default;
  virtual std::unique_ptr<Constraint> clone() const = 0;
  virtual void constrain_values(Rod& rod, double time) = 0;
  virtual void constrain_rates(Rod& rod, double time) = 0;
  /// True if constrain_rates only keeps, or zeroes, whole lab components of v and whole ω
  /// vectors: then it gives bit-identical results before or after a positive per-entry scaling
  /// of v and ω (0·s = 0, 1·x = x), and a damper may be folded into the kick.
  virtual bool rates_commute_with_scaling() const { return false; }
  /// True if constrain_values reads no directors and writes directors only by overwriting them
  /// with stored values (positions may be read and written). Then RodSystem::steps may rotate
  /// every director by the drift that ends a step and the one that starts the next in one pass:
  /// a constrained director's intermediate value is overwritten before anything reads it (the
  /// constraints also run at the start of each force evaluation), as with separate drifts.
  virtual bool overwrites_directors_only() const { return false; }
};

/// Rate filter applied after the constraints' rates (docs/theory/rod.md §4.2).
class Damper {
 public:
  virtual ~Damper() = default;
  virtual std::unique_ptr<Damper> clone() const = 0;
  virtual void dampen_rates(Rod& rod) = 0;
};

}  // namespace softkoop::rod
