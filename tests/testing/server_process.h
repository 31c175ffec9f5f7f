// tif-server as a child process for tests: started with free ports on loopback, its output
// captured, its ports parsed from what it prints ("listening on 127.0.0.1:<port> (gRPC...)").
// Killed with SIGKILL on destruction unless it was terminated before.
#ifndef TIF_TESTS_TESTING_SERVER_PROCESS_H_
#define TIF_TESTS_TESTING_SERVER_PROCESS_H_

#include <signal.h>

#include <chrono>
#include <optional>
#include <regex>
#include <string>
#include <vector>

#include "common/child_process.h"
#include "gtest/gtest.h"

namespace tif::testing {

class ServerProcess {
 public:
  // `data_dir` empty: in memory only. `extra` flags are appended (and win over the defaults).
  explicit ServerProcess(const std::string& data_dir, std::vector<std::string> extra = {}) {
    // A short grace: a test that ends with a stream still open would wait out the default 5 s.
    std::vector<std::string> args = {TIF_SERVER_BIN, "--host=127.0.0.1", "--grpc_port=0",
                                      "--http_port=0", "--metrics_port=0",
                                      "--data_dir=" + data_dir, "--shutdown_grace_s=1"};
    args.insert(args.end(), extra.begin(), extra.end());
    auto child = ChildProcess::Start(args);
    EXPECT_TRUE(child.ok()) << child.status();
    if (!child.ok()) return;
    child_.emplace(*std::move(child));
    child_->WaitForOutput("tif-server: serving", std::chrono::seconds(20));
    port_ = PortAfter(R"(listening on 127\.0\.0\.1:(\d+) \(gRPC)");
    http_port_ = PortAfter(R"(listening on 127\.0\.0\.1:(\d+) \(REST)");
    metrics_port_ = PortAfter(R"(metrics on 127\.0\.0\.1:(\d+)/metrics)");
  }

  // SIGKILL, and reap: a crash at an arbitrary moment.
  void Kill() {
    if (child_) child_->Kill();
  }
  // SIGTERM, then the exit status (or -1 if it did not exit within 15 s).
  int Terminate() { return child_ ? child_->Terminate(std::chrono::seconds(15)) : -1; }
  void Drain() {
    if (child_) child_->Drain();
  }
  // Sends `signal` and returns at once.
  void Signal(int signal) {
    if (child_) ::kill(child_->pid(), signal);
  }
  // Reads the output until it holds `text` (true) or the server closes it.
  bool WaitForOutput(const std::string& text) {
    return child_ && child_->WaitForOutput(text, std::chrono::seconds(20));
  }
  pid_t pid() const { return child_ ? child_->pid() : -1; }
  int port() const { return port_; }
  int http_port() const { return http_port_; }
  int metrics_port() const { return metrics_port_; }
  std::string address() const { return "127.0.0.1:" + std::to_string(port_); }
  const std::string& output() const {
    static const std::string none;
    return child_ ? child_->output() : none;
  }

 private:
  int PortAfter(const char* pattern) const {
    std::smatch m;
    return std::regex_search(output(), m, std::regex(pattern)) ? std::stoi(m[1]) : 0;
  }

  std::optional<ChildProcess> child_;
  int port_ = 0;
  int http_port_ = 0;
  int metrics_port_ = 0;
};

}  // namespace tif::testing

#endif  // TIF_TESTS_TESTING_SERVER_PROCESS_H_
