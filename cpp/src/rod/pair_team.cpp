// PairTeam (pair_team.hpp).
#include "pair_team.hpp"

#include <chrono>

namespace softkoop::rod {

namespace {

// How long a wait spins before it blocks. A rod step's parts follow each other within a
// microsecond or two, so the hand-overs of a running simulation stay at cache-line latency;
// spinning much longer would take CPU time from other processes on a loaded machine (after a
// wake-up the calling thread does not wait for the worker: it claims the chunks itself).
constexpr std::chrono::microseconds kSpin{20};
// The first part of the wait spins on the CPU (the partner running on the other core answers
// within a microsecond or two), the rest yields the CPU between checks: when the machine's other
// load leaves both threads one core, the partner can only run once this thread steps aside.
constexpr std::chrono::microseconds kBusySpin{2};

inline void cpu_relax() {
#if defined(__x86_64__) || defined(__i386__)
  __builtin_ia32_pause();
#endif
}

constexpr std::uint64_t kClaimedMask = 0xff;

}  // namespace

PairTeam::PairTeam() : worker_([this] { worker_loop(); }) {}

PairTeam::~PairTeam() {
  stop_.store(true, std::memory_order_relaxed);
  // An empty job with an id the worker has not seen.
  claim_.store(static_cast<std::uint64_t>(static_cast<std::uint32_t>(last_id_ + 1)) << 32,
               std::memory_order_seq_cst);
  wake_sleepers();
  worker_.join();
}

void PairTeam::wake_sleepers() {
  // After a seq_cst store: a waiter either sees the stored value in its last check (seq_cst,
  // after announcing itself in sleepers_) or is counted here and woken under the mutex.
  if (sleepers_.load(std::memory_order_seq_cst) > 0) {
    { std::lock_guard<std::mutex> lock(mutex_); }
    wake_.notify_all();
  }
}

template <class Done>
void PairTeam::wait_until(Done done) {
  if (done()) return;
  const auto start = std::chrono::steady_clock::now();
  const auto busy_until = start + kBusySpin, until = start + kSpin;
  bool busy = true;
  for (int i = 1;; ++i) {
    if (busy)
      cpu_relax();
    else
      std::this_thread::yield();
    if (done()) return;
    if (!busy || i % 16 == 0) {
      const auto now = std::chrono::steady_clock::now();
      busy = now < busy_until;
      if (now > until) break;
    }
  }
  sleepers_.fetch_add(1, std::memory_order_seq_cst);
  {
    std::unique_lock<std::mutex> lock(mutex_);
    wake_.wait(lock, done);
  }
  sleepers_.fetch_sub(1, std::memory_order_relaxed);
}

void PairTeam::wait_for(const std::atomic<std::uint64_t>& a, std::uint64_t target) {
  // seq_cst: the last check after announcing a sleeper must see a store made before the
  // storer's wake_sleepers() read sleepers_ (wake_sleepers).
  wait_until([&] { return a.load(std::memory_order_seq_cst) >= target; });
}

void PairTeam::run_chunks(std::uint32_t id, bool worker) {
  for (;;) {
    std::uint64_t v = claim_.load(std::memory_order_acquire);
    std::uint64_t chunk;
    for (;;) {
      if ((v >> 32) != id) return;  // a newer job: this one is finished
      chunk = v & kClaimedMask;
      if (chunk >= ((v >> 8) & kClaimedMask)) return;  // every chunk taken
      if (claim_.compare_exchange_weak(v, v + 1, std::memory_order_acq_rel,
                                       std::memory_order_acquire))
        break;
    }
    const int phase = static_cast<int>(chunk / 2), half = static_cast<int>(chunk % 2);
    wait_for(done_, 2 * static_cast<std::uint64_t>(phase));  // phase − 1 complete
    job_(context_, phase, half);
    if (worker) worker_chunks_.fetch_add(1, std::memory_order_relaxed);
    done_.fetch_add(1, std::memory_order_seq_cst);
    wake_sleepers();
  }
}

bool PairTeam::try_run(Job job, void* context, int phases) {
  if (phases < 1 || phases > kMaxPhases) return false;
  if (busy_.exchange(true, std::memory_order_acquire)) return false;
  job_ = job;
  context_ = context;
  const std::uint64_t total = 2 * static_cast<std::uint64_t>(phases);
  done_.store(0, std::memory_order_relaxed);
  const std::uint32_t id = ++last_id_;  // modulo 2^32
  claim_.store((static_cast<std::uint64_t>(id) << 32) | (total << 8), std::memory_order_seq_cst);
  wake_sleepers();
  run_chunks(id, false);
  wait_for(done_, total);
  jobs_.fetch_add(1, std::memory_order_relaxed);
  chunks_.fetch_add(total, std::memory_order_relaxed);
  busy_.store(false, std::memory_order_release);
  return true;
}

void PairTeam::worker_loop() {
  for (std::uint32_t seen = 0;;) {
    // A new job is a different id, not a larger one: the id wraps after 2^32 jobs.
    wait_until([&] { return (claim_.load(std::memory_order_seq_cst) >> 32) != seen; });
    seen = static_cast<std::uint32_t>(claim_.load(std::memory_order_acquire) >> 32);
    if (stop_.load(std::memory_order_relaxed)) return;
    run_chunks(seen, true);
  }
}

}  // namespace softkoop::rod
