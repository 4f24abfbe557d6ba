// One rod's step over two threads by element ranges (softkoop/rod/element_split.hpp): the
// policy, and the split kernel calls (element_split_parts.hpp).
#include "softkoop/rod/element_split.hpp"

#include <pthread.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cstdlib>
#include <cstring>
#include <exception>
#include <string>
#include <thread>

#include "element_split_parts.hpp"
#include "pair_team.hpp"
#include "softkoop/common/errors.hpp"

namespace softkoop::rod {

namespace {

ElementSplit mode_from_environment() {
  const char* s = std::getenv("SOFTKOOP_ROD_SPLIT");
  if (s == nullptr || *s == '\0' || std::strcmp(s, "off") == 0) return ElementSplit::Off;
  if (std::strcmp(s, "auto") == 0) return ElementSplit::Auto;
  if (std::strcmp(s, "on") == 0) return ElementSplit::On;
  throw InvalidArgument(std::string("SOFTKOOP_ROD_SPLIT: expected off, on or auto, got '") + s +
                        "'");
}

struct Policy {
  std::atomic<int> mode{static_cast<int>(mode_from_environment())};
  std::atomic<int> min_elements{kElementSplitAutoMinElements};
  const bool two_threads = std::thread::hardware_concurrency() >= 2;
};

Policy& policy() {
  static Policy p;
  return p;
}

thread_local int suppressed = 0;

// The worker, started on first use and kept (never destroyed: a process may exit with it
// blocked). A forked child has no worker thread: it starts its own on first use.
std::atomic<PairTeam*> g_team{nullptr};
// Set when the worker thread could not be started (std::system_error from std::thread, e.g. a
// process at its thread limit): rods then step serially instead of a rod step failing, and the
// start is not retried on every step.
std::atomic<bool> g_team_failed{false};

void forget_team_in_child() {
  g_team.store(nullptr, std::memory_order_relaxed);
  g_team_failed.store(false, std::memory_order_relaxed);
}

// The shared team, or nullptr if its worker cannot be started (the caller steps alone).
PairTeam* team() {
  PairTeam* t = g_team.load(std::memory_order_acquire);
  if (t != nullptr) return t;
  if (g_team_failed.load(std::memory_order_relaxed)) return nullptr;
  static const int registered = pthread_atfork(nullptr, nullptr, &forget_team_in_child);
  (void)registered;
  PairTeam* fresh = nullptr;
  try {
    fresh = new PairTeam();
  } catch (const std::exception&) {  // std::system_error (no thread) or std::bad_alloc
    g_team_failed.store(true, std::memory_order_relaxed);
    return nullptr;
  }
  if (g_team.compare_exchange_strong(t, fresh, std::memory_order_acq_rel)) return fresh;
  delete fresh;  // another thread was first
  return t;
}

// The two element ranges [0, mid), [mid, ne): halves, the cut on a multiple of 8 (whole
// AVX-512 blocks on the first range); both at least 16 elements for ne >= 32.
int split_point(int ne) { return (ne / 2) & ~7; }

// Auto's choice, per thread and rod size: whether splitting pays is measured, not assumed,
// because it depends on what else the machine runs (a second core busy with another process
// turns the split into a loss). The internal force pass (most of a step's work) is timed:
// force passes take the faster way by the running averages of their ns per element, and a few
// consecutive ones (a probe) the other way, to follow a change of load. A probe of the split
// can stall on a loaded machine (the worker descheduled inside its chunk), so while the split
// keeps losing the probes come ever further apart (kFirstGap doubling up to kLongestGap force
// passes). The drifts and the kick of a step follow the way its force pass took. Timing only:
// every way gives the same results.
class AutoTuner {
 public:
  static constexpr long kFirstGap = 1024, kLongestGap = 1L << 17;
  static constexpr int kProbes = 4;
  /// Whether the next force pass of a rod of ne elements is split (also fixes the step's
  /// drifts and kick).
  bool choose(int ne) {
    Entry& e = entry(ne);
    const long call = e.calls++;
    if (call <= 2 * kProbes) {  // first the split (call 0 starts the worker: not counted), then
      e.fresh[1] = e.fresh[1] || call == 1;  // one thread
      e.split = call <= kProbes;
      e.next_probe = call + 1 + e.gap;
      return e.split;
    }
    const bool best = e.ns[1] < e.ns[0];
    if (call == e.next_probe) {  // a probe starts: its passes replace the other way's figure
      e.probe_split = !best;
      e.fresh[e.probe_split] = true;
    }
    if (call == e.next_probe + kProbes) {  // a probe just ended: when is the next
      e.gap = best ? kFirstGap : std::min(2 * e.gap, kLongestGap);
      e.next_probe = call + e.gap;
    }
    const bool probing = call >= e.next_probe && call < e.next_probe + kProbes;
    e.split = probing ? e.probe_split : best;
    return e.split;
  }
  void record(int ne, bool split, double ns) {
    Entry& e = entry(ne);
    const double per_element = ns / ne;
    const bool reset = e.fresh[split] || !e.have[split];
    e.ns[split] = reset ? per_element : 0.75 * e.ns[split] + 0.25 * per_element;
    e.have[split] = true;
    e.fresh[split] = false;
  }
  bool split_now(int ne) { return entry(ne).split; }

