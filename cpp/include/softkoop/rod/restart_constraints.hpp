#pragma once
// What PyElastica's load_state (elastica/restart.py, 1.0.0) applies to a state it has just read:
// constrain_values(time), then constrain_rates(time), which in 1.0.0 also runs every damper once.

#include "softkoop/rod/system.hpp"

namespace softkoop::rod {

/// Every constraint's values, then every constraint's rates, at `time` [s], then every damper
/// once, in registration order. The system's clock and step count are left alone.
void constrain_after_restart(RodSystem& sys, double time);

}  // namespace softkoop::rod
