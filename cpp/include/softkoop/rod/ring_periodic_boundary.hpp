#pragma once
// Ring (periodic) rods as PyElastica 1.0.0 runs them (elastica/memory_block/memory_block_rod.py,
// elastica/_synchronize_periodic_boundary.py): a ring of n elements is stored as an open rod of
// n + 2 elements whose first and last entries are ghost copies,
//   nodes     [x_{n−1} | x_0 … x_{n−1} | x_0 x_1]      (n + 3)
//   elements  [Q_{n−1} | Q_0 … Q_{n−1} | Q_0]          (n + 2)
//   Voronoi   [κ_{n−1} | κ_0 … κ_{n−1}]                (n + 1)
// so the open-rod kernels give every real node, element and Voronoi region its periodic
// neighbours. The ghosts are rewritten from the real entries after the user's constraints:
// positions and directors with the values, velocities and angular velocities with the rates.
// PyElastica's dampers see the real entries only, so the ghost rates written by the sync must
// survive the dampers: RingGhostRates, registered after every damper, puts them back.

#include <memory>

#include "softkoop/rod/interaction.hpp"

namespace softkoop::rod {

/// The ghost synchronisation of one ring rod (padded as above; n = n_elems − 2 >= 3).
class RingPeriodicBoundary final : public Constraint {
 public:
  explicit RingPeriodicBoundary(const Rod& padded_rod);
  /// Throws: the ghost rates are shared with a RingGhostRates of the same system.
  std::unique_ptr<Constraint> clone() const override;
  void constrain_values(Rod& rod, double time) override;
  void constrain_rates(Rod& rod, double time) override;
  /// Ghost velocities (3 × 3) and angular velocities (3 × 2) as the last sync wrote them.
  const Mat3R& ghost_velocities() const { return v_; }
  const Eigen::Matrix<double, 3, 2>& ghost_omegas() const { return w_; }

 private:
  int n_;  // real elements
  Mat3R v_ = Mat3R::Zero();
  Eigen::Matrix<double, 3, 2> w_ = Eigen::Matrix<double, 3, 2>::Zero();
};

/// Restores the ghost rates of `sync`'s ring rod after the dampers (see the file comment).
/// `sync` must be the RingPeriodicBoundary of the same rod, owned by the same system.
class RingGhostRates final : public Damper {
 public:
  explicit RingGhostRates(const RingPeriodicBoundary* sync) : sync_(sync) {}
  /// Throws, as RingPeriodicBoundary::clone.
  std::unique_ptr<Damper> clone() const override;
  void dampen_rates(Rod& rod) override;

 private:
  const RingPeriodicBoundary* sync_;
};

}  // namespace softkoop::rod
