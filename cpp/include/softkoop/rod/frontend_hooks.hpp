#pragma once
// Hooks used by the PyElastica-compatible front end (softkoop.elastica) on top of RodSystem.
//
// * HookForcing: an Interaction that forwards `synchronize` to an opaque std::function. The
//   front end uses it for user-defined forcings (PyElastica `NoForces` subclasses) — the
//   documented slow path. The core stays Python-free: the binding wraps the Python call.
// * advance(): the time loop between two callback sampling steps, run entirely in C++.
// * StepQueue: the PositionVerlet steps of a script's own `stepper.step` loop, held back until
//   something reads or writes the state, then run as one advance() (fused drifts, the diagnostic
//   workspace written on the last step only), which is bit-identical to running them one by one.

#include <functional>
#include <limits>
#include <memory>
#include <string>
#include <vector>

#include "softkoop/rod/interaction.hpp"
#include "softkoop/rod/system.hpp"

namespace softkoop::rod {

/// Forcing implemented outside the core. `fn(time)` must add to the rods' external_forces
/// (lab frame, nodes) / external_torques (local frame, elements) of rod `rod` in place; it is
/// called once per dynamic stage, in registration (FIFO) order with the other interactions.
class HookForcing final : public Interaction {
 public:
  using Fn = std::function<void(double time)>;
  HookForcing(int rod, Fn fn, std::string name)
      : rod_(rod), fn_(std::move(fn)), name_(std::move(name)) {}
  std::unique_ptr<Interaction> clone() const override {
    return std::make_unique<HookForcing>(*this);
  }
  void apply(std::vector<Rod>&, double time) override { fn_(time); }
  std::vector<int> rods() const override { return {rod_}; }
  std::string name() const override { return name_; }
  bool reads_workspace() const override { return true; }  // Python code sees the whole rod

 private:
  int rod_;
  Fn fn_;
  std::string name_;
};

enum class FrontendStepper { PositionVerlet, PEFRL };

/// Run `n_steps` steps of size dt [s] with the chosen stepper. The state is checked for
/// non-finite values every `check_every` steps and at the end (SimulationDiverged names the
/// step, time and rod). Returns the system time after the last step.
double advance(RodSystem& sys, long n_steps, double dt, FrontendStepper stepper,
               long check_every = 1000);

/// The time [s] after one PositionVerlet step of dt [s] from `time`, with the additions of
/// RodSystem::step and RodSystem::steps in their order (two half steps), so that it equals
/// the system's time after the step bit for bit.
double time_after_position_verlet_step(double time, double dt);

/// Consecutive PositionVerlet steps of equal dt, each starting at the time the previous one
/// ends, queued instead of run. run() does them in one advance() with a finiteness check after
/// every step: the state, the workspace, the time and a SimulationDiverged (naming the same step)
/// are those of running each step on its own at the moment it was queued, provided nothing read
/// or wrote the state in between (the owner flushes before any access).
class StepQueue {
 public:
  /// True if a step of dt from `time` continues the queue (or the queue is empty).
  bool continues(double time, double dt) const {
    return n_ == 0 || (time == end_time_ && dt == dt_);
  }
  /// Queue one step of dt [s] from `time` [s] (continues(time, dt) must hold); returns its end
  /// time [s].
  double push(double time, double dt);
  /// Run the first min(size(), max_steps) queued steps on `sys` (from the first one's start
  /// time); the rest stay queued and start where these end, so runs of any length give the
  /// state of one run. A SimulationDiverged empties the queue. Returns the system time [s].
  double run(RodSystem& sys, long max_steps = std::numeric_limits<long>::max());
  /// Drop the queued steps (a run interrupted by the user).
  void clear() { n_ = 0; }
  long size() const { return n_; }
  bool empty() const { return n_ == 0; }

 private:
  long n_ = 0;
  double dt_ = 0.0;
  double start_time_ = 0.0;
  double end_time_ = 0.0;
};

}  // namespace softkoop::rod
