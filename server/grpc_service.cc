#include "server/grpc_service.h"

#include "absl/strings/str_cat.h"
#include "server/status_convert.h"

namespace tif::server {
namespace {

std::string Authorization(const grpc::CallbackServerContext* context) {
  const auto& md = context->client_metadata();
  auto it = md.find("authorization");
  return it == md.end() ? std::string() : std::string(it->second.data(), it->second.size());
}

}  // namespace

// Who a stream belongs to, for the per-client quota, from what the server has verified and
// never from what the client merely claims: a configured bearer token, else a verified client
// certificate (mutual TLS), else the peer's IP address. A made-up token counts as its IP.
std::string TrustGrpcService::ClientOf(const grpc::CallbackServerContext* context) const {
  const std::string identity = auth_.Identity(Authorization(context));
  if (!identity.empty()) return identity;
  const auto auth_context = context->auth_context();
  if (auth_context != nullptr && auth_context->IsPeerAuthenticated()) {
    const auto names = auth_context->GetPeerIdentity();
    if (!names.empty()) return absl::StrCat("cert:", std::string(names[0].data(), names[0].size()));
  }
  return "ip:" + PeerAddress(context->peer());
}

std::string TrustGrpcService::ClientOf(absl::string_view authorization,
                                       const std::string& address) const {
  const std::string identity = auth_.Identity(authorization);
  return identity.empty() ? "ip:" + address : identity;
}

std::string PeerAddress(const std::string& peer) {
  // "ipv4:127.0.0.1:5555", "ipv6:[::1]:5555", "unix:/path"
  const size_t scheme = peer.find(':');
  if (scheme == std::string::npos) return peer;
  std::string rest = peer.substr(scheme + 1);
  if (peer.compare(0, scheme, "unix") == 0) return rest;
  const size_t colon = rest.rfind(':');
  if (colon != std::string::npos) rest.resize(colon);
  if (rest.size() >= 2 && rest.front() == '[' && rest.back() == ']') rest = rest.substr(1, rest.size() - 2);
  return rest;
}

namespace {

// Refuses a stream past the client's quota: a reactor that finishes at once.
template <typename Reactor>
Reactor* Refused(int limit) {
  class Refusal final : public Reactor {
   public:
    explicit Refusal(int limit) {
      this->Finish(grpc::Status(grpc::StatusCode::RESOURCE_EXHAUSTED,
                                absl::StrCat("this client already has ", limit,
                                             " open streams (the server's limit); close one first")));
    }
    void OnDone() override { delete this; }
  };
  return new Refusal(limit);
}

template <typename Response, typename Result>
grpc::ServerUnaryReactor* FinishUnary(grpc::CallbackServerContext* context,
                                      absl::StatusOr<Result> result, Response* response) {
  auto* reactor = context->DefaultReactor();
  if (result.ok()) *response = *std::move(result);
  reactor->Finish(ToGrpcStatus(result.status()));
  return reactor;
}

grpc::ServerUnaryReactor* FinishStatus(grpc::CallbackServerContext* context,
                                       const absl::Status& status) {
  auto* reactor = context->DefaultReactor();
  reactor->Finish(ToGrpcStatus(status));
  return reactor;
}

// A Fit is all or nothing: only a stream the client half-closed is fitted. A read also fails
// when the client cancels or the deadline expires, and then nothing of it is fitted, stored or
// served; a cancellation that arrives while the fit runs stops it before it is committed.
class FitReactor final : public grpc::ServerReadReactor<tif::v1::FitRequest> {
 public:
  FitReactor(grpc::CallbackServerContext* context, TrustGrpcService* service, TrustCore* core,
             WorkPool* pool, tif::v1::Detector* response, std::string authorization,
             StreamQuota* quota, std::string client)
      : context_(context),
        quota_(quota),
        client_(std::move(client)),
        service_(service),
        session_(core->limits()),
        pool_(pool),
        response_(response),
        authorization_(std::move(authorization)) {
    StartRead(&request_);
  }

  void OnReadDone(bool ok) override {
    if (!ok && context_->IsCancelled()) {
      Finish(grpc::Status(grpc::StatusCode::CANCELLED,
                          "the Fit stream was cancelled before it was complete; nothing was fitted"));
      return;
    }
    if (!ok) {  // the client half-closed: fit what came
      const bool queued = pool_->Submit([this] {
        auto detector =
            service_->FitAndCommit(session_, [this] { return context_->IsCancelled(); });
        if (detector.ok()) *response_ = *std::move(detector);
        Finish(ToGrpcStatus(detector.status()));  // last use of `this`
      });
      if (!queued) {
        Finish(grpc::Status(grpc::StatusCode::RESOURCE_EXHAUSTED,
                            "too many fits are queued on this server; retry later"));
      }
      return;
    }
    if (request_.has_header()) {
      if (auto s = service_->auth().Check(request_.header().swarm(), authorization_); !s.ok()) {
        Finish(ToGrpcStatus(s));
        return;
      }
    }
    if (auto s = session_.Add(request_); !s.ok()) {
      Finish(ToGrpcStatus(s));
      return;
    }
    StartRead(&request_);
  }

