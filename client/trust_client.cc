#include "client/trust_client.h"

#include <algorithm>
#include <cstdio>

#include "absl/strings/str_cat.h"
#include "absl/time/clock.h"
#include "sim/baseline_recorder.h"

namespace tif::client {
namespace {

absl::Status FromGrpc(const grpc::Status& s) {
  if (s.ok()) return absl::OkStatus();
  return absl::Status(static_cast<absl::StatusCode>(s.error_code()), s.error_message());
}

}  // namespace

using convert::FrameToProto;

tif::v1::DetectorSpec SwarmDetectorSpec(double dt, int spatial_dims) {
  tif::v1::DetectorSpec spec;
  auto* schema = spec.mutable_schema();
  schema->set_message_size(2 * spatial_dims);
  schema->set_spatial_dims(spatial_dims);
  schema->set_position_offset(0);
  schema->set_velocity_offset(spatial_dims);
  schema->set_dt(dt);
  return spec;
}

namespace {

// Reconnect quickly after a restart: gRPC's default reconnect backoff grows to two minutes.
std::shared_ptr<grpc::Channel> MakeChannel(const std::string& address,
                                           std::shared_ptr<grpc::ChannelCredentials> credentials) {
  grpc::ChannelArguments args;
  args.SetInt(GRPC_ARG_INITIAL_RECONNECT_BACKOFF_MS, 100);
  args.SetInt(GRPC_ARG_MIN_RECONNECT_BACKOFF_MS, 100);
  args.SetInt(GRPC_ARG_MAX_RECONNECT_BACKOFF_MS, 2000);
  return grpc::CreateCustomChannel(
      address, credentials != nullptr ? credentials : grpc::InsecureChannelCredentials(), args);
}

}  // namespace

TrustClient::TrustClient(const std::string& address, std::string token, RetryPolicy retry,
                         std::shared_ptr<grpc::ChannelCredentials> credentials)
    : channel_(MakeChannel(address, std::move(credentials))),
      stub_(tif::v1::TrustService::NewStub(channel_)),
      token_(std::move(token)),
      retry_(retry) {}

absl::Status TrustClient::WithRetries(const std::string& what,
                                      const std::function<absl::Status()>& call) const {
  absl::Duration pause = retry_.initial_backoff;
  for (int attempt = 1;; ++attempt) {
    absl::Status s = call();
    if (s.code() != absl::StatusCode::kUnavailable || attempt >= retry_.max_attempts) return s;
    ++retries_;
    std::fprintf(stderr, "tif-client: %s: the service is unavailable (%s); retrying in %s "
                 "(attempt %d of %d)\n", what.c_str(), std::string(s.message()).c_str(),
                 absl::FormatDuration(pause).c_str(), attempt + 1, retry_.max_attempts);
    absl::SleepFor(pause);
    pause = std::min(retry_.max_backoff, pause * retry_.multiplier);
  }
}

void TrustClient::Prepare(grpc::ClientContext& context, const std::string& swarm) const {
  if (!token_.empty()) context.AddMetadata("authorization", "Bearer " + token_);
  context.AddMetadata(kSwarmRoutingHeader, swarm);
}

absl::StatusOr<tif::v1::Detector> TrustClient::Fit(const std::string& swarm,
                                                   const std::string& agent,
                                                   const tif::v1::DetectorSpec& spec,
                                                   const std::vector<Episode>& baseline,
                                                   const std::vector<Episode>& calibration) {
  tif::v1::Detector detector;
  absl::Status s = WithRetries(absl::StrCat("Fit of ", swarm, "/", agent), [&] {
    auto d = FitOnce(swarm, agent, spec, baseline, calibration);
    if (d.ok()) detector = *std::move(d);
    return d.status();
  });
  if (!s.ok()) return s;
  return detector;
}

absl::StatusOr<tif::v1::Detector> TrustClient::FitOnce(const std::string& swarm,
                                                       const std::string& agent,
                                                       const tif::v1::DetectorSpec& spec,
                                                       const std::vector<Episode>& baseline,
                                                       const std::vector<Episode>& calibration) {
  grpc::ClientContext context;
  Prepare(context, swarm);
  tif::v1::Detector detector;
  auto writer = stub_->Fit(&context, &detector);
  tif::v1::FitRequest header;
  header.mutable_header()->set_swarm(swarm);
  header.mutable_header()->set_agent(agent);
  *header.mutable_header()->mutable_spec() = spec;
  bool open = writer->Write(header);
  for (int part = 0; part < 2; ++part) {
    const std::vector<Episode>& episodes = part == 0 ? baseline : calibration;
    for (size_t e = 0; open && e < episodes.size(); ++e) {
      for (const Frame& f : episodes[e]) {
        tif::v1::FitRequest r;
        r.mutable_frame()->set_episode(static_cast<uint32_t>(e));
        r.mutable_frame()->set_calibration(part == 1);
        *r.mutable_frame()->mutable_frame() = FrameToProto(f);
        if (!(open = writer->Write(r))) break;
      }
    }
  }
  writer->WritesDone();
  if (auto s = FromGrpc(writer->Finish()); !s.ok()) {
    return absl::Status(s.code(), absl::StrCat("Fit of swarms/", swarm, "/agents/", agent, ": ",
                                               s.message()));
  }
  return detector;
}

std::unique_ptr<TrustClient::Stream> TrustClient::OpenStream(const std::string& swarm) {
  auto stream = std::make_unique<Stream>();
  Prepare(stream->context_, swarm);
  stream->stream_ = stub_->StreamFilter(&stream->context_);
  return stream;
}

TrustClient::Stream::~Stream() { Close().IgnoreError(); }

absl::StatusOr<tif::v1::StreamFilterResponse> TrustClient::Stream::Step(
    const tif::v1::StreamFilterRequest& r) {
  tif::v1::StreamFilterResponse response;
  if (closed_ || !stream_->Write(r) || !stream_->Read(&response)) {
    closed_ = true;
    auto s = FromGrpc(stream_->Finish());
    return s.ok() ? absl::UnavailableError("the filter stream closed") : s;
  }
  return response;
}

absl::Status TrustClient::Stream::Close() {
  if (closed_ || stream_ == nullptr) return absl::OkStatus();
  closed_ = true;
  stream_->WritesDone();
  return FromGrpc(stream_->Finish());
}

tif::v1::StreamFilterRequest ServiceFilter::StepRequest(
    int step, const std::vector<sim::Inbox>& inboxes) const {
  tif::v1::StreamFilterRequest request;
  request.set_swarm(swarm_);
  request.set_reset(step == 0);
  for (int i = 0; i < static_cast<int>(inboxes.size()); ++i) {
    auto* af = request.add_frames();
    af->set_agent(absl::StrCat("drone_", i));
    *af->mutable_frame() = FrameToProto(sim::FrameFromInbox(step, i, inboxes[i]));
  }
  return request;
}

absl::StatusOr<tif::v1::StreamFilterResponse> ServiceFilter::Send(
    const tif::v1::StreamFilterRequest& request) {
  tif::v1::StreamFilterResponse response;
  absl::Status sent = client_->WithRetries(absl::StrCat("filter stream of ", swarm_), [&] {
    if (stream_ == nullptr) stream_ = client_->OpenStream(swarm_);
    auto r = stream_->Step(request);
    if (!r.ok()) {
      stream_.reset();  // a failed stream is finished; the next attempt opens a new one
      return r.status();
    }
    response = *std::move(r);
    return absl::OkStatus();
  });
  if (!sent.ok()) return sent;
  if (response.results_size() != request.frames_size()) {
    return absl::InternalError(absl::StrCat("the service answered for ", response.results_size(),
                                            " agents, ", request.frames_size(), " were sent"));
  }
  return response;
}

absl::StatusOr<ProbeFlags> ServiceFilter::Probe(int step, const std::vector<sim::Inbox>& inboxes) {
  tif::v1::StreamFilterRequest request = StepRequest(step, inboxes);
  request.set_reset(false);  // a probe never starts an episode
  request.set_score_only(true);
  auto response = Send(request);
  if (!response.ok()) return response.status();
  const int n = static_cast<int>(inboxes.size());
  ProbeFlags flags(n, std::vector<bool>(n, false));
  for (int i = 0; i < n; ++i) {
    for (const auto& v : response->results(i).verdicts()) {
      if (v.sender() < 0 || v.sender() >= n) {
        return absl::InternalError("the service returned a verdict for an unknown sender");
      }
      flags[i][v.sender()] = !v.trusted();
    }
  }
  return flags;
}

absl::Status ServiceFilter::Filter(int step, std::vector<sim::Inbox>& inboxes) {
  if (step == 0) stream_.reset();  // one stream per episode
  const int n = static_cast<int>(inboxes.size());
  auto sent = Send(StepRequest(step, inboxes));
  if (!sent.ok()) return sent.status();
  const tif::v1::StreamFilterResponse& response = *sent;
  if (step == 0) last_shown_.clear();
  for (int i = 0; i < n; ++i) {
    for (const auto& v : response.results(i).verdicts()) {
      const int size = static_cast<int>(inboxes[i].messages[0].payload.size());
      if (v.sender() < 0 || v.sender() >= n || (v.withheld() ? v.values_size() != 0
                                                             : v.values_size() != size)) {
        return absl::InternalError("the service returned a malformed verdict");
      }
      sim::ReceivedMessage& m = inboxes[i].messages[v.sender()];
      m.flagged = !v.trusted();
      Eigen::VectorXd& shown = last_shown_[{i, v.sender()}];
      if (!v.withheld()) {
        m.payload = Eigen::Map<const Eigen::VectorXd>(v.values().data(), v.values_size());
      } else if (withheld_ == Withheld::kHoldLastShown && shown.size() > 0) {
        m.payload = shown;
      }  // else the received message stays (kPassReceived, or nothing shown yet)
      shown = m.payload;
    }
  }
  return absl::OkStatus();
}

}  // namespace tif::client
