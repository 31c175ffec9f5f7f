// tif-health: asks a server's standard gRPC health service whether it is SERVING (exit 0) or
// not (exit 1), for container HEALTHCHECKs and scripts (no probe tool is packaged in Debian).
//   tif-health --address 127.0.0.1:50051 [--service ""] [--timeout_s 2]
//              [--tls_ca ca.pem [--tls_cert client.pem --tls_key client.key]]
#include <chrono>
#include <cstdio>
#include <string>

#include "absl/flags/flag.h"
#include "absl/flags/parse.h"
#include "common/channel_security.h"
#include "grpc/health/v1/health.grpc.pb.h"
#include "grpcpp/grpcpp.h"

ABSL_FLAG(std::string, address, "127.0.0.1:50051", "server address");
ABSL_FLAG(std::string, service, "", "service name; empty asks about the whole server");
ABSL_FLAG(double, timeout_s, 2.0, "deadline of the check");
ABSL_FLAG(std::string, tls_ca, "", "PEM CA that verifies the server (a server with --tls_cert)");
ABSL_FLAG(std::string, tls_cert, "", "PEM client certificate (a server with --tls_client_ca)");
ABSL_FLAG(std::string, tls_key, "", "PEM key of --tls_cert");

int main(int argc, char** argv) {
  absl::ParseCommandLine(argc, argv);
  auto credentials = tif::ChannelCredentialsFor(
      {absl::GetFlag(FLAGS_tls_ca), absl::GetFlag(FLAGS_tls_cert), absl::GetFlag(FLAGS_tls_key)});
  if (!credentials.ok()) {
    std::fprintf(stderr, "tif-health: %s\n", credentials.status().ToString().c_str());
    return 1;
  }
  auto channel = grpc::CreateChannel(absl::GetFlag(FLAGS_address), *credentials);
  auto stub = grpc::health::v1::Health::NewStub(channel);
  grpc::ClientContext context;
  context.set_deadline(std::chrono::system_clock::now() +
                       std::chrono::milliseconds(
                           static_cast<int64_t>(1000 * absl::GetFlag(FLAGS_timeout_s))));
  grpc::health::v1::HealthCheckRequest request;
  request.set_service(absl::GetFlag(FLAGS_service));
  grpc::health::v1::HealthCheckResponse response;
  const grpc::Status status = stub->Check(&context, request, &response);
  if (!status.ok()) {
    std::fprintf(stderr, "tif-health: %s: %s\n", absl::GetFlag(FLAGS_address).c_str(),
                 status.error_message().c_str());
    return 1;
  }
  const std::string state =
      grpc::health::v1::HealthCheckResponse::ServingStatus_Name(response.status());
  std::printf("%s\n", state.c_str());
  return response.status() == grpc::health::v1::HealthCheckResponse::SERVING ? 0 : 1;
}
