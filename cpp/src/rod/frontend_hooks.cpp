// Time loop of the PyElastica front end: repeated RodSystem steps (PyElastica's `integrate`
// calls `stepper.step` n times; we do the same without leaving C++, RodSystem::steps).
#include "softkoop/rod/frontend_hooks.hpp"

#include <algorithm>

#include "softkoop/common/checks.hpp"

namespace softkoop::rod {

double advance(RodSystem& sys, long n_steps, double dt, FrontendStepper stepper, long check_every) {
  require(n_steps >= 0, "n_steps: must be >= 0");
  require(dt > 0.0 && std::isfinite(dt), "dt: must be a finite number > 0");
  require(check_every >= 1, "check_every: must be >= 1");
  // Diagnostic workspace on the last step only (a Python forcing makes every step write it,
  // Interaction::reads_workspace).
  if (stepper == FrontendStepper::PEFRL)
    sys.steps_pefrl(dt, n_steps, check_every);
  else
    sys.steps(dt, n_steps, check_every);
  return sys.time();
}

double time_after_position_verlet_step(double time, double dt) {
  const double half = 0.5 * dt;
  time += half;  // the first drift
  time += half;  // the last drift
  return time;
}

double StepQueue::push(double time, double dt) {
  require(continues(time, dt), "StepQueue::push: the step does not continue the queue");
  if (n_ == 0) {
    start_time_ = time;
    dt_ = dt;
  }
  end_time_ = time_after_position_verlet_step(time, dt);
  ++n_;
  return end_time_;
}

double StepQueue::run(RodSystem& sys, long max_steps) {
  require(max_steps > 0, "StepQueue::run: max_steps must be > 0");
  if (n_ == 0) return sys.time();
  const long n = std::min(n_, max_steps), rest = n_ - n;
  n_ = 0;  // emptied first: a SimulationDiverged leaves no steps to run again
  sys.set_time(start_time_);
  const double t = advance(sys, n, dt_, FrontendStepper::PositionVerlet, 1);
  n_ = rest;
  start_time_ = t;  // what the next queued step started from
  return t;
}

}  // namespace softkoop::rod
