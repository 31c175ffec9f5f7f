// Spatio-temporal consistency features (the paper's Table 1), computed for one received message
// from what the receiving agent holds: its own state, this step's messages of every sender, and
// a per-sender temporal reference (an earlier message of the same sender).
//
// Notation: m the message under test (D values), r the sender's reference message, g >= 1 the
// number of steps between them, K the number of other messages in the frame (the other senders'
// messages plus the receiver's own state), p/v the position/velocity blocks of the schema (P
// dims), dt the schema's time step. Groups and their layout, in this order in the vector:
//
//   T  temporal (generic), D + 1 values:
//        [0]       |delta|              delta = (m - r) / g   (change per step)
//        [1, D+1)  delta                component-wise change; when the schema has position and
//                                       velocity, their x-y components are expressed in the
//                                       heading frame (x along the heading, y to its left), see
//                                       below
//   M  motion (needs position and velocity), 2 values:
//        [0]       |v(m)|               reported speed
//        [1]       |(p(m) - p(r)) / g - v(r) dt|   position change vs. the one predicted from
//                                                   the reference's velocity
//   I  inter-agent (generic), K + 3 values:
//        [0, K)    |m - o_k| over the K other messages, sorted ascending (so the vector does not
//                  depend on which sender sent what: one detector serves every sender)
//        [K]       mean, [K+1] max, [K+2] min of those distances
//   F  formation-aware (needs position and velocity), 2 values:
//        [0]       |p(m) - c|           c the centroid of all positions in the frame
//        [1]       cos(v(m), v_bar)     v_bar the mean velocity of the frame; 1 when either
//                                       vector is shorter than 1e-6 (nothing to disagree with)
//   A  anomaly pattern (mixed), 2 values, 3 with position and velocity:
//        [0]       variance of m's components (population variance)
//        [1]       max_i |m_i| / (mean_i |m_i| + 1e-9)   extreme value ratio
//        [2]       |p(m)| / (|v(m)| + 1e-3)             position vs. velocity magnitude ratio
//
// Heading frame. Normal flight along one heading gives one tight cluster of change vectors per
// heading; a baseline of 100 missions covers the circle of headings sparsely, and an unseen heading
// then looks novel for a whole episode. Rotating the x-y components of the change into the frame
// of the receiver's own velocity (its own state is trustworthy; without one, the mean reported
// velocity) removes that dependence, because the physics of the swarm does not depend on where
// north is. Below 0.05 m/s (hovering) no rotation is applied: the change is then near zero anyway.
// Every other feature is a norm, a cosine or a distance and needs no frame.
//
// Temporal reference. Before a sender's first message of an episode there is none: r = m, g = 1
// (every temporal term is zero). The filter decides what r is afterwards (agent_filter.h): by
// default the sender's last *trusted* message, so that a compromised message never becomes the
// yardstick for the next one.
#ifndef TIF_MODELS_FEATURES_H_
#define TIF_MODELS_FEATURES_H_

#include <cstdint>
#include <string>
#include <vector>

#include "Eigen/Core"
#include "absl/status/statusor.h"
#include "models/message_schema.h"

namespace tif {

enum FeatureGroup : uint32_t {
  kTemporal = 1u << 0,
  kMotion = 1u << 1,
  kInterAgent = 1u << 2,
  kFormation = 1u << 3,
  kAnomaly = 1u << 4,
};

// The twelve named configurations of the paper's Table 2, e.g. "comprehensive" = T|M|I|F.
struct FeatureConfiguration {
  std::string name;
  uint32_t groups = 0;
};
const std::vector<FeatureConfiguration>& NamedConfigurations();
// INVALID_ARGUMENT listing the valid names when `name` is unknown.
absl::StatusOr<FeatureConfiguration> ConfigurationByName(const std::string& name);

// One message to score, with everything its features need. All vectors follow the schema.
struct MessageContext {
  const Eigen::VectorXd* message = nullptr;
  const Eigen::VectorXd* reference = nullptr;  // null: no earlier message (first of episode)
  int64_t steps_since_reference = 1;
  // The other messages of the same step (the other senders' and the receiver's own state).
  std::vector<const Eigen::VectorXd*> others;
  // Unit x-y heading (cos, sin) for the heading frame; (1, 0) means no rotation.
  Eigen::Vector2d heading = Eigen::Vector2d::UnitX();
};

// The heading of a frame: the direction of `own`'s velocity if it is present and faster than
// 0.05 m/s, else of the mean velocity of `messages`, else (1, 0). Identity without kinematics.
Eigen::Vector2d FrameHeading(const MessageSchema& schema, const Eigen::VectorXd* own,
                             const std::vector<Eigen::VectorXd>& messages);

// Immutable; Extract is safe to call concurrently.
class FeatureExtractor {
 public:
  // INVALID_ARGUMENT when the schema is invalid, the configuration names a group the schema
  // cannot support (motion/formation without position and velocity) or groups is empty.
  // `num_others` is K, fixed at fit time (the number of peers plus one for the own state).
  static absl::StatusOr<FeatureExtractor> Create(const FeatureConfiguration& configuration,
                                                 const MessageSchema& schema, int num_others);

  int dimension() const { return dimension_; }
  const FeatureConfiguration& configuration() const { return configuration_; }
  const MessageSchema& schema() const { return schema_; }
  int num_others() const { return num_others_; }
  // Human-readable name of every feature ("T.delta[2]", "I.mean", ...), in vector order.
  std::vector<std::string> FeatureNames() const;

  // REQUIRES: messages validated against the schema, others.size() == num_others().
  void Extract(const MessageContext& context, Eigen::Ref<Eigen::VectorXd> out) const;

  static int GroupDimension(uint32_t group, const MessageSchema& schema, int num_others);

 private:
  FeatureExtractor(FeatureConfiguration configuration, MessageSchema schema, int num_others,
                   int dimension)
      : configuration_(std::move(configuration)),
        schema_(schema),
        num_others_(num_others),
        dimension_(dimension) {}

  FeatureConfiguration configuration_;
  MessageSchema schema_;
  int num_others_;
  int dimension_;
};

}  // namespace tif

#endif  // TIF_MODELS_FEATURES_H_
