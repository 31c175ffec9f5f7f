#include "server/tls.h"

#include "absl/strings/str_cat.h"
#include "common/file_io.h"
#include "grpcpp/security/server_credentials.h"

namespace tif::server {

absl::Status ValidateTlsOptions(const TlsOptions& o) {
  if (o.cert_file.empty() != o.key_file.empty()) {
    return absl::InvalidArgumentError("--tls_cert and --tls_key go together");
  }
  if (!o.client_ca_file.empty() && o.cert_file.empty()) {
    return absl::InvalidArgumentError("--tls_client_ca needs --tls_cert and --tls_key");
  }
  for (const std::string* f : {&o.cert_file, &o.key_file, &o.client_ca_file}) {
    if (f->empty()) continue;
    if (auto contents = ReadFile(*f); !contents.ok()) return contents.status();
  }
  return absl::OkStatus();
}

absl::StatusOr<std::shared_ptr<grpc::ServerCredentials>> MakeServerCredentials(
    const TlsOptions& o) {
  if (auto s = ValidateTlsOptions(o); !s.ok()) return s;
  if (!o.enabled()) return grpc::InsecureServerCredentials();
  auto cert = ReadFile(o.cert_file);
  auto key = ReadFile(o.key_file);
  if (!cert.ok()) return cert.status();
  if (!key.ok()) return key.status();
  grpc::SslServerCredentialsOptions ssl;
  ssl.pem_key_cert_pairs.push_back({*key, *cert});
  if (!o.client_ca_file.empty()) {
    auto ca = ReadFile(o.client_ca_file);
    if (!ca.ok()) return ca.status();
    ssl.pem_root_certs = *ca;
    ssl.client_certificate_request = GRPC_SSL_REQUEST_AND_REQUIRE_CLIENT_CERTIFICATE_AND_VERIFY;
  } else {
    ssl.client_certificate_request = GRPC_SSL_DONT_REQUEST_CLIENT_CERTIFICATE;
  }
  return grpc::SslServerCredentials(ssl);
}

}  // namespace tif::server
