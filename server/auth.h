// Per-swarm bearer tokens. The token file has one "swarm token" pair a line ('#' comments); the
// swarm "*" grants every swarm (an operator token, also needed to list all swarms). A call on a
// swarm needs "authorization: Bearer <token>" with that swarm's token or the "*" token:
//   no or malformed token            -> UNAUTHENTICATED
//   a token that belongs to no swarm -> UNAUTHENTICATED
//   a valid token of another swarm   -> PERMISSION_DENIED
// Tokens are compared in constant time (every configured token is compared in full, whatever
// matches) and never appear in messages or logs.
#ifndef TIF_SERVER_AUTH_H_
#define TIF_SERVER_AUTH_H_

#include <functional>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"

namespace tif::server {

class AuthPolicy {
 public:
  // INVALID_ARGUMENT naming the line for a malformed file, a bad swarm id or a token shorter than
  // 16 characters.
  static absl::StatusOr<AuthPolicy> Parse(absl::string_view text);

  // `authorization` is the raw header value ("Bearer ..."), empty when absent. `swarm` empty means
  // "every swarm" (listing), which only the "*" token may do.
  absl::Status Authorize(absl::string_view swarm, absl::string_view authorization) const;

  // Who presents `authorization`: "token#<n>" for a configured token (n its first line's
  // entry, never the token), empty for a missing or unknown one, which identifies nobody.
  std::string Identity(absl::string_view authorization) const;

  int num_tokens() const { return static_cast<int>(entries_.size()); }

 private:
  struct Entry {
    std::string swarm;
    std::string token;
  };
  std::vector<Entry> entries_;
};

// What the adapters call: no policy means no authentication. Failures are reported to
// `on_failure` (a metric) with their status, never with the token.
struct AuthGate {
  const AuthPolicy* policy = nullptr;
  std::function<void(const absl::Status&)> on_failure;

  absl::Status Check(absl::string_view swarm, absl::string_view authorization) const {
    if (policy == nullptr) return absl::OkStatus();
    absl::Status s = policy->Authorize(swarm, authorization);
    if (!s.ok() && on_failure) on_failure(s);
    return s;
  }
  // The authenticated identity behind `authorization` (AuthPolicy::Identity); empty without a
  // policy, where a token proves nothing.
  std::string Identity(absl::string_view authorization) const {
    return policy == nullptr ? std::string() : policy->Identity(authorization);
  }
};

// Constant-time equality for equal-length strings; false (after a full pass) otherwise.
bool ConstantTimeEquals(absl::string_view a, absl::string_view b);

}  // namespace tif::server

#endif  // TIF_SERVER_AUTH_H_
