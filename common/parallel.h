// Fork-join helpers on plain threads (no pool: the callers are coarse, seconds of work each).
// The calling thread does worker 0's share, so `workers` = 1 starts no thread.
#ifndef TIF_COMMON_PARALLEL_H_
#define TIF_COMMON_PARALLEL_H_

#include <algorithm>
#include <thread>
#include <vector>

namespace tif {

// Runs fn(w) for every worker w in [0, workers), concurrently, and waits for all.
template <typename Fn>
void RunOnThreads(int workers, const Fn& fn) {
  std::vector<std::thread> threads;
  for (int w = 1; w < workers; ++w) threads.emplace_back([&fn, w] { fn(w); });
  fn(0);
  for (auto& t : threads) t.join();
}

// Runs fn(i) for i in [0, n) on up to `threads` threads, i assigned round-robin (so which
// thread runs i depends only on i and the thread count).
template <typename Fn>
void ParallelFor(int n, int threads, const Fn& fn) {
  const int workers = std::max(1, std::min(n, threads));
  RunOnThreads(workers, [&](int w) {
    for (int i = w; i < n; i += workers) fn(i);
  });
}

// Runs fn(begin, end) on `workers` contiguous slices of [0, n).
template <typename Fn>
void ParallelRanges(int n, int workers, const Fn& fn) {
  workers = std::max(1, workers);
  RunOnThreads(workers, [&](int w) { fn(n * w / workers, n * (w + 1) / workers); });
}

}  // namespace tif

#endif  // TIF_COMMON_PARALLEL_H_
