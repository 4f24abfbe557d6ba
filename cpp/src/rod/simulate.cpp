// Sampled single and batch simulation (see simulate.hpp).
#include "softkoop/rod/simulate.hpp"

#include <algorithm>
#include <cmath>
#include <memory>
#include <optional>
#include <sstream>

#include "softkoop/common/checks.hpp"
#include "softkoop/common/errors.hpp"
#include "softkoop/common/parallel.hpp"
#include "softkoop/rod/element_split.hpp"

namespace softkoop::rod {

void check_tracking(const RodSystem& sys, const std::vector<std::pair<int, int>>& tracking) {
  for (const auto& [r, n] : tracking) {
    // messages are only built on failure (this runs on every closed-loop sample)
    if (r < 0 || r >= sys.n_rods())
      throw InvalidArgument("tracking: rod " + std::to_string(r) + " does not exist");
    const int nn = sys.rods()[r].n_nodes();
    if (n < -nn || n >= nn)
      throw InvalidArgument("tracking: node " + std::to_string(n) + " out of range for rod " +
                            std::to_string(r) + " (" + std::to_string(nn) + " nodes)");
  }
}

namespace {

// Non-physical growth (see simulate.hpp): an element longer than kMaxStretch times its rest
// length, or a node faster than kMaxSpeedRatio times the rod's fastest elastic wave speed.
constexpr double kMaxStretch = 3.0;
constexpr double kMaxSpeedRatio = 10.0;

// Per rod, the squared speed bound (kMaxSpeedRatio c)², c² = max_k max(S_k) l̂_k / m_k: the
// stiffest of the axial (E A) and shear (α_c G A) waves over the mass per length m_k / l̂_k.
std::vector<double> speed_bounds_sq(const RodSystem& sys) {
  std::vector<double> out;
  for (const Rod& rod : sys.rods()) {
    double c2 = 0.0;
    for (int k = 0; k < rod.n_elems; ++k) {
      const double m = rod.density[k] * rod.volume[k];
      const double s = std::max({rod.S_diag(0, k), rod.S_diag(1, k), rod.S_diag(2, k)});
      if (m > 0) c2 = std::max(c2, s * rod.rest_lengths[k] / m);
    }
    out.push_back(kMaxSpeedRatio * kMaxSpeedRatio * c2);
  }
  return out;
}

void check_physical(const RodSystem& sys, const std::vector<double>& speed2_max) {
  for (int i = 0; i < sys.n_rods(); ++i) {
    const Rod& rod = sys.rods()[i];
    for (int k = 0; k < rod.n_elems; ++k) {
      const double dx = rod.position(0, k + 1) - rod.position(0, k);
      const double dy = rod.position(1, k + 1) - rod.position(1, k);
      const double dz = rod.position(2, k + 1) - rod.position(2, k);
      const double stretch = std::sqrt(dx * dx + dy * dy + dz * dz) * rod.inv_rest_lengths[k];
      if (!(stretch <= kMaxStretch)) {
        std::ostringstream os;
        os << "simulation diverged at step " << sys.step_count() << " (t = " << sys.time()
           << " s): " << sys.rod_name(i) << " element " << k << " is stretched to " << stretch
           << " times its rest length (bound " << kMaxStretch << "). Reduce dt (stable estimate "
           << sys.stable_dt() << " s) or keep the inputs within the model's input_range.";
        throw SimulationDiverged(os.str(), sys.step_count(), sys.time(), i);
      }
    }
    for (int n = 0; n < rod.n_nodes(); ++n) {
      const double v2 = rod.velocity(0, n) * rod.velocity(0, n) +
                        rod.velocity(1, n) * rod.velocity(1, n) +
                        rod.velocity(2, n) * rod.velocity(2, n);
      if (!(v2 <= speed2_max[i])) {
        std::ostringstream os;
        os << "simulation diverged at step " << sys.step_count() << " (t = " << sys.time()
           << " s): " << sys.rod_name(i) << " node " << n << " moves at " << std::sqrt(v2)
           << " m/s, above " << kMaxSpeedRatio << " times the rod's elastic wave speed ("
           << std::sqrt(speed2_max[i]) / kMaxSpeedRatio
           << " m/s): its kinetic energy grew without a physical source. Reduce dt (stable "
              "estimate "
           << sys.stable_dt() << " s) or keep the inputs within the model's input_range.";
        throw SimulationDiverged(os.str(), sys.step_count(), sys.time(), i);
      }
    }
  }
}

void record_sample(const RodSystem& sys, const Recording& rec, long s) {
  if (rec.t) rec.t[s] = sys.time();
  if (rec.tracking_out) {
    double* out = rec.tracking_out + s * static_cast<long>(rec.tracking.size()) * 3;
    for (const auto& [r, n] : rec.tracking) {
      const Rod& rod = sys.rods()[r];
      const int node = n < 0 ? rod.n_nodes() + n : n;
      for (int c = 0; c < 3; ++c) *out++ = rod.position(c, node);
    }
  }
  const long nn = sys.total_nodes(), ne = sys.total_elems();
  if (rec.positions) {
    double* out = rec.positions + s * nn * 3;
    for (const Rod& rod : sys.rods()) {
      for (int i = 0; i < rod.n_nodes(); ++i)
        for (int c = 0; c < 3; ++c) *out++ = rod.position(c, i);
    }
  }
  if (rec.velocities) {
    double* out = rec.velocities + s * nn * 3;
    for (const Rod& rod : sys.rods()) {
      for (int i = 0; i < rod.n_nodes(); ++i)
        for (int c = 0; c < 3; ++c) *out++ = rod.velocity(c, i);
    }
  }
  if (rec.directors) {
    double* out = rec.directors + s * ne * 9;
    for (const Rod& rod : sys.rods()) {
      for (int k = 0; k < rod.n_elems; ++k)  // (n_elems, 3, 3) blocks from the (9, n_elems) field
        for (int j = 0; j < 9; ++j) *out++ = rod.director(j, k);
    }
  }
}

}  // namespace

void simulate(RodSystem& sys, const double* U, long T, const SimulationOptions& opt,
              const Recording& rec, const ProgressCallback& progress,
              const std::atomic<bool>* cancel) {
  require(sys.finalized(), "simulate: the system must be finalized");
  require(opt.steps_per_sample >= 1, "steps_per_sample: must be >= 1");
  require(std::isfinite(opt.dt) && opt.dt > 0, "dt: must be > 0");
  require(T >= 0, "T: must be >= 0");
  check_tracking(sys, rec.tracking);
  sys.check_time_step(opt.dt);
  const int m = sys.n_inputs();
  for (long i = 0; i < T * m; ++i)
    if (!std::isfinite(U[i])) {
      std::ostringstream os;
      os << "U: entry (" << i / m << ", " << i % m << ") is not finite; remove NaN/inf inputs";
      throw InvalidArgument(os.str());
    }
  std::unique_ptr<ImplicitMidpoint> own;
  ImplicitMidpoint* implicit = nullptr;
  if (opt.stepper == Stepper::Implicit) {
    if (opt.implicit_stepper) {
      require(&opt.implicit_stepper->system() == &sys,
              "implicit_stepper: it was built on another system; build it on this one");
      implicit = opt.implicit_stepper;
    } else {
      own = std::make_unique<ImplicitMidpoint>(sys, opt.implicit);
      implicit = own.get();
    }
  }
  record_sample(sys, rec, 0);
  const std::vector<double> speed2_max = speed_bounds_sq(sys);
  const long report_every = std::max(1L, 20000L / opt.steps_per_sample);
  for (long s = 0; s < T; ++s) {
    if (m > 0) sys.set_inputs(U + s * m);
    // The diagnostic workspace is written on each sample's last step only: earlier ones are
    // overwritten before control leaves this loop (recording, progress callback, return).
    if (opt.stepper == Stepper::PositionVerlet)
      sys.steps(opt.dt, opt.steps_per_sample);
    else if (opt.stepper == Stepper::PEFRL)
      sys.steps_pefrl(opt.dt, opt.steps_per_sample);
    else
      implicit->advance(opt.dt * static_cast<double>(opt.steps_per_sample), opt.dt);
    if (implicit && opt.implicit_stats) *opt.implicit_stats = implicit->stats();
    check_physical(sys, speed2_max);
    record_sample(sys, rec, s + 1);
    if (cancel && cancel->load()) throw Interrupted("simulation cancelled");
    if (progress && ((s + 1) % report_every == 0 || s + 1 == T))
      if (!progress(Progress{s + 1, T}))
        throw Interrupted("simulation stopped by the progress callback");
  }
  if (implicit) implicit->refresh_workspace();
}

void simulate_batch(const RodSystem& proto, const double* U, long B, long T,
                    const SimulationOptions& opt, const Recording& rec, int threads,
                    const std::function<bool(long)>& on_done, const std::atomic<bool>* cancel,
                    ImplicitStats* implicit_stats) {
  require(proto.finalized(), "simulate_batch: the system must be finalized");
  require(B >= 0, "B: must be >= 0");
  check_tracking(proto, rec.tracking);
  proto.check_time_step(opt.dt);
  if (opt.stepper == Stepper::Implicit) check_implicit_support(proto);
  const long m = proto.n_inputs();
  const long S = T + 1;
  const long nt = static_cast<long>(rec.tracking.size());
  const long nn = proto.total_nodes(), ne = proto.total_elems();
  std::atomic<bool> stopped{false};
  // Trajectories on several threads already use the cores: their rods are not split over
  // threads as well (element_split.hpp).
  const bool threaded = std::min<long>(resolve_threads(threads), B) > 1;
  parallel_for(
      B, threads,
      [&](long b, int) {
        std::optional<ElementSplitSuppressed> no_split;
        if (threaded) no_split.emplace();
        RodSystem sys(proto);
        Recording r = rec;
        if (rec.t) r.t = rec.t + b * S;
        if (rec.tracking_out) r.tracking_out = rec.tracking_out + b * S * nt * 3;
        if (rec.positions) r.positions = rec.positions + b * S * nn * 3;
        if (rec.velocities) r.velocities = rec.velocities + b * S * nn * 3;
        if (rec.directors) r.directors = rec.directors + b * S * ne * 9;
        try {
          SimulationOptions o = opt;
          // each trajectory writes its own entry: no two threads share one
          o.implicit_stats = implicit_stats ? implicit_stats + b : nullptr;
          simulate(sys, U + b * T * m, T, o, r, nullptr, cancel);
        } catch (const SimulationDiverged& e) {
          std::ostringstream os;
          os << "trajectory " << b << ": " << e.what();
          throw SimulationDiverged(os.str(), e.step(), e.time(), e.rod());
        }
      },
      [&](long done) {
        if (on_done && !on_done(done)) {
          stopped.store(true);
          return false;
        }
        return !(cancel && cancel->load());
      });
  if (stopped.load() || (cancel && cancel->load())) throw Interrupted("batch simulation cancelled");
}

}  // namespace softkoop::rod