  void OnDone() override {
    quota_->Release(client_);
    delete this;
  }

 private:
  grpc::CallbackServerContext* context_;
  StreamQuota* quota_;
  std::string client_;
  TrustGrpcService* service_;
  FitSession session_;
  WorkPool* pool_;
  tif::v1::Detector* response_;
  std::string authorization_;
  tif::v1::FitRequest request_;
};

class StreamReactor final
    : public grpc::ServerBidiReactor<tif::v1::StreamFilterRequest, tif::v1::StreamFilterResponse> {
 public:
  StreamReactor(TrustCore* core, const AuthGate* auth, std::string authorization,
                StreamQuota* quota, std::string client)
      : quota_(quota),
        client_(std::move(client)),
        core_(core),
        auth_(auth),
        authorization_(std::move(authorization)) {
    StartRead(&request_);
  }

  void OnReadDone(bool ok) override {
    if (!ok) {
      Finish(grpc::Status::OK);
      return;
    }
    if (auto s = auth_->Check(request_.swarm(), authorization_); !s.ok()) {
      Finish(ToGrpcStatus(s));
      return;
    }
    auto result = core_->StreamStep(request_);
    if (!result.ok()) {
      Finish(ToGrpcStatus(result.status()));
      return;
    }
    response_ = *std::move(result);
    StartWrite(&response_);
  }

  void OnWriteDone(bool ok) override {
    if (!ok) {
      Finish(grpc::Status(grpc::StatusCode::CANCELLED, "the client went away mid-stream"));
      return;
    }
    StartRead(&request_);
  }

  void OnDone() override {
    quota_->Release(client_);
    delete this;
  }

 private:
  StreamQuota* quota_;
  std::string client_;
  TrustCore* core_;
  const AuthGate* auth_;
  std::string authorization_;
  tif::v1::StreamFilterRequest request_;
  tif::v1::StreamFilterResponse response_;
};

}  // namespace

bool StreamQuota::Acquire(const std::string& client) {
  std::lock_guard<std::mutex> lock(mu_);
  int& open = open_[client];
  if (max_ > 0 && open >= max_) {
    if (open == 0) open_.erase(client);
    return false;
  }
  ++open;
  return true;
}

void StreamQuota::Release(const std::string& client) {
  std::lock_guard<std::mutex> lock(mu_);
  auto it = open_.find(client);
  if (it != open_.end() && --it->second <= 0) open_.erase(it);
}

absl::StatusOr<tif::v1::Detector> TrustGrpcService::FitAndCommit(
    FitSession& session, const std::function<bool()>& abandoned) {
  auto fitted = core_->FitModel(session);  // outside every lock: seconds of CPU
  if (!fitted.ok()) return fitted.status();
  std::lock_guard<std::mutex> lock(commit_mu_);
  if (abandoned && abandoned()) {
    return absl::CancelledError("the call was cancelled during the fit; nothing was committed");
  }
  // The generation is part of what is stored, so it is fixed before the save.
  const uint64_t generation = core_->ReserveGeneration();
  if (persistence_ != nullptr) {
    tif::v1::Detector described =
        DescribeModel(fitted->swarm, fitted->agent, *fitted->model, fitted->fit_seconds);
    described.set_generation(generation);
    if (auto s = persistence_->Save(described, *fitted->model); !s.ok()) {
      return absl::Status(s.code(), absl::StrCat("the detector was fitted but could not be "
                                                 "stored, so the previous one (if any) keeps "
                                                 "serving: ", s.message()));
    }
  }
  return core_->Install(fitted->swarm, fitted->agent, std::move(fitted->model),
                        fitted->fit_seconds, generation);
}

absl::Status TrustGrpcService::RunOnFitPool(const std::string& client,
                                            std::function<std::function<void()>()> work) {
  if (!streams_.Acquire(client)) {
    return absl::ResourceExhaustedError(absl::StrCat(
        "this client already has ", streams_.max_per_client(),
        " open fits and streams (the server's limit); close one first"));
  }
  const bool queued = fit_pool_->Submit([this, client, work = std::move(work)] {
    const std::function<void()> answer = work();
    // The quota is released before the caller hears the answer: once it has, the service may
    // be gone (a test that stops the server, a shutdown).
    streams_.Release(client);
    answer();
  });
  if (!queued) {
    streams_.Release(client);
    return absl::ResourceExhaustedError("too many fits are queued on this server; retry later");
  }
  return absl::OkStatus();
}

absl::Status TrustGrpcService::DeleteAndCommit(const tif::v1::DeleteDetectorRequest& request) {
  std::lock_guard<std::mutex> lock(commit_mu_);
  // Only a detector that exists is deleted; the NOT_FOUND / FAILED_PRECONDITION answers are the
  // core's.
  tif::v1::GetDetectorRequest get;
  get.set_swarm(request.swarm());
  get.set_agent(request.agent());
  if (auto d = core_->GetDetector(get); !d.ok()) return d.status();
  if (persistence_ != nullptr) {
    if (auto s = persistence_->Remove(request.swarm(), request.agent()); !s.ok()) {
      return absl::Status(s.code(), absl::StrCat("the stored detector could not be removed, so "
                                                 "it keeps serving: ", s.message()));
    }
  }
  return core_->DeleteDetector(request);
}

grpc::ServerReadReactor<tif::v1::FitRequest>* TrustGrpcService::Fit(
    grpc::CallbackServerContext* context, tif::v1::Detector* response) {
  std::string client = ClientOf(context);
  if (!streams_.Acquire(client)) {
    return Refused<grpc::ServerReadReactor<tif::v1::FitRequest>>(streams_.max_per_client());
  }
  return new FitReactor(context, this, core_, fit_pool_, response, Authorization(context),
                        &streams_, std::move(client));
}

grpc::ServerUnaryReactor* TrustGrpcService::Score(grpc::CallbackServerContext* context,
                                                  const tif::v1::ScoreRequest* request,
                                                  tif::v1::ScoreResponse* response) {
  if (auto s = auth_.Check(request->swarm(), Authorization(context)); !s.ok()) {
    return FinishStatus(context, s);
  }
  return FinishUnary(context, core_->Score(*request), response);
}

grpc::ServerUnaryReactor* TrustGrpcService::Filter(grpc::CallbackServerContext* context,
                                                   const tif::v1::FilterRequest* request,
                                                   tif::v1::FilterResponse* response) {
  if (auto s = auth_.Check(request->swarm(), Authorization(context)); !s.ok()) {
    return FinishStatus(context, s);
  }
  return FinishUnary(context, core_->Filter(*request), response);
}

grpc::ServerBidiReactor<tif::v1::StreamFilterRequest, tif::v1::StreamFilterResponse>*
TrustGrpcService::StreamFilter(grpc::CallbackServerContext* context) {
  std::string client = ClientOf(context);
  if (!streams_.Acquire(client)) {
    return Refused<grpc::ServerBidiReactor<tif::v1::StreamFilterRequest,
                                           tif::v1::StreamFilterResponse>>(
        streams_.max_per_client());
  }
  return new StreamReactor(core_, &auth_, Authorization(context), &streams_, std::move(client));
}

grpc::ServerUnaryReactor* TrustGrpcService::GetDetector(
    grpc::CallbackServerContext* context, const tif::v1::GetDetectorRequest* request,
    tif::v1::Detector* response) {
  if (auto s = auth_.Check(request->swarm(), Authorization(context)); !s.ok()) {
    return FinishStatus(context, s);
  }
  return FinishUnary(context, core_->GetDetector(*request), response);
}

grpc::ServerUnaryReactor* TrustGrpcService::ListDetectors(
    grpc::CallbackServerContext* context, const tif::v1::ListDetectorsRequest* request,
    tif::v1::ListDetectorsResponse* response) {
  if (auto s = auth_.Check(request->swarm(), Authorization(context)); !s.ok()) {
    return FinishStatus(context, s);
  }
  return FinishUnary(context, core_->ListDetectors(*request), response);
}

grpc::ServerUnaryReactor* TrustGrpcService::DeleteDetector(
    grpc::CallbackServerContext* context, const tif::v1::DeleteDetectorRequest* request,
    tif::v1::DeleteDetectorResponse*) {
  if (auto s = auth_.Check(request->swarm(), Authorization(context)); !s.ok()) {
    return FinishStatus(context, s);
  }
  return FinishStatus(context, DeleteAndCommit(*request));
}

grpc::ServerUnaryReactor* TrustGrpcService::ResetAgent(grpc::CallbackServerContext* context,
                                                       const tif::v1::ResetAgentRequest* request,
                                                       tif::v1::ResetAgentResponse*) {
  if (auto s = auth_.Check(request->swarm(), Authorization(context)); !s.ok()) {
    return FinishStatus(context, s);
  }
  return FinishStatus(context, core_->ResetAgent(*request));
}

}  // namespace tif::server
