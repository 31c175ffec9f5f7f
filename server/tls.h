// TLS for both transports. With a certificate and key the server speaks TLS only; with a client
// CA as well it requires and verifies client certificates (mutual TLS).
#ifndef TIF_SERVER_TLS_H_
#define TIF_SERVER_TLS_H_

#include <memory>
#include <string>

#include "absl/status/statusor.h"
#include "grpcpp/security/server_credentials.h"

namespace tif::server {

struct TlsOptions {
  std::string cert_file;       // PEM server certificate (chain)
  std::string key_file;        // PEM private key
  std::string client_ca_file;  // PEM CA for client certificates; empty: no client auth
  bool enabled() const { return !cert_file.empty(); }
};

// INVALID_ARGUMENT when only one of cert/key is given; the file's error when one is unreadable.
absl::Status ValidateTlsOptions(const TlsOptions& options);

// Insecure credentials when TLS is off.
absl::StatusOr<std::shared_ptr<grpc::ServerCredentials>> MakeServerCredentials(
    const TlsOptions& options);

}  // namespace tif::server

#endif  // TIF_SERVER_TLS_H_
