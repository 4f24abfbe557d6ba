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

}  // namespace softkoop::rod
