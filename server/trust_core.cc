#include "server/trust_core.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <limits>

#include "absl/strings/escaping.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_split.h"
#include "proto/convert.h"
#include "proto/rpc_status.h"

namespace tif::server {

using convert::FrameFromProto;
using convert::SpecFromProto;
using convert::SpecToProto;
using rpc::WithContext;

namespace {

std::string Name(const std::string& swarm, const std::string& agent) {
  return absl::StrCat("swarms/", swarm, "/agents/", agent);
}

// Every score and trust the API returns is finite: JSON has no infinities (protobuf's mapping
// writes the string "-Infinity" where a client expects a number), and clients compare scores.
// Scores are clamped here, where both transports' verdicts are made, rather than inputs refused
// at validation: a message of huge finite values is what a compromised sender transmits, the
// request must still get its verdicts (and, for Filter, the other senders' values), and whether
// a value overflows depends on the detector (features square and difference values, the scaler
// divides them), so no input bound would be both safe and not too strict. An overflowed score
// (-inf, or NaN from inf - inf) means "far from normal": it becomes the lowest double, and the
// engine has already judged such a message untrusted (a NaN or -inf score never passes a
// threshold).
double FiniteScore(double score) {
  if (std::isnan(score)) return std::numeric_limits<double>::lowest();
  return std::clamp(score, std::numeric_limits<double>::lowest(),
                    std::numeric_limits<double>::max());
}

double FiniteTrust(double trust, bool trusted) {
  if (std::isnan(trust)) return trusted ? 1.0 : 0.0;
  return std::clamp(trust, 0.0, 1.0);
}

void VerdictToProto(const MessageVerdict& v, bool with_values, tif::v1::MessageVerdict* out) {
  out->set_sender(v.sender);
  out->set_score(FiniteScore(v.score));
  out->set_trust(FiniteTrust(v.trust, v.trusted));
  out->set_trusted(v.trusted);
  out->set_recovered(v.recovered);
  out->set_withheld(v.withheld);
  out->set_missing(v.missing);
  if (with_values) {
    out->mutable_values()->Reserve(static_cast<int>(v.output.size()));
    for (Eigen::Index i = 0; i < v.output.size(); ++i) out->add_values(v.output(i));
  }
}

// Unique locks on every slot's mutex, taken in one global order (by address) so that concurrent
// multi-agent requests cannot deadlock.
template <typename SlotPtr>
std::vector<std::unique_lock<std::shared_mutex>> LockInAddressOrder(
    const std::vector<SlotPtr>& slots) {
  std::vector<size_t> lock_order(slots.size());
  for (size_t i = 0; i < slots.size(); ++i) lock_order[i] = i;
  std::sort(lock_order.begin(), lock_order.end(), [&](size_t a, size_t b) {
    return std::less<const void*>()(slots[a].get(), slots[b].get());
  });
  std::vector<std::unique_lock<std::shared_mutex>> locks;
  locks.reserve(slots.size());
  for (size_t i : lock_order) locks.emplace_back(slots[i]->mu);
  return locks;
}

void AgentResultToProto(const std::string& agent, const FrameVerdict& verdict, bool with_values,
                        tif::v1::AgentVerdicts* result) {
  result->set_agent(agent);
  result->set_step(verdict.step);
  for (const auto& v : verdict.messages) VerdictToProto(v, with_values, result->add_verdicts());
  for (const auto& v : verdict.absent) VerdictToProto(v, with_values, result->add_absent());
  result->set_condition_scale(verdict.condition_scale);
}

}  // namespace

namespace {

// The configured limits on one frame (RESOURCE_EXHAUSTED) and sender ids that cannot be agent
// indices (INVALID_ARGUMENT); the engine checks everything else about a frame.
absl::Status CheckFrameLimits(const tif::v1::Frame& frame, const Limits& limits,
                              const char* what) {
  if (frame.messages_size() > limits.max_senders) {
    return rpc::WithQuotaFailure(
        absl::ResourceExhaustedError(absl::StrCat(what, " has ", frame.messages_size(),
                                                  " messages, the server's limit is ",
                                                  limits.max_senders)),
        "max_senders");
  }
  for (const auto& m : frame.messages()) {
    if (m.sender() < 0) {
      return rpc::InvalidField(
          "frame.messages.sender", absl::StrCat(what, " has a message from sender ", m.sender(),
                                                "; sender ids are agent indices, 0 or more"));
    }
    if (m.values_size() > limits.max_message_values) {
      return rpc::WithQuotaFailure(
          absl::ResourceExhaustedError(absl::StrCat(
              what, ": the message from sender ", m.sender(), " has ", m.values_size(),
              " values, the server's limit is ", limits.max_message_values)),
          "max_message_values");
    }
  }
  if (frame.own_size() > limits.max_message_values) {
    return rpc::WithQuotaFailure(
        absl::ResourceExhaustedError(absl::StrCat(what, ": the own state has ",
                                                  frame.own_size(), " values, the server's "
                                                  "limit is ", limits.max_message_values)),
        "max_message_values");
  }
  return absl::OkStatus();
}

}  // namespace

absl::Status ValidateId(const std::string& id, const std::string& field) {
  if (id.empty() || id.size() > 128) {
    return rpc::InvalidField(field,
                             absl::StrCat(field, " has ", id.size(), " characters, expected 1..128"));
  }
  for (char c : id) {
    const bool ok = (c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') || (c >= '0' && c <= '9') ||
                    c == '_' || c == '-' || c == '.';
    if (!ok) {
      return rpc::InvalidField(
          // Escaped: the id may be arbitrary bytes, and errors must stay valid UTF-8 text.
          field, absl::StrCat(field, " '", absl::CHexEscape(id.substr(0, 64)),
                              "' has a character outside [A-Za-z0-9_.-]"));
    }
  }
  if (id == "." || id == "..") {
    return rpc::InvalidField(field, absl::StrCat(field, " may not be '.' or '..'"));
  }
  return absl::OkStatus();
}

absl::Status ResolveAgentName(std::string* name, std::string* swarm, std::string* agent) {
  if (name->empty()) {
    if (swarm->empty() && agent->empty()) {
      return rpc::InvalidField("name", "name is required: swarms/{swarm}/agents/{agent}");
    }
    *name = Name(*swarm, *agent);
    return absl::OkStatus();
  }
  const std::vector<std::string> parts = absl::StrSplit(*name, '/');
  if (parts.size() != 4 || parts[0] != "swarms" || parts[2] != "agents") {
    return rpc::InvalidField(
        "name", absl::StrCat("name '", absl::CHexEscape(name->substr(0, 300)),
                             "' is not of the form swarms/{swarm}/agents/{agent}"));
  }
  if ((!swarm->empty() && *swarm != parts[1]) || (!agent->empty() && *agent != parts[3])) {
    return rpc::InvalidField("name", absl::StrCat("name ", absl::CHexEscape(*name),
                                                  " disagrees with swarm '",
                                                  absl::CHexEscape(*swarm), "' and agent '",
                                                  absl::CHexEscape(*agent), "'"));
  }
  *swarm = parts[1];
  *agent = parts[3];
  return absl::OkStatus();
}

absl::Status ResolveParent(tif::v1::ListDetectorsRequest& r) {
  if (r.parent().empty() || r.parent() == "swarms/-") {
    r.set_parent(r.swarm().empty() ? "" : absl::StrCat("swarms/", r.swarm()));
    return absl::OkStatus();
  }
  const std::vector<std::string> parts = absl::StrSplit(r.parent(), '/');
  if (parts.size() != 2 || parts[0] != "swarms" || parts[1].empty()) {
    return rpc::InvalidField(
        "parent", absl::StrCat("parent '", absl::CHexEscape(r.parent().substr(0, 300)),
                               "' is not of the form swarms/{swarm} (or swarms/- for all)"));
  }
  if (!r.swarm().empty() && r.swarm() != parts[1]) {
    return rpc::InvalidField("parent", "parent and swarm name different swarms");
  }
  r.set_swarm(parts[1]);
  return absl::OkStatus();
}

absl::Status FitSession::Add(const tif::v1::FitRequest& request) {
  if (request.has_header()) {
    if (has_header_) return rpc::InvalidField("header", "Fit stream has a second header");
    const auto& h = request.header();
    if (auto s = ValidateId(h.swarm(), "header.swarm"); !s.ok()) return s;
    if (auto s = ValidateId(h.agent(), "header.agent"); !s.ok()) return s;
    if (h.spec().schema().message_size() > limits_.max_message_values) {
      return rpc::WithQuotaFailure(
          absl::ResourceExhaustedError(absl::StrCat(
              "spec.schema.message_size is ", h.spec().schema().message_size(),
              ", the server's limit is ", limits_.max_message_values)),
          "max_message_values");
    }
    auto spec = SpecFromProto(h.spec());
    if (!spec.ok()) return rpc::WithContext(spec.status(), "header");
    header_ = h;
    spec_ = *spec;
    has_header_ = true;
    return absl::OkStatus();
  }
  if (!request.has_frame()) {
    return rpc::InvalidField("item", "Fit request carries neither header nor frame");
  }
  if (!has_header_) {
    return rpc::InvalidField("header",
                             "Fit stream must start with a header, got a frame first");
  }
  const auto& bf = request.frame();
  if (auto s = CheckFrameLimits(bf.frame(), limits_, "baseline frame"); !s.ok()) return s;
  vectors_ += bf.frame().messages_size();
  if (vectors_ > limits_.max_baseline_vectors) {
    return rpc::WithQuotaFailure(
        absl::ResourceExhaustedError(absl::StrCat("baseline exceeds ",
                                                  limits_.max_baseline_vectors,
                                                  " message vectors (the server's limit)")),
        "max_baseline_vectors");
  }
  std::vector<Episode>& episodes = bf.calibration() ? calibration_ : baseline_;
  auto [it, inserted] = episode_index_.try_emplace({bf.calibration(), bf.episode()}, episodes.size());
  if (inserted) episodes.emplace_back();
  Episode& episode = episodes[it->second];
  Frame frame = FrameFromProto(bf.frame());
  if (!episode.empty() && frame.step <= episode.back().step) {
    return rpc::InvalidField("frame.frame.step",
                             absl::StrCat("baseline episode ", bf.episode(), ": step ", frame.step,
                                          " does not follow step ", episode.back().step));
  }
  episode.push_back(std::move(frame));
  return absl::OkStatus();
}

absl::Status FitSession::Finish() {
  if (!has_header_) return rpc::InvalidField("header", "Fit stream ended without a header");
  if (baseline_.empty()) {
    return rpc::InvalidField("frame", "Fit stream has no baseline frames: nothing to fit on");
  }
  return absl::OkStatus();
}

void TrustCore::Observe(const std::string& swarm, const FrameVerdict& verdict,
                        RecoveryMethod method,
                        std::chrono::steady_clock::time_point started) const {
  if (observer_ == nullptr) return;
  CoreObserver::VerdictCounts counts;
  for (const auto& v : verdict.messages) {
    (v.trusted ? counts.trusted : counts.untrusted) += 1;
    counts.recovered += v.recovered ? 1 : 0;
  }
  counts.missing = static_cast<int>(verdict.absent.size());
  counts.condition_scale = verdict.condition_scale;
  observer_->OnVerdicts(
      swarm, counts, RecoveryMethodName(method),
      std::chrono::duration<double>(std::chrono::steady_clock::now() - started).count());
}

void TrustCore::ObserveCount() const {
  if (observer_ != nullptr) observer_->OnDetectorCount(num_agents());
}

absl::StatusOr<TrustCore::FittedModel> TrustCore::FitModel(FitSession& session) const {
  if (auto s = session.Finish(); !s.ok()) return s;
  const auto started = std::chrono::steady_clock::now();
  auto model = FilterModel::Fit(session.baseline(), session.spec(), session.calibration());
  if (!model.ok()) return model.status();
  const double seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - started).count();
  if (observer_ != nullptr) observer_->OnFit(seconds);
  return FittedModel{session.header().swarm(), session.header().agent(), *std::move(model),
                     seconds,
                     {static_cast<int>(session.baseline().size()),
                      static_cast<int>(session.calibration().size())}};
}

absl::StatusOr<tif::v1::Detector> TrustCore::Fit(FitSession& session) {
  auto fitted = FitModel(session);
  if (!fitted.ok()) return fitted.status();
  return Install(fitted->swarm, fitted->agent, std::move(fitted->model), fitted->fit_seconds, 0,
                 fitted->episodes);
}

tif::v1::Detector DescribeModel(const std::string& swarm, const std::string& agent,
                                const FilterModel& model, double fit_seconds,
                                FitEpisodes episodes) {
  tif::v1::Detector d;
  d.set_name(Name(swarm, agent));
  d.set_swarm(swarm);
  d.set_agent(agent);
  *d.mutable_spec() = SpecToProto(model.spec());
  d.set_baseline_vectors(model.fit_vectors());
  d.set_calibration_vectors(model.calibration_vectors());
  d.set_feature_dimension(model.feature_dimension());
  d.set_threshold(model.threshold());
  d.set_fit_seconds(fit_seconds);
  d.set_senders_per_frame(model.num_senders());
  d.set_baseline_episodes(episodes.baseline);
  d.set_calibration_episodes(episodes.calibration);
  return d;
}

absl::StatusOr<tif::v1::Detector> TrustCore::Install(const std::string& swarm,
                                                     const std::string& agent,
                                                     std::shared_ptr<const FilterModel> model,
                                                     double fit_seconds, uint64_t generation,
                                                     FitEpisodes episodes) {
  if (auto s = ValidateId(swarm, "swarm"); !s.ok()) return s;
  if (auto s = ValidateId(agent, "agent"); !s.ok()) return s;
  tif::v1::Detector d = DescribeModel(swarm, agent, *model, fit_seconds, episodes);
  // A new slot is complete before it is published in the map: a call that finds it must find
  // its filter. (Publishing an empty slot and filling it afterwards would let a concurrent call
  // on a freshly fitted agent dereference a null filter.)
  auto fresh = std::make_shared<Slot>();
  std::shared_ptr<Slot> existing;
  {
    std::lock_guard<std::mutex> lock(mu_);
    if (generation == 0) generation = next_generation_++;
    next_generation_ = std::max(next_generation_, generation + 1);
    d.set_generation(generation);
    auto it = slots_.find({swarm, agent});
    if (it == slots_.end()) {
      if (static_cast<int>(slots_.size()) >= limits_.max_agents) {
        return rpc::WithQuotaFailure(
            absl::ResourceExhaustedError(absl::StrCat("the server already hosts ", slots_.size(),
                                                      " agents (its limit); delete one first")),
            "max_agents");
      }
      {
        std::unique_lock<std::shared_mutex> slot_lock(fresh->mu);
        fresh->filter = std::make_unique<AgentFilter>(model);
        fresh->detector = d;
      }
      slots_.emplace(Key{swarm, agent}, fresh);
      deleted_.erase(Key{swarm, agent});
    } else {
      existing = it->second;
    }
  }
  if (existing != nullptr) {
    std::unique_lock<std::shared_mutex> lock(existing->mu);
    existing->filter->set_model(std::move(model));
    existing->detector = d;
  }
  ObserveCount();
  return d;
}

uint64_t TrustCore::ReserveGeneration() {
  std::lock_guard<std::mutex> lock(mu_);
  return next_generation_++;
}

absl::StatusOr<std::shared_ptr<TrustCore::Slot>> TrustCore::Find(const std::string& swarm,
                                                                 const std::string& agent) const {
  if (auto s = ValidateId(swarm, "swarm"); !s.ok()) return s;
  if (auto s = ValidateId(agent, "agent"); !s.ok()) return s;
  std::lock_guard<std::mutex> lock(mu_);
  auto it = slots_.find({swarm, agent});
  if (it == slots_.end()) {
    if (deleted_.count({swarm, agent})) {
      return rpc::WithResourceInfo(
          absl::FailedPreconditionError(absl::StrCat(
              Name(swarm, agent), " has no fitted detector (it was deleted); call Fit first")),
          Name(swarm, agent));
    }
    return rpc::WithResourceInfo(
        absl::NotFoundError(absl::StrCat(Name(swarm, agent), " is unknown: no detector was "
                                         "ever fitted for it")),
        Name(swarm, agent));
  }
  return it->second;
}

absl::Status TrustCore::CheckFrame(const tif::v1::Frame& frame) const {
  return CheckFrameLimits(frame, limits_, "frame");
}

absl::StatusOr<tif::v1::ScoreResponse> TrustCore::Score(const tif::v1::ScoreRequest& r) const {
  if (auto s = CheckFrame(r.frame()); !s.ok()) return s;
  auto slot = Find(r.swarm(), r.agent());
  if (!slot.ok()) return slot.status();
  const auto started = std::chrono::steady_clock::now();
  const Frame frame = FrameFromProto(r.frame());
  std::shared_lock<std::shared_mutex> lock((*slot)->mu);
  auto verdict = (*slot)->filter->Score(frame);
  if (!verdict.ok()) return WithContext(verdict.status(), Name(r.swarm(), r.agent()));
  Observe(r.swarm(), *verdict, (*slot)->filter->recovery(), started);
  tif::v1::ScoreResponse out;
  out.set_step(verdict->step);
  for (const auto& v : verdict->messages) VerdictToProto(v, false, out.add_verdicts());
  for (const auto& v : verdict->absent) VerdictToProto(v, false, out.add_absent());
  out.set_condition_scale(verdict->condition_scale);
  return out;
}

absl::StatusOr<tif::v1::FilterResponse> TrustCore::Filter(const tif::v1::FilterRequest& r) {
  if (auto s = CheckFrame(r.frame()); !s.ok()) return s;
  auto slot = Find(r.swarm(), r.agent());
  if (!slot.ok()) return slot.status();
  const auto started = std::chrono::steady_clock::now();
  const Frame frame = FrameFromProto(r.frame());
  std::unique_lock<std::shared_mutex> lock((*slot)->mu);
  auto verdict = (*slot)->filter->Filter(frame);
  if (!verdict.ok()) return WithContext(verdict.status(), Name(r.swarm(), r.agent()));
  Observe(r.swarm(), *verdict, (*slot)->filter->recovery(), started);
  tif::v1::FilterResponse out;
  out.set_step(verdict->step);
  for (const auto& v : verdict->messages) VerdictToProto(v, true, out.add_verdicts());
  for (const auto& v : verdict->absent) VerdictToProto(v, true, out.add_absent());
  out.set_condition_scale(verdict->condition_scale);
  return out;
}

absl::StatusOr<tif::v1::StreamFilterResponse> TrustCore::StreamStep(
    const tif::v1::StreamFilterRequest& r) {
  if (r.frames_size() > limits_.max_frames_per_request) {
    return rpc::WithQuotaFailure(
        absl::ResourceExhaustedError(absl::StrCat("stream request has ", r.frames_size(),
                                                  " agent frames, the limit is ",
                                                  limits_.max_frames_per_request)),
        "max_frames_per_request");
  }
  // All or nothing: every agent's slot is locked (in one global order, so concurrent requests
  // cannot deadlock) for the whole request, everything is validated, and only then is any
  // state changed. Nothing another call does can come between the check and the change.
  std::vector<std::shared_ptr<Slot>> slots;
  std::vector<Frame> frames;
  std::set<std::string> agents;
  for (int i = 0; i < r.frames_size(); ++i) {
    const auto& af = r.frames(i);
    if (!agents.insert(af.agent()).second) {
      return rpc::InvalidField(
          absl::StrCat("frames[", i, "].agent"),
          absl::StrCat("stream request names agent '", absl::CHexEscape(af.agent().substr(0, 64)),
                       "' twice; send one frame per agent and step"));
    }
    if (auto s = CheckFrame(af.frame()); !s.ok()) return WithContext(s, af.agent());
    auto slot = Find(r.swarm(), af.agent());
    if (!slot.ok()) return slot.status();
    frames.push_back(FrameFromProto(af.frame()));
    slots.push_back(*std::move(slot));
  }
  const std::vector<std::unique_lock<std::shared_mutex>> locks = LockInAddressOrder(slots);
  for (size_t i = 0; i < slots.size(); ++i) {
    const std::string name = Name(r.swarm(), r.frames(static_cast<int>(i)).agent());
    // A reset comes first, so then only the layout can be wrong.
    const absl::Status s = r.reset() ? slots[i]->filter->model()->ValidateFrame(frames[i])
                                     : slots[i]->filter->CheckFrame(frames[i]);
    if (!s.ok()) {
      return s.code() == absl::StatusCode::kFailedPrecondition
                 ? absl::FailedPreconditionError(absl::StrCat(
                       name, ": ", s.message(), " (or send reset=true at an episode start)"))
                 : WithContext(s, name);
    }
  }
  tif::v1::StreamFilterResponse out;
  for (size_t i = 0; i < slots.size(); ++i) {
    const std::string& agent = r.frames(static_cast<int>(i)).agent();
    const auto started = std::chrono::steady_clock::now();
    if (r.reset()) slots[i]->filter->Reset();
    auto verdict = r.score_only() ? slots[i]->filter->Score(frames[i])
                                  : slots[i]->filter->Filter(frames[i]);
    if (!verdict.ok()) {
      // Everything Filter checks was checked above under the same locks.
      return absl::InternalError(absl::StrCat(Name(r.swarm(), agent), ": validated frame failed: ",
                                              verdict.status().ToString()));
    }
    Observe(r.swarm(), *verdict, slots[i]->filter->recovery(), started);
    AgentResultToProto(agent, *verdict, !r.score_only(), out.add_results());
  }
  return out;
}

absl::StatusOr<tif::v1::Detector> TrustCore::GetDetector(
    const tif::v1::GetDetectorRequest& request) const {
  tif::v1::GetDetectorRequest r = request;
  if (auto s = ResolveTarget(r); !s.ok()) return s;
  auto slot = Find(r.swarm(), r.agent());
  if (!slot.ok()) return slot.status();
  std::shared_lock<std::shared_mutex> lock((*slot)->mu);
  return (*slot)->detector;
}

namespace {

// A page token: where the page before ended, and the listing it belongs to (so a token is not
// taken for another parent's). Web-safe base64 of "1\n<swarm filter>\n<swarm>\n<agent>".
std::string PageToken(const std::string& filter, const std::string& swarm,
                      const std::string& agent) {
  return absl::WebSafeBase64Escape(absl::StrCat("1\n", filter, "\n", swarm, "\n", agent));
}

}  // namespace

absl::StatusOr<tif::v1::ListDetectorsResponse> TrustCore::ListDetectors(
    const tif::v1::ListDetectorsRequest& request) const {
  tif::v1::ListDetectorsRequest r = request;
  if (auto s = ResolveParent(r); !s.ok()) return s;
  if (!r.swarm().empty()) {
    if (auto s = ValidateId(r.swarm(), "parent"); !s.ok()) return s;
  }
  if (r.page_size() < 0) {
    return rpc::InvalidField("page_size", absl::StrCat("page_size is ", r.page_size(),
                                                       ", expected 0 (the default) or more"));
  }
  const int page_size = r.page_size() == 0 ? kMaxPageSize : std::min(r.page_size(), kMaxPageSize);
  Key after;
  bool has_after = false;
  if (!r.page_token().empty()) {
    std::string decoded;
    std::vector<std::string> parts;
    if (absl::WebSafeBase64Unescape(r.page_token(), &decoded)) {
      parts = absl::StrSplit(decoded, '\n');
    }
    if (parts.size() != 4 || parts[0] != "1") {
      return rpc::InvalidField("page_token",
                               "page_token is not one this server gave (pass next_page_token "
                               "unchanged)");
    }
    if (parts[1] != r.swarm()) {
      return rpc::InvalidField("page_token",
                               "page_token belongs to a listing of another parent; list with "
                               "the parent it came from");
    }
    after = {parts[2], parts[3]};
    has_after = true;
  }
  std::vector<std::shared_ptr<Slot>> slots;
  bool more = false;
  {
    std::lock_guard<std::mutex> lock(mu_);
    auto it = has_after ? slots_.upper_bound(after) : slots_.begin();
    for (; it != slots_.end(); ++it) {
      if (!r.swarm().empty() && it->first.first != r.swarm()) {
        if (it->first.first > r.swarm()) break;  // past the swarm in name order
        continue;
      }
      if (static_cast<int>(slots.size()) == page_size) {
        more = true;
        break;
      }
      slots.push_back(it->second);
    }
  }
  tif::v1::ListDetectorsResponse out;
  for (const auto& slot : slots) {
    std::shared_lock<std::shared_mutex> lock(slot->mu);
    *out.add_detectors() = slot->detector;
  }
  if (more) {
    const auto& last = out.detectors(out.detectors_size() - 1);
    out.set_next_page_token(PageToken(r.swarm(), last.swarm(), last.agent()));
  }
  return out;
}

absl::Status TrustCore::DeleteDetector(const tif::v1::DeleteDetectorRequest& request) {
  tif::v1::DeleteDetectorRequest r = request;
  if (auto s = ResolveTarget(r); !s.ok()) return s;
  if (auto s = ValidateId(r.swarm(), "swarm"); !s.ok()) return s;
  if (auto s = ValidateId(r.agent(), "agent"); !s.ok()) return s;
  {
    std::lock_guard<std::mutex> lock(mu_);
    if (slots_.erase({r.swarm(), r.agent()}) == 0) {
      return rpc::WithResourceInfo(
          absl::NotFoundError(absl::StrCat(Name(r.swarm(), r.agent()), " has no fitted detector")),
          Name(r.swarm(), r.agent()));
    }
    deleted_.insert({r.swarm(), r.agent()});
  }
  ObserveCount();
  return absl::OkStatus();
}

absl::Status TrustCore::ResetAgent(const tif::v1::ResetAgentRequest& request) {
  tif::v1::ResetAgentRequest r = request;
  if (auto s = ResolveTarget(r); !s.ok()) return s;
  auto slot = Find(r.swarm(), r.agent());
  if (!slot.ok()) return slot.status();
  std::unique_lock<std::shared_mutex> lock((*slot)->mu);
  (*slot)->filter->Reset();
  return absl::OkStatus();
}

absl::StatusOr<std::shared_ptr<const FilterModel>> TrustCore::Model(
    const std::string& swarm, const std::string& agent) const {
  auto slot = Find(swarm, agent);
  if (!slot.ok()) return slot.status();
  std::shared_lock<std::shared_mutex> lock((*slot)->mu);
  return (*slot)->filter->model();
}

int TrustCore::num_agents() const {
  std::lock_guard<std::mutex> lock(mu_);
  return static_cast<int>(slots_.size());
}

}  // namespace tif::server
