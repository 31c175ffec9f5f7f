#include "models/formation_frame.h"

namespace tif {

bool FrameToWorld(const MessageSchema& schema, const Eigen::VectorXd& own, bool world,
                  Eigen::MatrixXd& to_world) {
  if (!schema.has_kinematics() || own.size() != schema.message_size) return false;
  const int p = schema.spatial_dims;
  const auto v = schema.Velocity(own);
  const double speed = v.head(2).norm();
  if (!(speed > kMinHeadingSpeed)) return false;
  to_world.setIdentity(p, p);
  if (!world) {
    const double c = v(0) / speed, s = v(1) / speed;
    to_world(0, 0) = c;
    to_world(0, 1) = -s;
    to_world(1, 0) = s;
    to_world(1, 1) = c;
  }
  return true;
}

namespace {

// `difference` (a scratch the caller filled) into the receiver's frame. Scratch per thread: the
// detector takes these for every message, and allocating them cost more than the arithmetic.
bool Relative(const MessageSchema& schema, const Eigen::VectorXd& own, bool world,
              const Eigen::VectorXd& difference, Eigen::VectorXd& out) {
  thread_local Eigen::MatrixXd to_world;
  if (!FrameToWorld(schema, own, world, to_world)) return false;
  out.noalias() = to_world.transpose() * difference;
  return out.allFinite();
}

thread_local Eigen::VectorXd difference;

}  // namespace

bool RelativePosition(const MessageSchema& schema, const Eigen::VectorXd& message,
                      const Eigen::VectorXd& own, bool world, Eigen::VectorXd& out) {
  if (!schema.has_kinematics() || own.size() != schema.message_size) return false;
  difference = schema.Position(message) - schema.Position(own);
  return Relative(schema, own, world, difference, out);
}

bool RelativeVelocity(const MessageSchema& schema, const Eigen::VectorXd& message,
                      const Eigen::VectorXd& own, bool world, Eigen::VectorXd& out) {
  if (!schema.has_kinematics() || own.size() != schema.message_size) return false;
  difference = schema.Velocity(message) - schema.Velocity(own);
  return Relative(schema, own, world, difference, out);
}

}  // namespace tif
