#include "client/detection_metrics.h"

#include <algorithm>

namespace tif::client {

double DetectionCounts::precision() const {
  const int64_t flagged = true_positives + false_positives;
  return flagged == 0 ? 1.0 : static_cast<double>(true_positives) / flagged;
}

double DetectionCounts::recall() const {
  const int64_t positives = true_positives + false_negatives;
  return positives == 0 ? 1.0 : static_cast<double>(true_positives) / positives;
}

double DetectionCounts::f1() const {
  const double p = precision(), r = recall();
  return p + r == 0 ? 0.0 : 2 * p * r / (p + r);
}

double DetectionCounts::accuracy() const {
  return total() == 0 ? 1.0 : static_cast<double>(true_positives + true_negatives) / total();
}

double DetectionCounts::false_positive_rate() const {
  const int64_t clean = false_positives + true_negatives;
  return clean == 0 ? 0.0 : static_cast<double>(false_positives) / clean;
}

void DetectionCounts::Add(const DetectionCounts& o) {
  true_positives += o.true_positives;
  false_positives += o.false_positives;
  true_negatives += o.true_negatives;
  false_negatives += o.false_negatives;
  longest_false_alarm_run = std::max(longest_false_alarm_run, o.longest_false_alarm_run);
  false_alarm_runs += o.false_alarm_runs;
}

void DetectionTally::CloseRun(int64_t length) {
  counts_.longest_false_alarm_run = std::max(counts_.longest_false_alarm_run, length);
  if (length >= 2) ++counts_.false_alarm_runs;
}

void DetectionTally::Observe(int receiver, const sim::Inbox& inbox) {
  for (int j = 0; j < static_cast<int>(inbox.messages.size()); ++j) {
    if (j == receiver) continue;
    const sim::ReceivedMessage& m = inbox.messages[j];
    int64_t& run = runs_[{receiver, j}];
    if (m.compromised) {
      (m.flagged ? counts_.true_positives : counts_.false_negatives) += 1;
    } else {
      (m.flagged ? counts_.false_positives : counts_.true_negatives) += 1;
    }
    if (!m.compromised && m.flagged) {
      ++run;
    } else if (run > 0) {
      CloseRun(run);
      run = 0;
    }
  }
}

void DetectionTally::Observe(const std::vector<sim::Inbox>& inboxes) {
  for (int i = 0; i < static_cast<int>(inboxes.size()); ++i) Observe(i, inboxes[i]);
}

DetectionCounts DetectionTally::Finish() {
  for (auto& [key, run] : runs_) {
    if (run > 0) CloseRun(run);
    run = 0;
  }
  return counts_;
}

}  // namespace tif::client
