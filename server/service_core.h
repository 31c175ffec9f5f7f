// The trust service without a transport, and the only door to it: every adapter (gRPC, REST)
// turns its calls into the entry points below, so both give the same answers under the same
// rules. Each entry point resolves the request's names, authorizes the caller on the swarm it
// names and then runs, so a transport cannot act on an agent without the core having checked who
// asks. The core also owns the rules that are not about one agent's state: how many long calls a
// client may hold open (quota), where fits run (one bounded pool, whichever transport asked), and
// how a fit or a delete becomes durable (persistence before serving). Per-agent state,
// validation and atomic multi-agent steps are TrustCore's (server/trust_core.h), which only the
// core and the composition (server/service_host.h) see. Thread-safe.
#ifndef TIF_SERVER_SERVICE_CORE_H_
#define TIF_SERVER_SERVICE_CORE_H_

#include <functional>
#include <map>
#include <mutex>
#include <string>

#include "absl/base/thread_annotations.h"
#include "absl/status/statusor.h"
#include "server/auth.h"
#include "server/trust_core.h"
#include "server/work_pool.h"
#include "tif/v1/trust_service.pb.h"

namespace tif::server {

// Where fitted detectors are made durable (server/detector_store.h). The service saves a fitted
// model before it installs it, so a Fit that returns OK survives a crash and a model that could
// not be saved is never served; it removes the file before it deletes the detector, so a deleted
// detector does not come back at the next start.
class DetectorPersistence {
 public:
  virtual ~DetectorPersistence() = default;
  virtual absl::Status Save(const tif::v1::Detector& detector, const FilterModel& model) const = 0;
  virtual absl::Status Remove(const std::string& swarm, const std::string& agent) const = 0;
};

// Who is calling, as the transport saw it.
struct Caller {
  std::string authorization;          // the "authorization" header as sent, empty when absent
  std::string certificate_identity;   // a verified client certificate's name (mutual TLS)
  std::string address;                // the peer's IP address
};

// One call as the core sees it: the caller, and the swarm the core has authorized it on. An
// adapter makes one per call (a stream is one call) and passes it to every entry point; only the
// core records an authorization, so an entry point cannot be reached past it. A call authorized
// on a swarm is not checked again for that swarm (once per call); any other swarm is checked.
// Not thread-safe: one call is served by one thread at a time.
class CallContext {
 public:
  explicit CallContext(Caller caller) : caller_(std::move(caller)) {}
  const Caller& caller() const { return caller_; }

 private:
  friend class ServiceCore;
  Caller caller_;
  bool authorized_ = false;
  std::string authorized_swarm_;  // meaningful when authorized_; empty is "every swarm"
};

// Open long calls (Fit and StreamFilter streams, REST fits) per client, so one client cannot
// hold every reactor or fill the fit queue. Thread-safe.
class StreamQuota {
 public:
  explicit StreamQuota(int max_per_client) : max_(max_per_client) {}
  // False when the client already has max_per_client open streams (0: no limit).
  bool Acquire(const std::string& client);
  void Release(const std::string& client);
  int max_per_client() const { return max_; }

 private:
  const int max_;
  std::mutex mu_;
  std::map<std::string, int> open_ ABSL_GUARDED_BY(mu_);
};

class ServiceCore;

// One open long call's share of its client's quota, given back when the lease is destroyed or
// released. Move-only.
class StreamLease {
 public:
  StreamLease() = default;
  StreamLease(StreamLease&& other) noexcept { *this = std::move(other); }
  StreamLease& operator=(StreamLease&& other) noexcept;
  ~StreamLease() { Release(); }
  void Release();

 private:
  friend class ServiceCore;
  StreamLease(StreamQuota* quota, std::string client) : quota_(quota), client_(std::move(client)) {}
  StreamQuota* quota_ = nullptr;
  std::string client_;
};

class ServiceCore {
 public:
  // Not owned; all must outlive the service. `persistence` may be null (in memory only).
  ServiceCore(TrustCore* core, WorkPool* fit_pool, const DetectorPersistence* persistence = nullptr,
              AuthGate auth = {}, int max_streams_per_client = 64)
      : core_(core),
        fit_pool_(fit_pool),
        persistence_(persistence),
        auth_(std::move(auth)),
        streams_(max_streams_per_client) {}

