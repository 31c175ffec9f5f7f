#include "server/grpc_service.h"

#include <chrono>
#include <utility>

#include "absl/strings/str_cat.h"
#include "server/status_convert.h"

namespace tif::server {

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

// The caller as gRPC saw it: its authorization metadata, a client certificate the TLS layer
// verified, its address.
CallContext CallOf(const grpc::CallbackServerContext* context) {
  Caller caller;
  const auto& md = context->client_metadata();
  if (auto it = md.find("authorization"); it != md.end()) {
    caller.authorization.assign(it->second.data(), it->second.size());
  }
  const auto auth_context = context->auth_context();
  if (auth_context != nullptr && auth_context->IsPeerAuthenticated()) {
    const auto names = auth_context->GetPeerIdentity();
    if (!names.empty()) caller.certificate_identity.assign(names[0].data(), names[0].size());
  }
  caller.address = PeerAddress(context->peer());
  return CallContext(std::move(caller));
}

// A stream refused before it starts (the client's quota): a reactor that finishes at once.
template <typename Reactor>
Reactor* Refused(const absl::Status& status) {
  class Refusal final : public Reactor {
   public:
    explicit Refusal(const absl::Status& status) { this->Finish(ToGrpcStatus(status)); }
    void OnDone() override { delete this; }
  };
  return new Refusal(status);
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
  FitReactor(grpc::CallbackServerContext* context, ServiceCore* service, CallContext call,
             StreamLease lease, tif::v1::Detector* response)
      : context_(context),
        service_(service),
        call_(std::move(call)),
        lease_(std::move(lease)),
        session_(service->limits()),
        response_(response) {
    StartRead(&request_);
  }

  void OnReadDone(bool ok) override {
    if (!ok && Abandoned()) {
      Done(grpc::Status(grpc::StatusCode::CANCELLED,
                          "the Fit stream was cancelled before it was complete; nothing was fitted"));
      return;
    }
    if (!ok) {  // the client half-closed: fit what came
      const absl::Status queued = service_->SubmitFit([this] {
        auto detector =
            service_->FitAndCommit(call_, session_, [this] { return Abandoned(); });
        if (detector.ok()) *response_ = *std::move(detector);
        Done(ToGrpcStatus(detector.status()));  // last use of `this`
      });
      if (!queued.ok()) Done(ToGrpcStatus(queued));
      return;
    }
    if (auto s = service_->AddToFit(call_, session_, request_); !s.ok()) {
      Done(ToGrpcStatus(s));
      return;
    }
    StartRead(&request_);
  }

  void OnDone() override { delete this; }

 private:
  // Cancelled, or past its deadline. The deadline is checked too because a read that fails on
  // a cancellation can complete before the call shows as cancelled (two completions, in either
  // order): a quick fit of a cut upload would otherwise be committed. A client whose deadline
  // has passed never hears OK, so nothing of its call is committed either.
  bool Abandoned() const {
    return context_->IsCancelled() || context_->deadline() <= std::chrono::system_clock::now();
  }

  // The client's quota is given back before it hears the answer, so a client that starts its
  // next call as soon as this one answered is never refused for it.
  void Done(const grpc::Status& status) {
    lease_.Release();
    Finish(status);
  }

  grpc::CallbackServerContext* context_;
  ServiceCore* service_;
  CallContext call_;
  StreamLease lease_;
  FitSession session_;
  tif::v1::Detector* response_;
  tif::v1::FitRequest request_;
};

class StreamReactor final
    : public grpc::ServerBidiReactor<tif::v1::StreamFilterRequest, tif::v1::StreamFilterResponse> {
 public:
  StreamReactor(ServiceCore* service, CallContext call, StreamLease lease)
      : service_(service), call_(std::move(call)), lease_(std::move(lease)) {
    StartRead(&request_);
  }

  void OnReadDone(bool ok) override {
    if (!ok) {
      Done(grpc::Status::OK);
      return;
    }
    auto result = service_->StreamStep(call_, request_);
    if (!result.ok()) {
      Done(ToGrpcStatus(result.status()));
      return;
    }
    response_ = *std::move(result);
    StartWrite(&response_);
  }

  void OnWriteDone(bool ok) override {
    if (!ok) {
      Done(grpc::Status(grpc::StatusCode::CANCELLED, "the client went away mid-stream"));
      return;
    }
    StartRead(&request_);
  }

  void OnDone() override { delete this; }

 private:
  // As FitReactor::Done: the quota is free before the client hears the stream end.
  void Done(const grpc::Status& status) {
    lease_.Release();
    Finish(status);
  }

  ServiceCore* service_;
  CallContext call_;
  StreamLease lease_;
  tif::v1::StreamFilterRequest request_;
  tif::v1::StreamFilterResponse response_;
};

}  // namespace

