// tif-server as a child process for tests: started with free ports on loopback, its output
// captured, its gRPC port parsed from "listening on 127.0.0.1:<port> (gRPC...)". Killed with
// SIGKILL on destruction unless it was terminated before. Only the process this object started
// is ever signalled.
#ifndef TIF_TESTS_TESTING_SERVER_PROCESS_H_
#define TIF_TESTS_TESTING_SERVER_PROCESS_H_

#include <fcntl.h>
#include <signal.h>
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <regex>
#include <string>
#include <thread>
#include <vector>

#include "gtest/gtest.h"

extern char** environ;

namespace tif::testing {

class ServerProcess {
 public:
  // `data_dir` empty: in memory only. `extra` flags are appended.
  explicit ServerProcess(const std::string& data_dir, std::vector<std::string> extra = {}) {
    int out[2];
    EXPECT_EQ(pipe(out), 0);
    posix_spawn_file_actions_t actions;
    posix_spawn_file_actions_init(&actions);
    posix_spawn_file_actions_adddup2(&actions, out[1], STDOUT_FILENO);
    posix_spawn_file_actions_adddup2(&actions, out[1], STDERR_FILENO);
    posix_spawn_file_actions_addclose(&actions, out[0]);
    // A short grace: with an idle client connection open, gRPC's shutdown waits for the whole
    // grace period, which would make every Terminate() in the tests take 5 s.
    std::vector<std::string> args = {TIF_SERVER_BIN, "--host=127.0.0.1", "--grpc_port=0",
                                      "--http_port=0", "--metrics_port=0",
                                      "--data_dir=" + data_dir, "--shutdown_grace_s=1"};
    args.insert(args.end(), extra.begin(), extra.end());
    std::vector<char*> argv;
    for (auto& a : args) argv.push_back(a.data());
    argv.push_back(nullptr);
    EXPECT_EQ(posix_spawn(&pid_, TIF_SERVER_BIN, &actions, nullptr, argv.data(), environ), 0);
    posix_spawn_file_actions_destroy(&actions);
    close(out[1]);
    fd_ = out[0];
    // Read until the server says it serves (or 20 s pass).
    const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(20);
    while (output_.find("tif-server: serving") == std::string::npos &&
           std::chrono::steady_clock::now() < deadline) {
      char buf[4096];
      const ssize_t n = read(fd_, buf, sizeof(buf));
      if (n <= 0) break;
      output_.append(buf, n);
    }
    std::smatch m;
    if (std::regex_search(output_, m, std::regex(R"(listening on 127\.0\.0\.1:(\d+) \(gRPC)"))) {
      port_ = std::stoi(m[1]);
    }
    if (std::regex_search(output_, m, std::regex(R"(listening on 127\.0\.0\.1:(\d+) \(REST)"))) {
      http_port_ = std::stoi(m[1]);
    }
    if (std::regex_search(output_, m, std::regex(R"(metrics on 127\.0\.0\.1:(\d+)/metrics)"))) {
      metrics_port_ = std::stoi(m[1]);
    }
  }
  ServerProcess(const ServerProcess&) = delete;
  ServerProcess& operator=(const ServerProcess&) = delete;
  ~ServerProcess() {
    Kill();
    if (fd_ >= 0) close(fd_);
  }
  // SIGKILL, and reap: a crash at an arbitrary moment.
  void Kill() {
    if (pid_ > 0) {
      kill(pid_, SIGKILL);
      waitpid(pid_, nullptr, 0);
      pid_ = -1;
    }
  }
  // SIGTERM, then the exit status (or -1 if it did not exit within 15 s).
  int Terminate() {
    kill(pid_, SIGTERM);
    for (int i = 0; i < 150; ++i) {
      int status = 0;
      if (waitpid(pid_, &status, WNOHANG) == pid_) {
        pid_ = -1;
        Drain();
        return WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(100));
    }
    return -1;
  }
  // Reads whatever output is available without blocking.
  void Drain() {
    char buf[4096];
    ssize_t n;
    fcntl(fd_, F_SETFL, O_NONBLOCK);
    while ((n = read(fd_, buf, sizeof(buf))) > 0) output_.append(buf, n);
  }
  pid_t pid() const { return pid_; }
  int port() const { return port_; }
  int http_port() const { return http_port_; }
  int metrics_port() const { return metrics_port_; }
  std::string address() const { return "127.0.0.1:" + std::to_string(port_); }
  const std::string& output() const { return output_; }

 private:
  pid_t pid_ = -1;
  int fd_ = -1;
  int port_ = 0;
  int http_port_ = 0;
  int metrics_port_ = 0;
  std::string output_;
};

}  // namespace tif::testing

#endif  // TIF_TESTS_TESTING_SERVER_PROCESS_H_
