// A child process with its stdout and stderr captured through a pipe: for tools and tests that
// run tif-server. Only the process this object started is ever signalled.
#ifndef TIF_COMMON_CHILD_PROCESS_H_
#define TIF_COMMON_CHILD_PROCESS_H_

#include <sys/types.h>

#include <chrono>
#include <string>
#include <vector>

#include "absl/status/statusor.h"

namespace tif {

// Resident memory of process `pid` in bytes, from /proc; 0 when it is not running.
int64_t ResidentBytesOf(pid_t pid);

class ChildProcess {
 public:
  // Starts argv[0] with the arguments; UNAVAILABLE when it cannot be started.
  static absl::StatusOr<ChildProcess> Start(const std::vector<std::string>& argv);
  ChildProcess(ChildProcess&& other) noexcept;
  ChildProcess& operator=(ChildProcess&& other) noexcept;
  ChildProcess(const ChildProcess&) = delete;
  ChildProcess& operator=(const ChildProcess&) = delete;
  ~ChildProcess();  // SIGKILL and reap if still running

  // Reads output until it contains `text` or `timeout` passes (or the child closes its output);
  // true when found.
  bool WaitForOutput(const std::string& text, std::chrono::milliseconds timeout);
  // Reads whatever output is available without blocking.
  void Drain();
  const std::string& output() const { return output_; }

  // SIGKILL and reap.
  void Kill();
  // SIGTERM, then the exit status (128 + signal when killed), or -1 when it did not exit in
  // `timeout` (it is then still running).
  int Terminate(std::chrono::milliseconds timeout);
  pid_t pid() const { return pid_; }
  // Resident memory in bytes from /proc, 0 when not running.
  int64_t ResidentBytes() const;

 private:
  ChildProcess(pid_t pid, int fd) : pid_(pid), fd_(fd) {}
  pid_t pid_ = -1;
  int fd_ = -1;
  std::string output_;
};

}  // namespace tif

#endif  // TIF_COMMON_CHILD_PROCESS_H_
