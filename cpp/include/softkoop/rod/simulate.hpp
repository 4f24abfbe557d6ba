#pragma once
// Sampled simulation of a RodSystem under a zero-order-hold input schedule, single and batch.
//
// Schedule U: T samples x n_inputs (row-major), held over steps_per_sample steps each. Output
// has T+1 samples (t = 0 included). Buffers are caller-owned, row-major:
//   t         (T+1)
//   tracking  (T+1, n_tracking, 3)           node positions at (rod, node) pairs
//   positions (T+1, total_nodes, 3)          all rods concatenated in rod order
//   velocities(T+1, total_nodes, 3)
//   directors (T+1, total_elems, 3, 3)
// A null pointer disables that record. Batch buffers stack B of these.

#include <atomic>
#include <utility>
#include <vector>

#include "softkoop/common/callback.hpp"
#include "softkoop/rod/implicit.hpp"
#include "softkoop/rod/system.hpp"

namespace softkoop::rod {

struct Recording {
  std::vector<std::pair<int, int>> tracking;  ///< (rod, node) pairs; node −1 = last
  double* t = nullptr;
  double* tracking_out = nullptr;
  double* positions = nullptr;
  double* velocities = nullptr;
  double* directors = nullptr;
};

/// Implicit: the implicit midpoint rule of implicit.hpp (single rods), dt its largest step.
enum class Stepper { PositionVerlet, PEFRL, Implicit };

struct SimulationOptions {
  long steps_per_sample = 1;
  double dt = 0.0;
  Stepper stepper = Stepper::PositionVerlet;
  ImplicitOptions implicit;                 ///< used by Stepper::Implicit
  ImplicitStats* implicit_stats = nullptr;  ///< if set, receives the implicit stepper's counters
  /// Stepper::Implicit: continue with this stepper (built on the same system) instead of a new
  /// one, so that a caller advancing sample by sample keeps its factored Jacobian and step-size
  /// state; its counters then accumulate over the calls.
  ImplicitMidpoint* implicit_stepper = nullptr;
};

/// Validate tracking pairs against the system (throws InvalidArgument).
void check_tracking(const RodSystem& sys, const std::vector<std::pair<int, int>>& tracking);

/// Run `sys` (finalized) through the schedule, writing the samples. `progress` (optional) is
/// called every few samples with (samples done, T); returning false throws Interrupted.
/// `cancel` (optional) is polled every sample. Throws SimulationDiverged on non-finite state
/// and, checked after every sample (O(nodes), next to steps_per_sample steps), on non-physical
/// growth that stays finite: an element stretched beyond 3 times its rest length, or a node
/// faster than 10 times its rod's fastest elastic wave speed c = max_k sqrt(max(S_k) l̂_k / m_k)
/// (a kinetic-energy bound: an explicit step above its stability limit pumps energy in with no
/// input power, and such a rod races past any speed its elastic dynamics can produce).
void simulate(RodSystem& sys, const double* U, long T, const SimulationOptions& opt,
              const Recording& rec, const ProgressCallback& progress = nullptr,
              const std::atomic<bool>* cancel = nullptr);

/// B independent trajectories from copies of `proto`, schedule U (B, T, n_inputs), on
/// `threads` threads (<= 0: all cores). Output pointers in `rec` address the stacked (B, ...)
/// buffers. Results do not depend on the thread count. `on_done(done)` is called after each
/// trajectory (from a worker thread, serialised); returning false cancels the rest
/// (Interrupted is thrown). The first error (lowest trajectory index) is rethrown. With the
/// implicit stepper, `implicit_stats` (if set, B entries) receives each trajectory's counters;
/// opt.implicit_stats is ignored.
void simulate_batch(const RodSystem& proto, const double* U, long B, long T,
                    const SimulationOptions& opt, const Recording& rec, int threads,
                    const std::function<bool(long)>& on_done = nullptr,
                    const std::atomic<bool>* cancel = nullptr,
                    ImplicitStats* implicit_stats = nullptr);

}  // namespace softkoop::rod
