#ifndef TIF_MODELS_LINK_SEQUENCE_H_
#define TIF_MODELS_LINK_SEQUENCE_H_

#include <cstdint>
#include <vector>

#include "Eigen/Core"

namespace tif {

// The messages one receiver got from one sender in one episode, in step order, with the
// receiver's own state at the same steps. `own` points into the caller's frames (every sender's
// sequence shares the receiver's states: a 64-drone baseline would otherwise copy each of them
// 63 times); they must outlive the fit that reads them. Empty, or null entries, when there is none.
struct LinkSequence {
  int sender = -1;  // -1: the receiver's own states (no context)
  // Which flight it is from (links of one flight are heard together, as in service); -1: unknown.
  // Unique across everything one fit is given (its fit and calibration sequences together).
  int flight = -1;
  std::vector<int64_t> steps;
  std::vector<Eigen::VectorXd> messages;
  std::vector<const Eigen::VectorXd*> own;
};

}  // namespace tif

#endif  // TIF_MODELS_LINK_SEQUENCE_H_
