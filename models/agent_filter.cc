#include "models/agent_filter.h"

#include <algorithm>
#include <cmath>
#include <set>

#include "absl/strings/str_cat.h"

namespace tif {
namespace {

constexpr char kMagic[] = "TIFFLT";

int NumOthers(int num_senders, bool has_own) { return num_senders - 1 + (has_own ? 1 : 0); }

// Structural checks that need no fitted model.
absl::Status ValidateFrameShape(const Frame& frame, const MessageSchema& schema,
                                const std::string& where) {
  if (frame.senders.size() != frame.messages.size()) {
    return absl::InvalidArgumentError(absl::StrCat(where, "frame has ", frame.senders.size(),
                                                   " sender ids but ", frame.messages.size(),
                                                   " messages"));
  }
  if (frame.senders.empty()) {
    return absl::InvalidArgumentError(absl::StrCat(where, "frame has no messages"));
  }
  if (frame.step < 0) {
    return absl::InvalidArgumentError(absl::StrCat(where, "frame step is ", frame.step,
                                                   ", expected >= 0"));
  }
  std::set<int> seen;
  for (size_t k = 0; k < frame.senders.size(); ++k) {
    if (!seen.insert(frame.senders[k]).second) {
      return absl::InvalidArgumentError(
          absl::StrCat(where, "sender ", frame.senders[k], " appears twice in the frame"));
    }
    if (auto s = ValidateMessage(schema, frame.messages[k],
                                 absl::StrCat(where, "message from sender ", frame.senders[k]));
        !s.ok()) {
      return s;
    }
  }
  if (frame.own.size() > 0) {
    if (auto s = ValidateMessage(schema, frame.own, absl::StrCat(where, "own state")); !s.ok()) {
      return s;
    }
  }
  return absl::OkStatus();
}

}  // namespace

std::string TemporalReferenceName(TemporalReference r) {
  return r == TemporalReference::kLastTrusted ? "last_trusted" : "last_received";
}

absl::StatusOr<TemporalReference> TemporalReferenceByName(const std::string& name) {
  if (name == "last_trusted") return TemporalReference::kLastTrusted;
  if (name == "last_received") return TemporalReference::kLastReceived;
  return absl::InvalidArgumentError(absl::StrCat("unknown temporal reference '", name,
                                                 "', expected last_trusted or last_received"));
}

Eigen::MatrixXd FeatureTracker::Extract(const Frame& frame) const {
  return Extract(frame, frame.messages);
}

Eigen::MatrixXd FeatureTracker::Extract(const Frame& frame,
                                        const std::vector<Eigen::VectorXd>& as_other) const {
  const int n = static_cast<int>(frame.messages.size());
  Eigen::MatrixXd rows(n, extractor_->dimension());
  Eigen::VectorXd out(extractor_->dimension());
  MessageContext context;
  context.heading = FrameHeading(extractor_->schema(), frame.own.size() > 0 ? &frame.own : nullptr,
                                 frame.messages);
  for (int k = 0; k < n; ++k) {
    context.message = &frame.messages[k];
    context.reference = nullptr;
    context.steps_since_reference = 1;
    const auto it = references_.find(frame.senders[k]);
    if (it != references_.end()) {
      context.reference = &it->second.message;
      context.steps_since_reference = std::max<int64_t>(1, frame.step - it->second.step);
    }
    context.others.clear();
    for (int j = 0; j < n; ++j) {
      if (j != k) context.others.push_back(&as_other[j]);
    }
    if (frame.own.size() > 0) context.others.push_back(&frame.own);
    extractor_->Extract(context, out);
    rows.row(k) = out.transpose();
  }
  return rows;
}

void FeatureTracker::Commit(const Frame& frame, const std::vector<bool>& becomes_reference) {
  for (size_t k = 0; k < frame.messages.size(); ++k) {
    if (becomes_reference[k]) references_[frame.senders[k]] = {frame.messages[k], frame.step};
  }
}

absl::StatusOr<std::shared_ptr<const FilterModel>> FilterModel::Fit(
    const std::vector<Episode>& baseline, const FilterSpec& spec) {
  auto configuration = ConfigurationByName(spec.configuration);
  if (!configuration.ok()) return configuration.status();
  if (auto s = ValidateSchema(spec.schema); !s.ok()) return s;
  if (!(spec.calibration_fraction >= 0 && spec.calibration_fraction < 1)) {
    return absl::InvalidArgumentError(absl::StrCat("calibration_fraction is ",
                                                   spec.calibration_fraction,
                                                   ", expected [0, 1)"));
  }
  if (spec.history_window < 2 || spec.history_window > 10000) {
    return absl::InvalidArgumentError(
        absl::StrCat("history_window is ", spec.history_window, ", expected 2..10000"));
  }
  if (spec.resync_after < 0 || spec.resync_after > 1000000) {
    return absl::InvalidArgumentError(
        absl::StrCat("resync_after is ", spec.resync_after, ", expected 0..1000000"));
  }
  if (spec.recovery == RecoveryMethod::kMotionModel && !spec.schema.has_kinematics()) {
    return absl::InvalidArgumentError(
        "motion_model recovery needs schema.position_offset and schema.velocity_offset");
  }
  const Frame* first = nullptr;
  for (const Episode& e : baseline) {
    if (!e.empty()) {
      first = &e.front();
      break;
    }
  }
  if (first == nullptr) return absl::InvalidArgumentError("baseline is empty: no frames to fit on");
  const int num_senders = static_cast<int>(first->senders.size());
  const bool has_own = first->own.size() > 0;
  auto extractor =
      FeatureExtractor::Create(*configuration, spec.schema, NumOthers(num_senders, has_own));
  if (!extractor.ok()) return extractor.status();

  // Episodes at the end are held out for the threshold.
  const int episodes = static_cast<int>(baseline.size());
  int held_out = 0;
  if (spec.calibration_fraction > 0 && episodes >= 2) {
    held_out = std::clamp(static_cast<int>(std::lround(episodes * spec.calibration_fraction)), 1,
                          episodes - 1);
  }
  std::vector<Eigen::MatrixXd> blocks[2];  // [0] fit, [1] calibration
  int64_t rows[2] = {0, 0};
  FeatureTracker tracker(&*extractor);
  for (int e = 0; e < episodes; ++e) {
    tracker.Reset();
    const int part = e >= episodes - held_out ? 1 : 0;
    for (size_t t = 0; t < baseline[e].size(); ++t) {
      const Frame& frame = baseline[e][t];
      const std::string where = absl::StrCat("baseline episode ", e, " frame ", t, ": ");
      if (auto s = ValidateFrameShape(frame, spec.schema, where); !s.ok()) return s;
      if (static_cast<int>(frame.senders.size()) != num_senders ||
          (frame.own.size() > 0) != has_own) {
        return absl::InvalidArgumentError(absl::StrCat(
            where, "has ", frame.senders.size(), " senders", frame.own.size() > 0 ? " and" : " and no",
            " own state; the first frame had ", num_senders, has_own ? " and" : " and no",
            " own state"));
      }
      if (t > 0 && frame.step <= baseline[e][t - 1].step) {
        return absl::InvalidArgumentError(
            absl::StrCat(where, "step ", frame.step, " does not follow step ",
                         baseline[e][t - 1].step));
      }
      blocks[part].push_back(tracker.Extract(frame));
      rows[part] += blocks[part].back().rows();
      tracker.Commit(frame, std::vector<bool>(frame.messages.size(), true));
    }
  }
  Eigen::MatrixXd fit(rows[0], extractor->dimension());
  Eigen::MatrixXd calibration(rows[1], extractor->dimension());
  for (int part = 0; part < 2; ++part) {
    Eigen::MatrixXd& target = part == 0 ? fit : calibration;
    int64_t at = 0;
    for (const auto& b : blocks[part]) {
      target.middleRows(at, b.rows()) = b;
      at += b.rows();
    }
  }
  auto trust = TrustModel::Fit(fit, calibration, spec.detector);
  if (!trust.ok()) {
    return absl::Status(trust.status().code(),
                        absl::StrCat("fitting on ", fit.rows(), " baseline vectors from ",
                                     episodes - held_out, " of ", episodes,
                                     " episodes: ", trust.status().message()));
  }
  return std::shared_ptr<const FilterModel>(
      new FilterModel(spec, *std::move(extractor), num_senders, has_own, *std::move(trust)));
}

absl::Status FilterModel::ValidateFrame(const Frame& frame) const {
  if (auto s = ValidateFrameShape(frame, spec_.schema, ""); !s.ok()) return s;
  if (static_cast<int>(frame.senders.size()) != num_senders_) {
    return absl::InvalidArgumentError(absl::StrCat("frame has ", frame.senders.size(),
                                                   " messages, the detector was fitted on ",
                                                   num_senders_, " senders per frame"));
  }
  if ((frame.own.size() > 0) != has_own_) {
    return absl::InvalidArgumentError(has_own_
                                          ? "frame has no own state, the detector was fitted with it"
                                          : "frame has an own state, the detector was fitted without");
  }
  return absl::OkStatus();
}

std::string FilterModel::ToBytes() const {
  ByteWriter w;
  w.U32(kFormatVersion);
  w.Bytes(spec_.configuration);
  spec_.schema.Serialize(w);
  w.F64(spec_.calibration_fraction);
  w.U32(static_cast<uint32_t>(spec_.temporal_reference));
  w.U32(static_cast<uint32_t>(spec_.recovery));
  w.U32(static_cast<uint32_t>(spec_.history_window));
  w.U32(static_cast<uint32_t>(spec_.resync_after));
  w.U32(static_cast<uint32_t>(num_senders_));
  w.U32(has_own_ ? 1 : 0);
  trust_->Serialize(w);
  return SealWithChecksum(std::string(kMagic) + w.data());
}

absl::StatusOr<std::shared_ptr<const FilterModel>> FilterModel::FromBytes(absl::string_view bytes) {
  auto body = OpenSealed(bytes, "filter model");
  if (!body.ok()) return body.status();
  ByteReader r(*body, "filter model");
  if (auto s = r.ExpectMagic(kMagic); !s.ok()) return s;
  auto version = r.U32();
  if (!version.ok()) return version.status();
  if (*version != kFormatVersion) {
    return absl::FailedPreconditionError(absl::StrCat(
        "filter model has format version ", *version, ", this build reads ", kFormatVersion));
  }
  FilterSpec spec;
  auto configuration = r.Bytes();
  if (!configuration.ok()) return configuration.status();
  spec.configuration = *configuration;
  auto schema = MessageSchema::Deserialize(r);
  if (!schema.ok()) return schema.status();
  spec.schema = *schema;
  auto fraction = r.F64();
  if (!fraction.ok()) return fraction.status();
  auto reference = r.U32();
  if (!reference.ok()) return reference.status();
  auto recovery = r.U32();
  if (!recovery.ok()) return recovery.status();
  auto window = r.U32();
  if (!window.ok()) return window.status();
  auto resync = r.U32();
  if (!resync.ok()) return resync.status();
  auto senders = r.U32();
  if (!senders.ok()) return senders.status();
  auto has_own = r.U32();
  if (!has_own.ok()) return has_own.status();
  auto trust = TrustModel::Deserialize(r);
  if (!trust.ok()) return trust.status();
  if (auto s = r.ExpectEnd(); !s.ok()) return s;
  if (*reference > 1 || *recovery > static_cast<uint32_t>(RecoveryMethod::kMotionModel) ||
      *window < 2 || *resync > 1000000 || *senders < 1 || *senders > 4096) {
    return r.Error("filter spec fields are out of range");
  }
  spec.calibration_fraction = *fraction;
  spec.temporal_reference = static_cast<TemporalReference>(*reference);
  spec.recovery = static_cast<RecoveryMethod>(*recovery);
  spec.history_window = static_cast<int>(*window);
  spec.resync_after = static_cast<int>(*resync);
  spec.detector = (*trust)->spec();
  auto cfg = ConfigurationByName(spec.configuration);
  if (!cfg.ok()) return r.Error(cfg.status().message());
  auto extractor = FeatureExtractor::Create(
      *cfg, spec.schema, NumOthers(static_cast<int>(*senders), *has_own != 0));
  if (!extractor.ok()) return r.Error(extractor.status().message());
  if (extractor->dimension() != (*trust)->dimension()) {
    return r.Error(absl::StrCat("features have ", extractor->dimension(),
                                " dimensions, the detector ", (*trust)->dimension()));
  }
  return std::shared_ptr<const FilterModel>(new FilterModel(
      spec, *std::move(extractor), static_cast<int>(*senders), *has_own != 0, *std::move(trust)));
}

AgentFilter::AgentFilter(std::shared_ptr<const FilterModel> model)
    : model_(std::move(model)),
      recovery_(model_->spec().recovery),
      tracker_(&model_->extractor()) {}

void AgentFilter::set_model(std::shared_ptr<const FilterModel> model) {
  model_ = std::move(model);
  recovery_ = model_->spec().recovery;
  tracker_ = FeatureTracker(&model_->extractor());
  Reset();
}

void AgentFilter::Reset() {
  tracker_.Reset();
  histories_.clear();
  untrusted_run_.clear();
  last_step_ = -1;
  started_ = false;
}

absl::StatusOr<FrameVerdict> AgentFilter::Evaluate(const Frame& frame) const {
  if (auto s = model_->ValidateFrame(frame); !s.ok()) return s;
  if (started_ && frame.step <= last_step_) {
    return absl::FailedPreconditionError(
        absl::StrCat("step ", frame.step, " is not after the last filtered step ", last_step_,
                     "; reset the agent at an episode boundary"));
  }
  Eigen::MatrixXd features = tracker_.Extract(frame);
  const size_t n = frame.messages.size();
  std::vector<TrustDecision> decisions(n);
  Eigen::VectorXd row(features.cols());
  auto decide_all = [&] {
    bool any_flagged = false;
    for (size_t k = 0; k < n; ++k) {
      row = features.row(static_cast<Eigen::Index>(k)).transpose();
      decisions[k] = model_->trust_model().Decide(row);
      any_flagged |= !decisions[k].trusted;
    }
    return any_flagged;
  };
  const uint32_t groups = model_->extractor().configuration().groups;
  if (decide_all() && (groups & (kInterAgent | kFormation)) && n > 1) {
    // Consensus pass: flagged messages appear to the others as their recovered values.
    std::vector<Eigen::VectorXd> as_other = frame.messages;
    for (size_t k = 0; k < n; ++k) {
      if (decisions[k].trusted) continue;
      const auto it = histories_.find(frame.senders[k]);
      if (it == histories_.end()) continue;
      if (auto recovered = it->second.Recover(recovery_, frame.step, model_->spec().schema)) {
        as_other[k] = *std::move(recovered);
      }
    }
    // A second look can only clear a message: one flagged because another corrupted message
    // distorted its comparisons is trusted when that one no longer counts; a message trusted
    // in the first pass stays trusted. Each keeps its better-scoring decision.
    const std::vector<TrustDecision> first = decisions;
    features = tracker_.Extract(frame, as_other);
    decide_all();
    for (size_t k = 0; k < n; ++k) {
      if (first[k].score > decisions[k].score) decisions[k] = first[k];
    }
  }
  FrameVerdict verdict;
  verdict.step = frame.step;
  verdict.messages.resize(n);
  for (size_t k = 0; k < n; ++k) {
    const TrustDecision& d = decisions[k];
    MessageVerdict& v = verdict.messages[k];
    v.sender = frame.senders[k];
    v.score = d.score;
    v.trust = d.trust;
    v.trusted = d.trusted;
    v.output = frame.messages[k];
    if (!d.trusted) {
      const auto it = histories_.find(v.sender);
      if (it != histories_.end()) {
        auto recovered = it->second.Recover(recovery_, frame.step, model_->spec().schema);
        if (recovered.has_value()) {
          v.output = *std::move(recovered);
          v.recovered = true;
        }
      }
    }
  }
  return verdict;
}

absl::StatusOr<FrameVerdict> AgentFilter::Score(const Frame& frame) const { return Evaluate(frame); }

absl::StatusOr<FrameVerdict> AgentFilter::Filter(const Frame& frame) {
  auto verdict = Evaluate(frame);
  if (!verdict.ok()) return verdict.status();
  const bool last_received = model_->spec().temporal_reference == TemporalReference::kLastReceived;
  std::vector<bool> becomes_reference(frame.messages.size());
  for (size_t k = 0; k < frame.messages.size(); ++k) {
    const MessageVerdict& v = verdict->messages[k];
    int& run = untrusted_run_[v.sender];
    run = v.trusted ? 0 : run + 1;
    const int resync = model_->spec().resync_after;
    const bool resynchronise = resync > 0 && run >= resync;
    if (resynchronise) run = 0;
    becomes_reference[k] = v.trusted || last_received || resynchronise;
    if (v.trusted) {
      auto [it, inserted] = histories_.try_emplace(v.sender, model_->spec().history_window);
      it->second.AddTrusted(frame.step, frame.messages[k]);
    }
  }
  tracker_.Commit(frame, becomes_reference);
  last_step_ = frame.step;
  started_ = true;
  return verdict;
}

}  // namespace tif
