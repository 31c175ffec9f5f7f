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

class FitReactor final : public grpc::ServerReadReactor<tif::v1::FitRequest> {
 public:
  FitReactor(TrustGrpcService* service, TrustCore* core, WorkPool* pool,
             tif::v1::Detector* response, std::string authorization)
      : service_(service),
        session_(core->limits()),
        pool_(pool),
        response_(response),
        authorization_(std::move(authorization)) {
    StartRead(&request_);
  }

  void OnReadDone(bool ok) override {
    if (!ok) {  // the client half-closed: fit what came
      const bool queued = pool_->Submit([this] {
        auto detector = service_->FitAndCommit(session_);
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

  void OnDone() override { delete this; }

 private:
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
  StreamReactor(TrustCore* core, const AuthGate* auth, std::string authorization)
      : core_(core), auth_(auth), authorization_(std::move(authorization)) {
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

  void OnDone() override { delete this; }

 private:
  TrustCore* core_;
  const AuthGate* auth_;
  std::string authorization_;
  tif::v1::StreamFilterRequest request_;
  tif::v1::StreamFilterResponse response_;
};

}  // namespace

absl::StatusOr<tif::v1::Detector> TrustGrpcService::FitAndCommit(FitSession& session) {
  auto previous = core_->Model(session.header().swarm(), session.header().agent());
  auto detector = core_->Fit(session);
  if (!detector.ok() || !on_fitted_) return detector;
  auto model = core_->Model(detector->swarm(), detector->agent());
  if (!model.ok()) return model.status();
  if (auto s = on_fitted_(*detector, *model); !s.ok()) {
    // Keep what was serving before: the new model was never made durable.
    if (previous.ok()) {
      core_->Install(detector->swarm(), detector->agent(), *previous, 0.0).IgnoreError();
    } else {
      tif::v1::DeleteDetectorRequest del;
      del.set_swarm(detector->swarm());
      del.set_agent(detector->agent());
      core_->DeleteDetector(del).IgnoreError();
    }
    return absl::Status(s.code(), absl::StrCat("the detector was fitted but not persisted, so it "
                                               "is not served: ", s.message()));
  }
  return detector;
}

grpc::ServerReadReactor<tif::v1::FitRequest>* TrustGrpcService::Fit(
    grpc::CallbackServerContext* context, tif::v1::Detector* response) {
  return new FitReactor(this, core_, fit_pool_, response, Authorization(context));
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
  return new StreamReactor(core_, &auth_, Authorization(context));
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
  return FinishStatus(context, core_->DeleteDetector(*request));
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
