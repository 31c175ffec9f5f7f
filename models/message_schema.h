// What a message is: a vector of doubles from a sender at a step. The schema says which indices
// hold position and velocity (2D or 3D) and the time step, so that domain-specific features can
// use them; generic features need only the message size.
#ifndef TIF_MODELS_MESSAGE_SCHEMA_H_
#define TIF_MODELS_MESSAGE_SCHEMA_H_

#include <cstdint>
#include <string>
#include <vector>

#include "Eigen/Core"
#include "absl/status/status.h"
#include "models/byte_io.h"
#include "models/detector_defaults.h"

namespace tif {

struct MessageSchema {
  int message_size = 0;
  int spatial_dims = defaults::kSpatialDims;  // 2 or 3
  int position_offset = -1;    // first position component, -1 when the message has none
  int velocity_offset = -1;    // first velocity component, -1 when the message has none
  double dt = defaults::kDt;   // seconds between steps

  bool has_position() const { return position_offset >= 0; }
  bool has_velocity() const { return velocity_offset >= 0; }
  bool has_kinematics() const { return has_position() && has_velocity(); }

  // Views into `m` (no copy: these run once per message); never of a temporary.
  Eigen::VectorBlock<const Eigen::VectorXd> Position(const Eigen::VectorXd& m) const {
    return m.segment(position_offset, spatial_dims);
  }
  Eigen::VectorBlock<const Eigen::VectorXd> Velocity(const Eigen::VectorXd& m) const {
    return m.segment(velocity_offset, spatial_dims);
  }
  void Position(const Eigen::VectorXd&& m) const = delete;
  void Velocity(const Eigen::VectorXd&& m) const = delete;

  void Serialize(ByteWriter& w) const;
  static absl::StatusOr<MessageSchema> Deserialize(ByteReader& r);
  // The stored fields, in order (models/stored_format.h).
  template <typename Fields, typename Self>
  static void StoredFields(Fields& f, Self& self);
};

// The layout of the swarm simulator's messages, dt 0.1 s: [x, y, vx, vy] in 2D, [x, y, z, vx,
// vy, vz] in 3D.
inline MessageSchema SwarmMessageSchema(int spatial_dims = 2) {
  return MessageSchema{2 * spatial_dims, spatial_dims, 0, spatial_dims, 0.1};
}

// INVALID_ARGUMENT naming the field: size < 1, dims not 2 or 3, blocks out of range or
// overlapping, dt not positive.
absl::Status ValidateSchema(const MessageSchema& schema);

// INVALID_ARGUMENT when `message` does not have schema.message_size values or holds NaN/Inf.
// `what` names it in the error ("message from sender 2").
absl::Status ValidateMessage(const MessageSchema& schema, const Eigen::VectorXd& message,
                             const std::string& what);

}  // namespace tif

#endif  // TIF_MODELS_MESSAGE_SCHEMA_H_
