#include "softkoop/rod/restart_constraints.hpp"

namespace softkoop::rod {

void constrain_after_restart(RodSystem& sys, double time) {
  std::vector<Rod>& rods = sys.rods();
  for (const auto& c : sys.constraints()) c.second->constrain_values(rods[c.first], time);
  for (const auto& c : sys.constraints()) c.second->constrain_rates(rods[c.first], time);
  for (const auto& d : sys.dampers()) d.second->dampen_rates(rods[d.first]);
}

}  // namespace softkoop::rod
