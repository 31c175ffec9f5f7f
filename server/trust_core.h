// The trust service's core, independent of the transport: the registry of per-agent filters and
// every operation of tif.v1.TrustService on protobuf messages. It knows nothing of callers: the
// service core (server/service_core.h) authorizes every call before it reaches this one, and the
// adapters reach it only through the service core.
//
// Concurrency (std::mutex and std::shared_mutex, which ThreadSanitizer can follow; Debian's
// Abseil is not instrumented): the registry map is guarded by one mutex held only to look up, insert or remove
// an agent's slot; each slot has its own mutex (shared for Score, exclusive for Filter and for
// swapping the model), so calls on different agents never wait for each other. Fitting happens
// outside every lock; a refit swaps the slot's model under its lock, so calls already inside
// finish on the old model.
#ifndef TIF_SERVER_TRUST_CORE_H_
#define TIF_SERVER_TRUST_CORE_H_

#include <chrono>
#include <cstdint>
#include <map>
#include <set>
#include <memory>
#include <mutex>
#include <shared_mutex>
#include <string>
#include <utility>
#include <vector>

#include "absl/base/thread_annotations.h"
#include "absl/status/statusor.h"
#include "models/agent_filter.h"
#include "tif/v1/trust_service.pb.h"

namespace tif::server {

// How many episodes a Fit sent (Detector.baseline_episodes and calibration_episodes).
struct FitEpisodes {
  int baseline = 0;
  int calibration = 0;
};

struct Limits {
  int max_agents = 10000;                    // fitted agents over all swarms
  int64_t max_baseline_vectors = 2'000'000;  // messages in one Fit's baseline
  int max_message_values = 1024;             // values in one message
  int max_senders = 256;                     // messages in one frame
  int max_frames_per_request = 1024;         // agent frames in one stream request
};

// Collects a Fit stream's requests into a baseline, enforcing the limits as it goes so that an
// oversized upload is refused early. Not thread-safe (one per Fit call).
class FitSession {
 public:
  explicit FitSession(const Limits& limits) : limits_(limits) {}
  // INVALID_ARGUMENT for a header that is missing, repeated or invalid, frames out of order,
  // malformed messages; RESOURCE_EXHAUSTED past max_baseline_vectors.
  absl::Status Add(const tif::v1::FitRequest& request);
  // OK once a header and at least one baseline frame came; INVALID_ARGUMENT otherwise.
  absl::Status Finish();

  const tif::v1::FitHeader& header() const { return header_; }
  const FilterSpec& spec() const { return spec_; }
  const std::vector<Episode>& baseline() const { return baseline_; }
  // Frames marked `calibration`: clean episodes that only set the threshold.
  const std::vector<Episode>& calibration() const { return calibration_; }

 private:
  Limits limits_;
  bool has_header_ = false;
  tif::v1::FitHeader header_;
  FilterSpec spec_;
  std::vector<Episode> baseline_;
  std::vector<Episode> calibration_;
  std::map<std::pair<bool, uint32_t>, size_t> episode_index_;  // (calibration, episode id)
  int64_t vectors_ = 0;
};

// Told about what the core does, for metrics. Calls come from RPC threads, concurrently.
class CoreObserver {
 public:
  virtual ~CoreObserver() = default;
  // What one agent's frame gave: messages by decision, recoveries, senders missing from the
  // frame (predicted), and the condition scale its detector applied.
  struct VerdictCounts {
    int trusted = 0;
    int untrusted = 0;
    int recovered = 0;
    int missing = 0;
    double condition_scale = 1;
  };
  // One agent's frame was scored (and, for Filter, recovered) in `seconds`.
  virtual void OnVerdicts(const std::string& swarm, const VerdictCounts& counts,
                          const std::string& recovery_method, double seconds) = 0;
  virtual void OnFit(double seconds) = 0;
  virtual void OnDetectorCount(int count) = 0;
};

class TrustCore {
 public:
  explicit TrustCore(const Limits& limits = {}) : limits_(limits) {}

  // Not owned; set before serving.
  void set_observer(CoreObserver* observer) { observer_ = observer; }

  const Limits& limits() const { return limits_; }

