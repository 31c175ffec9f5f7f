// Message fields that wrap around, learned from the baseline: a heading in radians or degrees,
// a sequence counter modulo 256.
//
// Why. The schema names only the position and velocity blocks; a user's messages carry other
// fields the dynamics model learns as they come (a clock, a battery level, a heading). A heading
// that crosses its range's end jumps by a whole turn in one step. Taken as a plain number, that
// jump is the largest one-step change the baseline shows: it inflates the field's learned noise
// tenfold, and since a flight on a curving path crosses the end about once per turn (around 1% of
// messages on the family's telemetry members, as many as the whole false-alarm budget), the
// calibrated threshold has to let every crossing through, so it lets most compromises through
// too. Taken the short way round, the crossing is an ordinary small change.
//
// The rule (Find): a field outside the kinematic blocks is periodic when some of its one-step
// changes span more than half its observed range, and taking every change modulo a period P
// (the range stretched by one average gap between its distinct values, 256 for a counter 0..255,
// or the angle unit that is within 1% of: 2 pi, pi, 360, 180) leaves 99% of them under P / 4.
// Noise spread over a range (a uniform random field) fails that test, and a level that only
// drifts (a battery, a clock) never jumps.
#ifndef TIF_MODELS_PERIODIC_FIELDS_H_
#define TIF_MODELS_PERIODIC_FIELDS_H_

#include <vector>

#include "Eigen/Core"
#include "absl/status/status.h"
#include "models/message_schema.h"

namespace tif {

struct PeriodicField {
  int index = 0;       // into the message
  double low = 0;      // the observed range's start: values are shown in [low, low + period)
  double period = 0;   // > 0
};

class PeriodicFields {
 public:
  // The periodic fields of the pairs (previous.col(i), next.col(i)) of consecutive messages.
  static PeriodicFields Find(const Eigen::MatrixXd& previous, const Eigen::MatrixXd& next,
                             const MessageSchema& schema);

  bool empty() const { return fields_.empty(); }
  const std::vector<PeriodicField>& fields() const { return fields_; }

  // A difference of two messages (or of a message and a prediction), each periodic field's the
  // short way round: into [-period / 2, period / 2).
  void WrapDifference(Eigen::Ref<Eigen::VectorXd> difference) const;
  // The same for every column of `differences`.
  void WrapDifferences(Eigen::Ref<Eigen::MatrixXd> differences) const;
  // A message-shaped estimate (a prediction that moved past the range's end) with each periodic
  // field back in [low, low + period), as the sender's messages hold it.
  void WrapValues(Eigen::Ref<Eigen::VectorXd> message) const;

  // INVALID_ARGUMENT naming the field: an index outside a message of `message_size`, or inside
  // the kinematic blocks, twice, or a period that is not finite and positive.
  absl::Status Validate(const MessageSchema& schema) const;

  // The stored fields, in order (models/stored_format.h).
  template <typename Fields, typename Self>
  static void StoredFields(Fields& f, Self& self) {
    f.Sequence("periodic fields", self.fields_, 4096, [&f](auto& field) {
      f.Field("periodic field index", field.index);
      f.Field("periodic field low", field.low);
      f.Field("periodic field period", field.period);
    });
  }

 private:
  std::vector<PeriodicField> fields_;  // by index
};

}  // namespace tif

#endif  // TIF_MODELS_PERIODIC_FIELDS_H_
