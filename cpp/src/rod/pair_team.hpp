#pragma once
// Two threads that share one job: the calling thread and one persistent worker, started once and
// kept for the process's life, so that a job costs a hand-over instead of a thread start.
//
// A job is a sequence of phases of two chunks each; chunk (p, h) may start once both chunks of
// phase p − 1 are done. Each chunk runs on whichever thread claims it first, so when the worker
// is not running (descheduled on a loaded machine, or asleep) the calling thread takes every
// chunk itself instead of waiting for it; only a chunk the worker has begun is waited for.
// Waits spin for a short while (a rod's step posts a job every few microseconds) and then
// block, so that an idle worker does not keep a core busy.

#include <atomic>
#include <condition_variable>
#include <cstdint>
#include <mutex>
#include <thread>

namespace softkoop::rod {

class PairTeam {
 public:
  /// One chunk of a job: phase p, half h (0 or 1).
  using Job = void (*)(void* context, int phase, int half);
  static constexpr int kMaxPhases = 8;

  PairTeam();
  ~PairTeam();
  PairTeam(const PairTeam&) = delete;
  PairTeam& operator=(const PairTeam&) = delete;

  /// Run job(context, p, h) for p < phases (1..kMaxPhases), h = 0, 1, phase by phase, on this
  /// thread and the worker; returns once every chunk is done. Returns false, having run
  /// nothing, while another thread holds the team (the caller then does the work alone).
  /// `job` must not throw.
  bool try_run(Job job, void* context, int phases);
  /// Counters since construction (any thread may read them): jobs run, their chunks, and how
  /// many of those the worker ran (the rest ran on the calling threads).
  std::uint64_t jobs() const { return jobs_.load(std::memory_order_relaxed); }
  std::uint64_t chunks() const { return chunks_.load(std::memory_order_relaxed); }
  std::uint64_t worker_chunks() const { return worker_chunks_.load(std::memory_order_relaxed); }

 private:
  // Claim and run chunks of job `id` until none is left.
  void run_chunks(std::uint32_t id, bool worker);
  // Wait until done(): spin, then block on the condition variable (done() must read a watched
  // counter whose stores are followed by wake_sleepers()).
  template <class Done>
  void wait_until(Done done);
  // Wait until a >= target.
  void wait_for(const std::atomic<std::uint64_t>& a, std::uint64_t target);
  // Wake a blocked waiter after a store to a watched counter.
  void wake_sleepers();
  void worker_loop();

  std::atomic<bool> busy_{false};
  // (job id << 32) | (chunks in the job << 8) | chunks claimed, the id 32 bits wide (it wraps
  // after 2^32 jobs, so waiters compare it for a change, never for an order): a thread still
  // looking at an older job fails its claim instead of taking a chunk of the new one.
  alignas(64) std::atomic<std::uint64_t> claim_{0};
  alignas(64) std::atomic<std::uint64_t> done_{0};  // chunks of the current job done
  // Written before the job's claim word is published; read only after a successful claim.
  alignas(64) Job job_ = nullptr;
  void* context_ = nullptr;
  std::uint32_t last_id_ = 0;  // calling side only; wraps modulo 2^32
  std::atomic<bool> stop_{false};
  std::atomic<std::uint64_t> jobs_{0}, chunks_{0}, worker_chunks_{0};
  std::atomic<int> sleepers_{0};
  std::mutex mutex_;
  std::condition_variable wake_;
  std::thread worker_;
};

}  // namespace softkoop::rod
