#include "server/embedded_server.h"

#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <utility>

#include "absl/strings/str_cat.h"

namespace tif::server {
namespace {

absl::StatusOr<std::unique_ptr<ServiceHost>> StartHost() {
  ServiceHostOptions options;
  options.address = "127.0.0.1:0";
  return ServiceHost::Start(std::move(options));
}

std::unique_ptr<ServiceHost> StartHostOrDie() {
  auto host = StartHost();
  if (!host.ok()) {
    std::fprintf(stderr, "the embedded trust service could not start: %s\n",
                 host.status().ToString().c_str());
    std::abort();
  }
  return *std::move(host);
}

}  // namespace

absl::StatusOr<std::unique_ptr<EmbeddedServer>> EmbeddedServer::Start() {
  auto host = StartHost();
  if (!host.ok()) return host.status();
  return std::unique_ptr<EmbeddedServer>(new EmbeddedServer(*std::move(host)));
}

EmbeddedServer::EmbeddedServer() : EmbeddedServer(StartHostOrDie()) {}

EmbeddedServer::EmbeddedServer(std::unique_ptr<ServiceHost> host)
    : host_(std::move(host)), address_(absl::StrCat("127.0.0.1:", host_->port())) {}

EmbeddedServer::~EmbeddedServer() {
  host_->Shutdown(std::chrono::system_clock::time_point::max());  // no deadline: calls finish
}

}  // namespace tif::server
