// Recovery of an untrusted message from the sender's trusted history (paper 5.3), per
// (receiver, sender) link with bounded memory.
//   kHistoricalAverage  component-wise mean of the last `window` trusted messages (default 5)
//   kTrendExtrapolation last trusted + (last - second last) / gap * steps since last: linear,
//                       one step forward for consecutive messages
//   kHoldLast           the last trusted message, the plain reference
//   kMotionModel        the last trusted message with its position advanced by its velocity for
//                       the elapsed time (constant velocity); needs a schema with both blocks
//   kModel              the dynamics detector's estimate of the sender's state (dynamics_model.h);
//                       only with that detector, which keeps the state (SenderHistory returns
//                       nullopt for it)
// Before enough history exists: with no trusted message there is nothing to recover from and the
// received message is passed on (Recover returns nullopt); trend extrapolation with one trusted
// message holds it.
// Fields that wrap around (periodic_fields.h: a heading) are averaged and extrapolated the short
// way round and recovered within their range: the mean of headings just either side of pi is pi,
// not 0.
#ifndef TIF_MODELS_RECOVERY_H_
#define TIF_MODELS_RECOVERY_H_

#include <cstdint>
#include <deque>
#include <optional>
#include <string>

#include "Eigen/Core"
#include "absl/status/statusor.h"
#include "models/message_schema.h"
#include "models/periodic_fields.h"

namespace tif {

enum class RecoveryMethod : uint32_t {
  kHistoricalAverage = 0,
  kTrendExtrapolation = 1,
  kHoldLast = 2,
  kMotionModel = 3,
  kModel = 4,
};

std::string RecoveryMethodName(RecoveryMethod m);
absl::StatusOr<RecoveryMethod> RecoveryMethodByName(const std::string& name);

// Not thread-safe: owned by one per-agent filter under its lock.
class SenderHistory {
 public:
  explicit SenderHistory(int window = 5) : window_(window < 2 ? 2 : window) {}

  void AddTrusted(int64_t step, const Eigen::VectorXd& message);
  void Clear() { trusted_.clear(); }
  bool empty() const { return trusted_.empty(); }
  size_t size() const { return trusted_.size(); }

  // The recovered message for `step`, or nullopt without trusted history. `periodic` (may be
  // null): the fields that wrap around.
  // REQUIRES: schema has position and velocity when method is kMotionModel.
  std::optional<Eigen::VectorXd> Recover(RecoveryMethod method, int64_t step,
                                         const MessageSchema& schema,
                                         const PeriodicFields* periodic = nullptr) const;

 private:
  struct Entry {
    int64_t step;
    Eigen::VectorXd message;
  };
  int window_;
  std::deque<Entry> trusted_;  // oldest first, at most window_ entries
};

}  // namespace tif

#endif  // TIF_MODELS_RECOVERY_H_
