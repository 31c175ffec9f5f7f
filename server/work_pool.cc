#include "server/work_pool.h"

#include <sys/resource.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>

namespace tif::server {

WorkPool::WorkPool(int threads, int max_queued, int nice_increment)
    : max_queued_(max_queued), nice_increment_(nice_increment) {
  for (int i = 0; i < std::max(1, threads); ++i) threads_.emplace_back([this] { Run(); });
}

WorkPool::~WorkPool() {
  {
    std::lock_guard<std::mutex> lock(mu_);
    stopping_ = true;
  }
  wake_.notify_all();
  for (auto& t : threads_) t.join();
}

bool WorkPool::Submit(std::function<void()> task) {
  {
    std::lock_guard<std::mutex> lock(mu_);
    if (stopping_ || static_cast<int>(queue_.size()) >= max_queued_) return false;
    queue_.push_back(std::move(task));
  }
  wake_.notify_one();
  return true;
}

int WorkPool::queued() const {
  std::lock_guard<std::mutex> lock(mu_);
  return static_cast<int>(queue_.size());
}

void WorkPool::Run() {
  if (nice_increment_ > 0) {
    // Linux applies a thread id's nice level to that thread alone. Raising one's own nice
    // level needs no privilege; if it fails anyway the work runs at the process's priority.
    const pid_t self = gettid();
    errno = 0;
    const int current = getpriority(PRIO_PROCESS, self);
    if (errno == 0) {
      setpriority(PRIO_PROCESS, self, current + std::min(19 - current, nice_increment_));
    }
  }
  while (true) {
    std::function<void()> task;
    {
      std::unique_lock<std::mutex> lock(mu_);
      wake_.wait(lock, [this] { return stopping_ || !queue_.empty(); });
      if (queue_.empty()) return;  // stopping and drained
      task = std::move(queue_.front());
      queue_.pop_front();
    }
    task();
  }
}

}  // namespace tif::server