  // A fitted model not yet installed (so it can be made durable first).
  struct FittedModel {
    std::string swarm;
    std::string agent;
    std::shared_ptr<const FilterModel> model;
    double fit_seconds = 0;
    FitEpisodes episodes;
  };
  // Fits a filter from a finished session (CPU-heavy: call it off the RPC threads) without
  // installing it.
  absl::StatusOr<FittedModel> FitModel(FitSession& session) const;
  // FitModel, then Install: replaces the agent's previous model atomically.
  // RESOURCE_EXHAUSTED past max_agents.
  absl::StatusOr<tif::v1::Detector> Fit(FitSession& session);
  // Installs an already fitted model (restore from disk). Same checks as Fit. `generation` 0
  // takes the next one; another (a stored detector's, or one from ReserveGeneration) is kept,
  // and later generations are larger, so a generation never repeats across restarts.
  absl::StatusOr<tif::v1::Detector> Install(const std::string& swarm, const std::string& agent,
                                            std::shared_ptr<const FilterModel> model,
                                            double fit_seconds, uint64_t generation = 0,
                                            FitEpisodes episodes = {});
  // A generation for a fit that is made durable before it is installed.
  uint64_t ReserveGeneration();

  absl::StatusOr<tif::v1::ScoreResponse> Score(const tif::v1::ScoreRequest& request) const;
  absl::StatusOr<tif::v1::FilterResponse> Filter(const tif::v1::FilterRequest& request);
  absl::StatusOr<tif::v1::StreamFilterResponse> StreamStep(
      const tif::v1::StreamFilterRequest& request);
  absl::StatusOr<tif::v1::Detector> GetDetector(const tif::v1::GetDetectorRequest& request) const;
  absl::StatusOr<tif::v1::ListDetectorsResponse> ListDetectors(
      const tif::v1::ListDetectorsRequest& request) const;
  absl::Status DeleteDetector(const tif::v1::DeleteDetectorRequest& request);
  absl::Status ResetAgent(const tif::v1::ResetAgentRequest& request);

  // The fitted model of an agent (for persistence), or NOT_FOUND.
  absl::StatusOr<std::shared_ptr<const FilterModel>> Model(const std::string& swarm,
                                                           const std::string& agent) const;
  int num_agents() const;

 private:
  struct Slot {
    mutable std::shared_mutex mu;
    std::unique_ptr<AgentFilter> filter ABSL_GUARDED_BY(mu);
    tif::v1::Detector detector ABSL_GUARDED_BY(mu);
  };
  using Key = std::pair<std::string, std::string>;

  absl::StatusOr<std::shared_ptr<Slot>> Find(const std::string& swarm,
                                             const std::string& agent) const;
  absl::Status CheckFrame(const tif::v1::Frame& frame) const;
  void Observe(const std::string& swarm, const FrameVerdict& verdict, RecoveryMethod method,
               std::chrono::steady_clock::time_point started) const;
  void ObserveCount() const;

  CoreObserver* observer_ = nullptr;
  Limits limits_;
  mutable std::mutex mu_;
  std::map<Key, std::shared_ptr<Slot>> slots_ ABSL_GUARDED_BY(mu_);
  // Agents whose detector was deleted: calls on them are FAILED_PRECONDITION (known agent, no
  // detector) rather than NOT_FOUND (never fitted). A refit removes the entry.
  std::set<Key> deleted_ ABSL_GUARDED_BY(mu_);
  uint64_t next_generation_ ABSL_GUARDED_BY(mu_) = 1;
};

// INVALID_ARGUMENT unless `id` is 1..128 characters of [A-Za-z0-9_.-] (no path separators, so
// ids are safe as file names). `field` names it in the message.
absl::Status ValidateId(const std::string& id, const std::string& field);

// A request that names one agent names it by `name` ("swarms/{swarm}/agents/{agent}") or by
// `swarm` and `agent` (v1's first form); this fills in the other form. INVALID_ARGUMENT, with a
// BadRequest on "name", for a malformed name or one that disagrees with swarm and agent.
absl::Status ResolveAgentName(std::string* name, std::string* swarm, std::string* agent);
template <typename Request>
absl::Status ResolveTarget(Request& r) {
  return ResolveAgentName(r.mutable_name(), r.mutable_swarm(), r.mutable_agent());
}
// ListDetectors' `parent` ("swarms/{swarm}", "swarms/-" or empty for every swarm) into `swarm`,
// and the other way round; INVALID_ARGUMENT for a malformed parent or one that disagrees.
absl::Status ResolveParent(tif::v1::ListDetectorsRequest& r);

inline constexpr int kMaxPageSize = 1000;  // also the default page size

// The description of a fitted model (generation unset: Install assigns it).
tif::v1::Detector DescribeModel(const std::string& swarm, const std::string& agent,
                                const FilterModel& model, double fit_seconds,
                                FitEpisodes episodes = {});

}  // namespace tif::server

#endif  // TIF_SERVER_TRUST_CORE_H_