 private:
  struct Entry {
    int ne = 0;
    long calls = 0, next_probe = 0, gap = kFirstGap;
    bool split = false, probe_split = false;
    bool have[2] = {false, false}, fresh[2] = {false, false};
    double ns[2] = {0.0, 0.0};  // running ns per element: one thread, split
  };
  Entry& entry(int ne) {  // a few rod sizes per thread; the oldest slot is reused
    for (Entry& e : entries_)
      if (e.ne == ne) return e;
    Entry& e = entries_[next_++ % kSlots];
    e = Entry{};
    e.ne = ne;
    return e;
  }
  static constexpr int kSlots = 4;
  Entry entries_[kSlots];
  int next_ = 0;
};

thread_local AutoTuner tuner;

bool auto_mode() { return element_split() == ElementSplit::Auto; }

// Run body(phase, b, e) for the phases p < phases and the two ranges, phase by phase (each
// range on whichever thread claims it, PairTeam); false if the rod is not split now.
template <class Body>
bool run_split_now(int ne, int phases, Body& body) {
  struct Context {
    Body* body;
    int ne, mid;
  } ctx{&body, ne, split_point(ne)};
  auto job = [](void* c, int phase, int half) {
    Context& x = *static_cast<Context*>(c);
    (*x.body)(phase, half == 0 ? 0 : x.mid, half == 0 ? x.mid : x.ne);
  };
  PairTeam* t = team();
  return t != nullptr && t->try_run(job, &ctx, phases);
}

template <class Body>
bool run_split(int ne, int phases, Body& body) {
  if (!element_split_active(ne) || (auto_mode() && !tuner.split_now(ne))) return false;
  return run_split_now(ne, phases, body);
}

}  // namespace

ElementSplit element_split() {
  return static_cast<ElementSplit>(policy().mode.load(std::memory_order_relaxed));
}

void set_element_split(ElementSplit mode) {
  policy().mode.store(static_cast<int>(mode), std::memory_order_relaxed);
}

int element_split_min_elements() { return policy().min_elements.load(std::memory_order_relaxed); }

void set_element_split_min_elements(int n) {
  if (n < kElementSplitSmallest)
    throw InvalidArgument("min_elements: a rod is split only from " +
                          std::to_string(kElementSplitSmallest) + " elements, got " +
                          std::to_string(n) + "; pass at least " +
                          std::to_string(kElementSplitSmallest));
  policy().min_elements.store(n, std::memory_order_relaxed);
}

bool element_split_active(int n_elems) {
  if (n_elems < kElementSplitSmallest || suppressed > 0) return false;
  const Policy& p = policy();
  const auto mode = static_cast<ElementSplit>(p.mode.load(std::memory_order_relaxed));
  if (mode == ElementSplit::Off || kernels::active_table(n_elems) == nullptr) return false;
  if (mode == ElementSplit::On) return true;
  return p.two_threads && n_elems >= p.min_elements.load(std::memory_order_relaxed);
}

const char* element_split_name(ElementSplit mode) {
  switch (mode) {
    case ElementSplit::Off: return "off";
    case ElementSplit::On: return "on";
    case ElementSplit::Auto: return "auto";
  }
  return "unknown";
}

ElementSplitStats element_split_stats() {
  const PairTeam* t = g_team.load(std::memory_order_acquire);
  if (t == nullptr) return {};
  return {t->jobs(), t->chunks(), t->worker_chunks()};
}

ElementSplitSuppressed::ElementSplitSuppressed() { ++suppressed; }
ElementSplitSuppressed::~ElementSplitSuppressed() { --suppressed; }

namespace element_split_parts {

bool kinematics(const kernels::KernelTable& t, const kernels::RodKernelView& v, double prefac,
                int times, bool* finite) {
  bool ok[2] = {true, true};
  auto body = [&](int, int b, int e) {
    ok[b == 0 ? 0 : 1] = t.kinematics_part(v, prefac, times, finite != nullptr, b, e);
  };
  if (!run_split(v.ne, 1, body)) return false;
  if (finite) *finite = ok[0] && ok[1];
  return true;
}

bool internal_forces(const kernels::KernelTable& t, const kernels::RodKernelView& v) {
  // lengths, then the element and Voronoi sweeps (the Voronoi point e − 1 reads the length of
  // element e), then the stencils (they read the scratch of elements b − 1 and e) unless the
  // kick forms them
  auto body = [&](int phase, int b, int e) { t.forces_part(v, phase, b, e); };
  const int phases = v.stencils_deferred ? 2 : 3;
  if (!element_split_active(v.ne)) return false;
  if (!auto_mode()) return run_split_now(v.ne, phases, body);
  using Clock = std::chrono::steady_clock;
  const Clock::time_point t0 = Clock::now();
  const bool split = tuner.choose(v.ne) && run_split_now(v.ne, phases, body);
  if (!split) t.internal_forces(v);
  tuner.record(v.ne, split, std::chrono::duration<double, std::nano>(Clock::now() - t0).count());
  return true;
}

bool dynamics(const kernels::KernelTable& t, const kernels::RodKernelView& v, double dt,
              bool consume_external, const kernels::KickDamping* damp) {
  auto body = [&](int, int b, int e) { t.dynamics_part(v, dt, consume_external, damp, b, e); };
  return run_split(v.ne, 1, body);
}

}  // namespace element_split_parts

}  // namespace softkoop::rod
