#include "common/channel_security.h"

#include <cstdlib>

#include "absl/strings/ascii.h"
#include "absl/strings/str_cat.h"
#include "common/file_io.h"
#include "grpcpp/grpcpp.h"

namespace tif {

absl::StatusOr<std::shared_ptr<grpc::ChannelCredentials>> ChannelCredentialsFor(
    const ChannelSecurity& security) {
  if (!security.enabled()) return grpc::InsecureChannelCredentials();
  if (security.cert_file.empty() != security.key_file.empty()) {
    return absl::InvalidArgumentError(
        "a client certificate needs its key and a key its certificate (--tls_cert with "
        "--tls_key)");
  }
  grpc::SslCredentialsOptions options;
  if (!security.ca_file.empty()) {
    auto roots = ReadFile(security.ca_file);
    if (!roots.ok()) return roots.status();
    options.pem_root_certs = *std::move(roots);
  }
  if (!security.cert_file.empty()) {
    auto cert = ReadFile(security.cert_file);
    if (!cert.ok()) return cert.status();
    auto key = ReadFile(security.key_file);
    if (!key.ok()) return key.status();
    options.pem_cert_chain = *std::move(cert);
    options.pem_private_key = *std::move(key);
  }
  return grpc::SslCredentials(options);
}

absl::StatusOr<std::string> ResolveToken(const std::string& token_file, const std::string& token) {
  if (!token_file.empty() && !token.empty()) {
    return absl::InvalidArgumentError(
        "give the token or a token file (--token or --token_file), not both");
  }
  if (!token.empty()) return token;
  if (!token_file.empty()) {
    auto text = ReadFile(token_file);
    if (!text.ok()) return text.status();
    std::string line = text->substr(0, text->find('\n'));
    line = std::string(absl::StripAsciiWhitespace(line));
    if (line.empty()) {
      return absl::InvalidArgumentError(absl::StrCat("token file '", token_file, "' is empty"));
    }
    return line;
  }
  if (const char* env = std::getenv("TIF_TOKEN"); env != nullptr && *env != '\0') return env;
  return std::string();
}

}  // namespace tif