grpc::ServerReadReactor<tif::v1::FitRequest>* TrustGrpcService::Fit(
    grpc::CallbackServerContext* context, tif::v1::Detector* response) {
  CallContext call = CallOf(context);
  auto lease = service_->OpenStream(call);
  if (!lease.ok()) return Refused<grpc::ServerReadReactor<tif::v1::FitRequest>>(lease.status());
  return new FitReactor(context, service_, std::move(call), *std::move(lease), response);
}

grpc::ServerUnaryReactor* TrustGrpcService::Score(grpc::CallbackServerContext* context,
                                                  const tif::v1::ScoreRequest* request,
                                                  tif::v1::ScoreResponse* response) {
  CallContext call = CallOf(context);
  return FinishUnary(context, service_->Score(call, *request), response);
}

grpc::ServerUnaryReactor* TrustGrpcService::Filter(grpc::CallbackServerContext* context,
                                                   const tif::v1::FilterRequest* request,
                                                   tif::v1::FilterResponse* response) {
  CallContext call = CallOf(context);
  return FinishUnary(context, service_->Filter(call, *request), response);
}

grpc::ServerBidiReactor<tif::v1::StreamFilterRequest, tif::v1::StreamFilterResponse>*
TrustGrpcService::StreamFilter(grpc::CallbackServerContext* context) {
  CallContext call = CallOf(context);
  auto lease = service_->OpenStream(call);
  if (!lease.ok()) {
    return Refused<grpc::ServerBidiReactor<tif::v1::StreamFilterRequest,
                                           tif::v1::StreamFilterResponse>>(lease.status());
  }
  return new StreamReactor(service_, std::move(call), *std::move(lease));
}

grpc::ServerUnaryReactor* TrustGrpcService::GetDetector(
    grpc::CallbackServerContext* context, const tif::v1::GetDetectorRequest* request,
    tif::v1::Detector* response) {
  CallContext call = CallOf(context);
  return FinishUnary(context, service_->GetDetector(call, *request), response);
}

grpc::ServerUnaryReactor* TrustGrpcService::ListDetectors(
    grpc::CallbackServerContext* context, const tif::v1::ListDetectorsRequest* request,
    tif::v1::ListDetectorsResponse* response) {
  CallContext call = CallOf(context);
  return FinishUnary(context, service_->ListDetectors(call, *request), response);
}

grpc::ServerUnaryReactor* TrustGrpcService::DeleteDetector(
    grpc::CallbackServerContext* context, const tif::v1::DeleteDetectorRequest* request,
    tif::v1::DeleteDetectorResponse*) {
  CallContext call = CallOf(context);
  return FinishStatus(context, service_->DeleteAndCommit(call, *request));
}

grpc::ServerUnaryReactor* TrustGrpcService::ResetAgent(grpc::CallbackServerContext* context,
                                                       const tif::v1::ResetAgentRequest* request,
                                                       tif::v1::ResetAgentResponse*) {
  CallContext call = CallOf(context);
  return FinishStatus(context, service_->ResetAgent(call, *request));
}

}  // namespace tif::server
