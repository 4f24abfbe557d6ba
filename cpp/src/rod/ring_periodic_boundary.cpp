// Ghost indices of elastica/memory_block/utils.py make_block_memory_periodic_boundary_metadata
// (1.0.0) for one ring rod of n elements, in the padded rod's own numbering.
#include "softkoop/rod/ring_periodic_boundary.hpp"

#include "softkoop/common/checks.hpp"
#include "softkoop/common/errors.hpp"

namespace softkoop::rod {

namespace {
// (ghost, source) pairs: nodes 0 ← n, n+1 ← 1, n+2 ← 2; elements 0 ← n, n+1 ← 1.
constexpr int kNodeGhosts = 3, kElemGhosts = 2;
int node_ghost(int n, int g) { return g == 0 ? 0 : n + g; }
int node_source(int n, int g) { return g == 0 ? n : g; }
int elem_ghost(int n, int g) { return g == 0 ? 0 : n + 1; }
int elem_source(int n, int g) { return g == 0 ? n : 1; }
}  // namespace

RingPeriodicBoundary::RingPeriodicBoundary(const Rod& padded_rod) : n_(padded_rod.n_elems - 2) {
  require(n_ >= 3, "ring rod: needs at least 3 elements");
}

std::unique_ptr<Constraint> RingPeriodicBoundary::clone() const {
  throw NotImplemented("ring rods: a system with a ring rod cannot be copied");
}

void RingPeriodicBoundary::constrain_values(Rod& rod, double) {
  for (int g = 0; g < kNodeGhosts; ++g)
    rod.position.col(node_ghost(n_, g)) = rod.position.col(node_source(n_, g));
  for (int g = 0; g < kElemGhosts; ++g)
    rod.director.col(elem_ghost(n_, g)) = rod.director.col(elem_source(n_, g));
}

void RingPeriodicBoundary::constrain_rates(Rod& rod, double) {
  for (int g = 0; g < kNodeGhosts; ++g) {
    rod.velocity.col(node_ghost(n_, g)) = rod.velocity.col(node_source(n_, g));
    v_.col(g) = rod.velocity.col(node_ghost(n_, g));
  }
  for (int g = 0; g < kElemGhosts; ++g) {
    rod.omega.col(elem_ghost(n_, g)) = rod.omega.col(elem_source(n_, g));
    w_.col(g) = rod.omega.col(elem_ghost(n_, g));
  }
}

std::unique_ptr<Damper> RingGhostRates::clone() const {
  throw NotImplemented("ring rods: a system with a ring rod cannot be copied");
}

void RingGhostRates::dampen_rates(Rod& rod) {
  const int n = rod.n_elems - 2;
  for (int g = 0; g < kNodeGhosts; ++g)
    rod.velocity.col(node_ghost(n, g)) = sync_->ghost_velocities().col(g);
  for (int g = 0; g < kElemGhosts; ++g)
    rod.omega.col(elem_ghost(n, g)) = sync_->ghost_omegas().col(g);
}

}  // namespace softkoop::rod
