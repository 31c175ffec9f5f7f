// Detection quality against ground truth, counted message by message: positive = compromised.
// Cascades are runs of consecutive untrusted decisions on clean messages from one sender to one
// receiver: in closed loop a recovered message changes what the policy does, and so every later
// message, so false alarms can chain.
#ifndef TIF_CLIENT_DETECTION_METRICS_H_
#define TIF_CLIENT_DETECTION_METRICS_H_

#include <cstdint>
#include <map>
#include <utility>
#include <vector>

#include "sim/channel.h"

namespace tif::client {

struct DetectionCounts {
  int64_t true_positives = 0;
  int64_t false_positives = 0;
  int64_t true_negatives = 0;
  int64_t false_negatives = 0;
  int64_t longest_false_alarm_run = 0;
  int64_t false_alarm_runs = 0;  // runs of length >= 2

  int64_t total() const {
    return true_positives + false_positives + true_negatives + false_negatives;
  }
  double precision() const;  // 1 when nothing was flagged
  double recall() const;     // 1 when nothing was compromised
  double f1() const;
  double accuracy() const;
  double false_positive_rate() const;  // flagged clean / clean
  void Add(const DetectionCounts& other);
};

// Accumulates one episode's decisions (the inboxes after the filter, whose `flagged` is the
// decision and `compromised` the truth). Not thread-safe.
class DetectionTally {
 public:
  void Observe(const std::vector<sim::Inbox>& inboxes);
  void Observe(int receiver, const sim::Inbox& inbox);
  DetectionCounts Finish();  // closes open runs

 private:
  void CloseRun(int64_t length);
  DetectionCounts counts_;
  std::map<std::pair<int, int>, int64_t> runs_;  // (receiver, sender) -> current false-alarm run
};

}  // namespace tif::client

#endif  // TIF_CLIENT_DETECTION_METRICS_H_
