#include "server/auth.h"

#include "absl/strings/ascii.h"
#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_split.h"
#include "absl/strings/strip.h"
#include "server/trust_core.h"

namespace tif::server {

bool ConstantTimeEquals(absl::string_view a, absl::string_view b) {
  // Compare over the longer length so the time depends only on the lengths.
  const size_t n = std::max(a.size(), b.size());
  unsigned char diff = a.size() == b.size() ? 0 : 1;
  for (size_t i = 0; i < n; ++i) {
    const unsigned char x = i < a.size() ? static_cast<unsigned char>(a[i]) : 0;
    const unsigned char y = i < b.size() ? static_cast<unsigned char>(b[i]) : 0;
    diff |= x ^ y;
  }
  return diff == 0;
}

absl::StatusOr<AuthPolicy> AuthPolicy::Parse(absl::string_view text) {
  AuthPolicy policy;
  int line_number = 0;
  for (absl::string_view line : absl::StrSplit(text, '\n')) {
    ++line_number;
    line = absl::StripAsciiWhitespace(line);
    if (line.empty() || line.front() == '#') continue;
    std::vector<absl::string_view> fields = absl::StrSplit(line, ' ', absl::SkipWhitespace());
    if (fields.size() != 2) {
      return absl::InvalidArgumentError(absl::StrCat("token file line ", line_number,
                                                     ": expected 'swarm token', got ",
                                                     fields.size(), " fields"));
    }
    const std::string swarm(fields[0]);
    if (swarm != "*") {
      if (auto s = ValidateId(swarm, absl::StrCat("token file line ", line_number, " swarm"));
          !s.ok()) {
        return s;
      }
    }
    if (fields[1].size() < 16) {
      return absl::InvalidArgumentError(absl::StrCat("token file line ", line_number,
                                                     ": tokens must have at least 16 characters"));
    }
    policy.entries_.push_back({swarm, std::string(fields[1])});
  }
  if (policy.entries_.empty()) {
    return absl::InvalidArgumentError("token file holds no tokens");
  }
  return policy;
}

namespace {

// The token of "<scheme> <token>" when the scheme is Bearer (case-insensitive, RFC 7235
// section 2.1; one or more spaces follow it); false otherwise.
bool BearerToken(absl::string_view authorization, absl::string_view& token) {
  const size_t space = authorization.find(' ');
  if (space == absl::string_view::npos ||
      !absl::EqualsIgnoreCase(authorization.substr(0, space), "bearer")) {
    return false;
  }
  token = absl::StripAsciiWhitespace(authorization.substr(space + 1));
  return true;
}

}  // namespace

std::string AuthPolicy::Identity(absl::string_view authorization) const {
  absl::string_view token;
  if (!BearerToken(authorization, token)) return "";
  int found = -1;
  for (size_t i = 0; i < entries_.size(); ++i) {  // every entry, always, as in Authorize
    if (ConstantTimeEquals(entries_[i].token, token) && found < 0) found = static_cast<int>(i);
  }
  // Entries that share a token are one identity: the first entry with it names them.
  return found < 0 ? "" : absl::StrCat("token#", found);
}

absl::Status AuthPolicy::Authorize(absl::string_view swarm,
                                   absl::string_view authorization) const {
  absl::string_view token;
  if (!BearerToken(authorization, token)) {
    return absl::UnauthenticatedError(
        "missing bearer token: send 'authorization: Bearer <token>'");
  }
  bool known = false, allowed = false;
  for (const Entry& e : entries_) {  // every entry, always: no early exit on a match
    const bool match = ConstantTimeEquals(e.token, token);
    known |= match;
    allowed |= match && (e.swarm == "*" || (!swarm.empty() && e.swarm == swarm));
  }
  if (!known) return absl::UnauthenticatedError("the bearer token is not valid");
  if (!allowed) {
    return absl::PermissionDeniedError(
        swarm.empty() ? std::string("listing every swarm needs the operator token")
                      : absl::StrCat("the bearer token does not grant swarm '", swarm, "'"));
  }
  return absl::OkStatus();
}

}  // namespace tif::server
