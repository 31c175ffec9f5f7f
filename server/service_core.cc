#include "server/service_core.h"

#include <memory>
#include <utility>

#include "absl/strings/str_cat.h"
#include "proto/rpc_status.h"

namespace tif::server {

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

StreamLease& StreamLease::operator=(StreamLease&& other) noexcept {
  if (this != &other) {
    Release();
    quota_ = other.quota_;
    client_ = std::move(other.client_);
    other.quota_ = nullptr;
  }
  return *this;
}

void StreamLease::Release() {
  if (quota_ != nullptr) quota_->Release(client_);
  quota_ = nullptr;
}

const Limits& ServiceCore::limits() const { return core_->limits(); }

absl::Status ServiceCore::Authorize(CallContext& call, const std::string& swarm) const {
  if (call.authorized_ && call.authorized_swarm_ == swarm) return absl::OkStatus();
  absl::Status s = auth_.Check(swarm, call.caller_.authorization);
  if (s.ok()) {
    call.authorized_ = true;
    call.authorized_swarm_ = swarm;
  }
  return s;
}

absl::Status ServiceCore::Admit(CallContext& call, const std::string& swarm) const {
  return Authorize(call, swarm);
}

absl::StatusOr<tif::v1::ScoreResponse> ServiceCore::Score(
    CallContext& call, const tif::v1::ScoreRequest& request) const {
  if (auto s = Authorize(call, request.swarm()); !s.ok()) return s;
  return core_->Score(request);
}

absl::StatusOr<tif::v1::FilterResponse> ServiceCore::Filter(
    CallContext& call, const tif::v1::FilterRequest& request) {
  if (auto s = Authorize(call, request.swarm()); !s.ok()) return s;
  return core_->Filter(request);
}

absl::StatusOr<tif::v1::StreamFilterResponse> ServiceCore::StreamStep(
    CallContext& call, const tif::v1::StreamFilterRequest& request) {
  if (auto s = Authorize(call, request.swarm()); !s.ok()) return s;
  return core_->StreamStep(request);
}

absl::StatusOr<tif::v1::Detector> ServiceCore::GetDetector(
    CallContext& call, const tif::v1::GetDetectorRequest& request) const {
  tif::v1::GetDetectorRequest r = request;
  if (auto s = ResolveTarget(r); !s.ok()) return s;
  if (auto s = Authorize(call, r.swarm()); !s.ok()) return s;
  return core_->GetDetector(r);
}

absl::StatusOr<tif::v1::ListDetectorsResponse> ServiceCore::ListDetectors(
    CallContext& call, const tif::v1::ListDetectorsRequest& request) const {
  tif::v1::ListDetectorsRequest r = request;
  if (auto s = ResolveParent(r); !s.ok()) return s;
  if (auto s = Authorize(call, r.swarm()); !s.ok()) return s;
  return core_->ListDetectors(r);
}

absl::Status ServiceCore::ResetAgent(CallContext& call, const tif::v1::ResetAgentRequest& request) {
  tif::v1::ResetAgentRequest r = request;
  if (auto s = ResolveTarget(r); !s.ok()) return s;
  if (auto s = Authorize(call, r.swarm()); !s.ok()) return s;
  return core_->ResetAgent(r);
}

std::string ServiceCore::QuotaKey(const Caller& caller) const {
  std::string identity = auth_.Identity(caller.authorization);
  if (!identity.empty()) return identity;
  if (!caller.certificate_identity.empty()) return "cert:" + caller.certificate_identity;
  return "ip:" + caller.address;
}

absl::StatusOr<StreamLease> ServiceCore::OpenStream(const CallContext& call) {
  std::string client = QuotaKey(call.caller());
  if (!streams_.Acquire(client)) {
    return rpc::WithRetryInfo(
        absl::ResourceExhaustedError(
            absl::StrCat("this client already has ", streams_.max_per_client(),
                         " open fits and streams (the server's limit); close one first")),
        absl::Seconds(1));
  }
  return StreamLease(&streams_, std::move(client));
}

absl::Status ServiceCore::AddToFit(CallContext& call, FitSession& session,
                                   const tif::v1::FitRequest& request) {
  if (request.has_header()) {
    if (auto s = Authorize(call, request.header().swarm()); !s.ok()) return s;
  }
  return session.Add(request);
}

absl::Status ServiceCore::SubmitFit(std::function<void()> task) {
  if (!fit_pool_->Submit(std::move(task))) {
    return rpc::WithRetryInfo(
        absl::ResourceExhaustedError("too many fits are queued on this server; retry later"),
        absl::Seconds(2));
  }
  return absl::OkStatus();
}

absl::StatusOr<tif::v1::Detector> ServiceCore::FitAndCommit(
    CallContext& call, FitSession& session, const std::function<bool()>& abandoned) {
  // A session without a (valid) header names no swarm and cannot be fitted: the core's fit
  // refuses it with its own code.
  if (!session.header().swarm().empty()) {
    if (auto s = Authorize(call, session.header().swarm()); !s.ok()) return s;
  }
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
        DescribeModel(fitted->swarm, fitted->agent, *fitted->model, fitted->fit_seconds,
                      fitted->episodes);
    described.set_generation(generation);
    if (auto s = persistence_->Save(described, *fitted->model); !s.ok()) {
      return absl::Status(s.code(), absl::StrCat("the detector was fitted but could not be "
                                                 "stored, so the previous one (if any) keeps "
                                                 "serving: ", s.message()));
    }
  }
  return core_->Install(fitted->swarm, fitted->agent, std::move(fitted->model),
                        fitted->fit_seconds, generation, fitted->episodes);
}

absl::Status ServiceCore::RunFit(const CallContext& call,
                                 std::function<std::function<void()>(CallContext&)> work) {
  auto lease = OpenStream(call);
  if (!lease.ok()) return lease.status();
  // std::function needs a copyable callable; the lease lives in a shared slot.
  auto held = std::make_shared<StreamLease>(*std::move(lease));
  return SubmitFit([held, call = CallContext(call), work = std::move(work)]() mutable {
    const std::function<void()> answer = work(call);
    // The quota is released before the caller hears the answer: once it has, the service may
    // be gone (a test that stops the server, a shutdown).
    held->Release();
    answer();
  });
}

absl::Status ServiceCore::DeleteAndCommit(CallContext& call,
                                          const tif::v1::DeleteDetectorRequest& resolved) {
  tif::v1::DeleteDetectorRequest request = resolved;
  if (auto s = ResolveTarget(request); !s.ok()) return s;
  if (auto s = Authorize(call, request.swarm()); !s.ok()) return s;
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

}  // namespace tif::server
