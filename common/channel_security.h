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

// The bearer token, by the rule the Python package follows too (client/python, resolve_token):
// what the caller gave explicitly, `token` (the --token flag, discouraged: process lists show
// it) or the first line of `token_file` (not both: INVALID_ARGUMENT), else the environment
// variable TIF_TOKEN when set, else none (""). An explicit flag wins because it is meant for
// this run, while TIF_TOKEN is inherited (a shell profile, a container's environment) and may
// be stale or another swarm's: letting it override a flag would turn the flag into a silent
// no-op that fails later as UNAUTHENTICATED. Errors name the file.
absl::StatusOr<std::string> ResolveToken(const std::string& token_file, const std::string& token);

}  // namespace tif

#endif  // TIF_COMMON_CHANNEL_SECURITY_H_
