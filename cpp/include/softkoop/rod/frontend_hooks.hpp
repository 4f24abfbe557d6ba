#pragma once
// Hooks used by the PyElastica-compatible front end (softkoop.elastica) on top of RodSystem.
//
// * HookForcing: an Interaction that forwards `synchronize` to an opaque std::function. The
//   front end uses it for user-defined forcings (PyElastica `NoForces` subclasses) — the
//   documented slow path. The core stays Python-free: the binding wraps the Python call.
// * advance(): the time loop between two callback sampling steps, run entirely in C++.

#include <functional>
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

}  // namespace softkoop::rod
