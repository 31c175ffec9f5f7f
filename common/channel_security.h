// What every shipped gRPC client (tif-client, tif-health, the load tool) needs to talk to a
// server started with --tls_cert (and --tls_client_ca) and --auth_token_file: channel credentials
// from PEM files, and a bearer token read from a file or the environment rather than given on a
// command line (where `ps` and job specs show it).
#ifndef TIF_COMMON_CHANNEL_SECURITY_H_
#define TIF_COMMON_CHANNEL_SECURITY_H_

#include <memory>
#include <string>

#include "absl/status/statusor.h"
#include "grpcpp/security/credentials.h"

namespace tif {

struct ChannelSecurity {
  std::string ca_file;    // PEM roots that verify the server; TLS when set
  std::string cert_file;  // client certificate for mutual TLS (with key_file)
  std::string key_file;
  bool enabled() const { return !ca_file.empty() || !cert_file.empty(); }
};

// Insecure credentials when `security` is not enabled; TLS (or mutual TLS) otherwise.
// INVALID_ARGUMENT for a certificate without its key (or the reverse), NOT_FOUND (from the file
// read) for a missing file.
absl::StatusOr<std::shared_ptr<grpc::ChannelCredentials>> ChannelCredentialsFor(
    const ChannelSecurity& security);

// The bearer token: the first line of `token_file` when given, else the environment variable
// TIF_TOKEN when set, else `token` (a flag, discouraged). Errors name the file.
absl::StatusOr<std::string> ResolveToken(const std::string& token_file, const std::string& token);

}  // namespace tif

#endif  // TIF_COMMON_CHANNEL_SECURITY_H_
