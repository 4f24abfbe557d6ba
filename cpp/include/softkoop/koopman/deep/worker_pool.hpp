#pragma once
// A persistent pool of threads that run the same task body on every thread, once per call.
//
// Training calls the pool several times per minibatch (forward chunks, backward chunks), so
// spawning threads per call (common/parallel.hpp) would cost more than a small network's
// minibatch. The calling thread takes part as thread 0. Exceptions thrown by any thread are
// captured and the one of the lowest thread id is rethrown on the caller after all finished.

#include <condition_variable>
#include <exception>
#include <functional>
#include <mutex>
#include <thread>
#include <vector>

namespace softkoop::koopman::deep {

class WorkerPool {
 public:
  /// `threads` >= 1 workers in total (including the caller).
  explicit WorkerPool(int threads);
  ~WorkerPool();
  WorkerPool(const WorkerPool&) = delete;
  WorkerPool& operator=(const WorkerPool&) = delete;

  int size() const { return static_cast<int>(workers_.size()) + 1; }

  /// Run body(tid) for tid in [0, size()) concurrently and wait for all of them.
  void run(const std::function<void(int)>& body);

 private:
  void loop(int tid);

  std::vector<std::thread> workers_;
  std::mutex mu_;
  std::condition_variable start_cv_, done_cv_;
  const std::function<void(int)>* body_ = nullptr;
  long generation_ = 0;
  int pending_ = 0;
  bool quit_ = false;
  std::vector<std::exception_ptr> errors_;
};

}  // namespace softkoop::koopman::deep