  const Limits& limits() const;

  // Authorizes `call` on `swarm` (empty: every swarm, for listing; see AuthPolicy) ahead of its
  // request, for a transport that knows the swarm before it decodes the rest (REST's path): an
  // unauthorized caller's body is then never parsed. The entry points authorize in any case.
  absl::Status Admit(CallContext& call, const std::string& swarm) const;

  // The entry points. Each resolves the request's names (ResolveTarget / ResolveParent),
  // authorizes `call` on its swarm (UNAUTHENTICATED, PERMISSION_DENIED), then runs TrustCore's
  // operation with its codes.
  absl::StatusOr<tif::v1::ScoreResponse> Score(CallContext& call,
                                               const tif::v1::ScoreRequest& request) const;
  absl::StatusOr<tif::v1::FilterResponse> Filter(CallContext& call,
                                                 const tif::v1::FilterRequest& request);
  absl::StatusOr<tif::v1::StreamFilterResponse> StreamStep(
      CallContext& call, const tif::v1::StreamFilterRequest& request);
  absl::StatusOr<tif::v1::Detector> GetDetector(CallContext& call,
                                                const tif::v1::GetDetectorRequest& request) const;
  absl::StatusOr<tif::v1::ListDetectorsResponse> ListDetectors(
      CallContext& call, const tif::v1::ListDetectorsRequest& request) const;
  absl::Status ResetAgent(CallContext& call, const tif::v1::ResetAgentRequest& request);
  // Removes the stored file, then the detector.
  absl::Status DeleteAndCommit(CallContext& call, const tif::v1::DeleteDetectorRequest& request);

  // Fits. A Fit stream is: OpenStream (the caller's quota), AddToFit for every request (the
  // header is authorized before it is taken), then FitAndCommit on the fit pool (SubmitFit).

  // A lease on one of the caller's long calls, or RESOURCE_EXHAUSTED naming the limit.
  absl::StatusOr<StreamLease> OpenStream(const CallContext& call);
  // Authorizes a header's swarm, then adds the request to `session` (FitSession::Add's codes).
  absl::Status AddToFit(CallContext& call, FitSession& session, const tif::v1::FitRequest& request);
  // Queues `task` on the fit pool; RESOURCE_EXHAUSTED when its queue is full.
  absl::Status SubmitFit(std::function<void()> task);
  // Runs a whole fit: authorization on the session's swarm, the core's fit, saving, then
  // installing. When `abandoned` says so after the fit (the caller went away), nothing is
  // committed and the answer is CANCELLED.
  absl::StatusOr<tif::v1::Detector> FitAndCommit(CallContext& call, FitSession& session,
                                                 const std::function<bool()>& abandoned = {});
  // Runs `work` (a fit that arrived whole, as REST's does) on the fit pool under the caller's
  // quota, held while it runs; `work` gets its own copy of `call` for the core calls it makes.
  // `work` returns what answers the caller, which runs after the quota is released (and must
  // not touch the service: the caller may destroy it once answered). RESOURCE_EXHAUSTED, and
  // `work` is not run, when the queue is full or the caller already has its quota.
  absl::Status RunFit(const CallContext& call,
                      std::function<std::function<void()>(CallContext&)> work);

  // Who a caller is for its quota, from what the server has verified and never from what the
  // client merely claims: a configured bearer token ("token#n"), else a verified client
  // certificate ("cert:<name>"), else its IP address ("ip:<address>"; behind a proxy every
  // client has the proxy's). A made-up token counts as its address.
  std::string QuotaKey(const Caller& caller) const;

 private:
  // What every entry point calls first; OK at once for a swarm `call` is already authorized on.
  absl::Status Authorize(CallContext& call, const std::string& swarm) const;

  TrustCore* core_;
  WorkPool* fit_pool_;
  const DetectorPersistence* persistence_;
  AuthGate auth_;
  StreamQuota streams_;
  // Save + install (and remove + delete) of one agent must not interleave with another's on the
  // same agent, or the file and the served model could come from different fits.
  std::mutex commit_mu_;
};

}  // namespace tif::server

#endif  // TIF_SERVER_SERVICE_CORE_H_
