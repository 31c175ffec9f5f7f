// Where a sender flies relative to the receiver, in the frame a formation keeps: the receiver's
// heading frame (a formation that turns with its heading, a V behind a leader) or world axes (one
// that keeps its axes, a grid over a field). One rotation, used by every part of the default
// detector that asks the formation (context, its fusion, the placement test).
#ifndef TIF_MODELS_FORMATION_FRAME_H_
#define TIF_MODELS_FORMATION_FRAME_H_

#include "Eigen/Core"
#include "models/message_schema.h"

namespace tif {

// Below this speed (m/s) a receiver has no heading worth a frame.
inline constexpr double kMinHeadingSpeed = 0.3;

// The rotation from the formation frame to world axes for the receiver state `own`: identity
// for world axes, the receiver's heading (along, left; vertical unchanged) otherwise. False when
// the schema lacks kinematics, `own` does not follow it or the receiver is slower than
// kMinHeadingSpeed (world axes too: what the formation says is only known in flight).
bool FrameToWorld(const MessageSchema& schema, const Eigen::VectorXd& own, bool world,
                  Eigen::MatrixXd& to_world);

// The message's position (velocity) minus the receiver's, in the formation frame; false as
// FrameToWorld, or for a non-finite result.
bool RelativePosition(const MessageSchema& schema, const Eigen::VectorXd& message,
                      const Eigen::VectorXd& own, bool world, Eigen::VectorXd& out);
bool RelativeVelocity(const MessageSchema& schema, const Eigen::VectorXd& message,
                      const Eigen::VectorXd& own, bool world, Eigen::VectorXd& out);

}  // namespace tif

#endif  // TIF_MODELS_FORMATION_FRAME_H_
