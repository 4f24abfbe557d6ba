#pragma once
// A minimal deterministic parallel-for over independent work items.
//
// Work item i always gets the same inputs whatever the thread count, and results are written
// to slot i, so output is bit-identical for any number of threads. Exceptions thrown by a work
// item are captured and the first (lowest index) is rethrown on the calling thread after all
// threads joined; remaining items are skipped once an error occurred.

#include <algorithm>
#include <atomic>
#include <exception>
#include <functional>
#include <mutex>
#include <thread>
#include <vector>

namespace softkoop {

/// Number of threads to use: requested > 0 is taken as is, otherwise hardware concurrency.
inline int resolve_threads(int requested) {
  if (requested > 0) return requested;
  unsigned hw = std::thread::hardware_concurrency();
  return hw == 0 ? 1 : static_cast<int>(hw);
}

/// Run body(i, thread_id) for i in [0, n) on `threads` threads (<= 0: all cores).
/// `on_done` (optional) is called from a worker thread, serialised by a mutex, after each
/// finished item with the number of items finished so far; returning false cancels the items
/// not yet started (used for progress bars and Ctrl-C).
inline void parallel_for(long n, int threads, const std::function<void(long, int)>& body,
                         const std::function<bool(long)>& on_done = nullptr) {
  threads = std::max(1, std::min<int>(resolve_threads(threads), static_cast<int>(std::max(1L, n))));
  std::atomic<long> next{0};
  std::atomic<bool> stop{false};
  std::mutex mu;
  long finished = 0;
  long err_index = -1;
  std::exception_ptr err;
  auto worker = [&](int tid) {
    for (;;) {
      if (stop.load()) return;
      long i = next.fetch_add(1);
      if (i >= n) return;
      try {
        body(i, tid);
      } catch (...) {
        std::lock_guard<std::mutex> lk(mu);
        if (err_index < 0 || i < err_index) {
          err_index = i;
          err = std::current_exception();
        }
        stop.store(true);
        return;
      }
      if (on_done) {
        std::lock_guard<std::mutex> lk(mu);
        ++finished;
        try {
          if (!on_done(finished)) stop.store(true);
        } catch (...) {
          if (!err) err = std::current_exception();
          stop.store(true);
        }
      }
    }
  };
  if (threads == 1) {
    worker(0);
  } else {
    std::vector<std::thread> pool;
    pool.reserve(threads);
    for (int t = 0; t < threads; ++t) pool.emplace_back(worker, t);
    for (auto& th : pool) th.join();
  }
  if (err) std::rethrow_exception(err);
}

}  // namespace softkoop
