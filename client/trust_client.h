// The simulation client's side of the trust service: a gRPC client (a remote server, or the
// embedded one of server/embedded_server.h), and the TIF arm as an inbox filter that sends each
// whole swarm step through one StreamFilter request.
#ifndef TIF_CLIENT_TRUST_CLIENT_H_
#define TIF_CLIENT_TRUST_CLIENT_H_

#include <atomic>
#include <functional>
#include <map>
#include <utility>
#include <memory>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "absl/time/time.h"
#include "client/baseline_filters.h"
#include "grpcpp/grpcpp.h"
#include "models/agent_filter.h"
#include "proto/convert.h"
#include "tif/v1/trust_service.grpc.pb.h"

namespace tif::client {

// A detector spec for the simulator's messages ([x, y, vx, vy] in 2D, [x, y, z, vx, vy, vz] in
// 3D: positions first, velocities after them), every other field left to the service's defaults.
tif::v1::DetectorSpec SwarmDetectorSpec(double dt = 0.1, int spatial_dims = 2);

// Every call carries its swarm in this metadata header, so an L7 proxy in front of several
// replicas (Envoy with ring-hash routing, docker/k8s/) keeps a swarm's agents on one replica.
inline constexpr char kSwarmRoutingHeader[] = "x-tif-swarm";

// How the client rides out a service that went away (a restart, a replica rescheduled): calls
// that fail with UNAVAILABLE are retried after exponentially growing pauses, up to
// `max_attempts` in all. Fit is safe to repeat (a refit gives the same detector); a filter
// stream is reopened and the step resent, and the restarted server treats it as the first step
// of that agent's history (recovery state lives only in memory, docs/operations.md "Scaling past
// one machine").
struct RetryPolicy {
  int max_attempts = 10;
  absl::Duration initial_backoff = absl::Milliseconds(100);
  double multiplier = 2.0;
  absl::Duration max_backoff = absl::Seconds(3);
};

class TrustClient {
 public:
  // `token` is sent as a bearer token when non-empty; `credentials` null means plaintext
  // (common/channel_security.h makes TLS and mutual-TLS ones).
  TrustClient(const std::string& address, std::string token = "", RetryPolicy retry = {},
              std::shared_ptr<grpc::ChannelCredentials> credentials = nullptr);

  // Runs `call` until it returns anything but UNAVAILABLE or the attempts run out, sleeping
  // with backoff in between; `what` names the call in the retry messages on stderr.
  absl::Status WithRetries(const std::string& what, const std::function<absl::Status()>& call) const;
  // Retries so far (for tests and reports).
  int retries() const { return retries_.load(); }

  // Streams the baseline of one agent to Fit.
  // `calibration`: clean episodes that only set the threshold (BaselineFrame.calibration).
  absl::StatusOr<tif::v1::Detector> Fit(const std::string& swarm, const std::string& agent,
                                        const tif::v1::DetectorSpec& spec,
                                        const std::vector<Episode>& baseline,
                                        const std::vector<Episode>& calibration = {});

  class Stream {
   public:
    ~Stream();
    absl::StatusOr<tif::v1::StreamFilterResponse> Step(const tif::v1::StreamFilterRequest& r);
    absl::Status Close();

   private:
    friend class TrustClient;
    grpc::ClientContext context_;
    std::unique_ptr<grpc::ClientReaderWriter<tif::v1::StreamFilterRequest,
                                             tif::v1::StreamFilterResponse>>
        stream_;
    bool closed_ = false;
  };
  // A filter stream for the agents of `swarm` (the routing header is per call).
  std::unique_ptr<Stream> OpenStream(const std::string& swarm);

 private:
  // Adds the bearer token and the swarm routing header.
  void Prepare(grpc::ClientContext& context, const std::string& swarm) const;
  // One attempt of Fit.
  absl::StatusOr<tif::v1::Detector> FitOnce(const std::string& swarm, const std::string& agent,
                                            const tif::v1::DetectorSpec& spec,
                                            const std::vector<Episode>& baseline,
                                            const std::vector<Episode>& calibration);
  std::shared_ptr<grpc::Channel> channel_;
  std::unique_ptr<tif::v1::TrustService::Stub> stub_;
  std::string token_;
  RetryPolicy retry_;
  mutable std::atomic<int> retries_{0};
};

// The TIF arm: agent i of `swarm` is "drone_<i>"; every step is one StreamFilter request with
// every drone's frame (reset at step 0). Verdicts replace payloads and set `flagged`.
// A withheld verdict (untrusted, nothing to recover from) shows the policy, with kHoldLastShown,
// what it was shown for that sender the step before; at a sender's first step there is nothing
// before, and the received message stays. kPassReceived keeps the received message (the paper's
// protocol: an unrecoverable message passes).
class ServiceFilter final : public ResettableFilter, public TrustProbe {
 public:
  enum class Withheld { kHoldLastShown, kPassReceived };
  ServiceFilter(TrustClient* client, std::string swarm,
                Withheld withheld = Withheld::kHoldLastShown)
      : client_(client), swarm_(std::move(swarm)), withheld_(withheld) {}
  absl::Status Filter(int step, std::vector<sim::Inbox>& inboxes) override;
  void Reset() override { stream_.reset(); }
  // A score-only request on the episode's stream (Score semantics: nothing is committed).
  absl::StatusOr<ProbeFlags> Probe(int step, const std::vector<sim::Inbox>& inboxes) override;

 private:
  // The swarm step as one request: every drone's frame.
  tif::v1::StreamFilterRequest StepRequest(int step, const std::vector<sim::Inbox>& inboxes) const;
  // Sends `request` on the episode's stream, reopening it on failure (with retries).
  absl::StatusOr<tif::v1::StreamFilterResponse> Send(const tif::v1::StreamFilterRequest& request);

  TrustClient* client_;
  std::string swarm_;
  Withheld withheld_;
  std::unique_ptr<TrustClient::Stream> stream_;
  std::map<std::pair<int, int>, Eigen::VectorXd> last_shown_;  // (receiver, sender)
};

}  // namespace tif::client

#endif  // TIF_CLIENT_TRUST_CLIENT_H_
