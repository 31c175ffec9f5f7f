// A fixed set of worker threads with a bounded queue, for CPU-heavy work (fits) that must never
// run on the gRPC callback threads. Submit refuses work when the queue is full instead of
// growing without bound.
#ifndef TIF_SERVER_WORK_POOL_H_
#define TIF_SERVER_WORK_POOL_H_

#include <condition_variable>
#include <deque>
#include <functional>
#include <mutex>
#include <thread>
#include <vector>

#include "absl/base/thread_annotations.h"

namespace tif::server {

class WorkPool {
 public:
  // `nice_increment` > 0 lowers the workers' scheduling priority by that much (Linux nice
  // levels, per thread): work that must yield the core to latency-bound threads, such as the
  // REST event loop that answers health checks while its workers run whole-swarm steps.
  WorkPool(int threads, int max_queued, int nice_increment = 0);
  // Runs every queued task, then joins the threads.
  ~WorkPool();
  WorkPool(const WorkPool&) = delete;
  WorkPool& operator=(const WorkPool&) = delete;

  // False (and the task is dropped) when max_queued tasks are already waiting.
  bool Submit(std::function<void()> task);
  int queued() const;

 private:
  void Run();

  const int max_queued_;
  const int nice_increment_;
  mutable std::mutex mu_;
  std::condition_variable wake_;
  std::deque<std::function<void()>> queue_ ABSL_GUARDED_BY(mu_);
  bool stopping_ ABSL_GUARDED_BY(mu_) = false;
  std::vector<std::thread> threads_;
};

}  // namespace tif::server

#endif  // TIF_SERVER_WORK_POOL_H_
