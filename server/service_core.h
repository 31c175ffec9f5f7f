// The trust service without a transport: what every adapter (gRPC, REST) calls, so that both
// give the same answers under the same rules. It owns the rules that are not about one agent's
// state: who may call (auth), how many long calls a client may hold open (quota), where fits run
// (one bounded pool, whichever transport asked), and how a fit or a delete becomes durable
// (persistence before serving). Per-agent state, validation and atomic multi-agent steps are
// TrustCore's (server/trust_core.h). Thread-safe.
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

  TrustCore& core() const { return *core_; }
  const Limits& limits() const { return core_->limits(); }

  // OK when `caller` may act on `swarm` (empty: every swarm, for listing); see AuthPolicy.
  absl::Status Authorize(const Caller& caller, const std::string& swarm) const;

  // Who a caller is for its quota, from what the server has verified and never from what the
  // client merely claims: a configured bearer token ("token#n"), else a verified client
  // certificate ("cert:<name>"), else its IP address ("ip:<address>"; behind a proxy every
  // client has the proxy's). A made-up token counts as its address.
  std::string QuotaKey(const Caller& caller) const;

  // A lease on one of the caller's long calls, or RESOURCE_EXHAUSTED naming the limit.
  absl::StatusOr<StreamLease> OpenStream(const Caller& caller);

  // Queues `task` on the fit pool; RESOURCE_EXHAUSTED when its queue is full.
  absl::Status SubmitFit(std::function<void()> task);

  // Runs a whole fit: the core's fit, saving, then installing. When `abandoned` says so after
  // the fit (the caller went away), nothing is committed and the answer is CANCELLED.
  absl::StatusOr<tif::v1::Detector> FitAndCommit(FitSession& session,
                                                 const std::function<bool()>& abandoned = {});

  // Runs `work` (a fit that arrived whole, as REST's does) on the fit pool under the caller's
  // quota, held while it runs. `work` returns what answers the caller, which runs after the
  // quota is released (and must not touch the service: the caller may destroy it once
  // answered). RESOURCE_EXHAUSTED, and `work` is not run, when the queue is full or the caller
  // already has its quota.
  absl::Status RunFit(const Caller& caller, std::function<std::function<void()>()> work);

  // Removes the stored file, then the detector.
  absl::Status DeleteAndCommit(const tif::v1::DeleteDetectorRequest& request);

 private:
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
