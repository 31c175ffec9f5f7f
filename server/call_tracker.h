// The gRPC calls in flight, counted by a server interceptor, so that a shutdown can wait for
// them (and only them): gRPC's Server::Shutdown(deadline) also waits out the deadline for idle
// client connections, which held every stop for the whole grace period while any client kept a
// channel open. Thread-safe.
#ifndef TIF_SERVER_CALL_TRACKER_H_
#define TIF_SERVER_CALL_TRACKER_H_

#include <chrono>
#include <condition_variable>
#include <memory>
#include <mutex>

#include "absl/base/thread_annotations.h"
#include "grpcpp/support/server_interceptor.h"

namespace tif::server {

class CallTracker {
 public:
  // Registered with the server builder; counts a call from the moment it is matched until it is
  // done. Must outlive the server.
  std::unique_ptr<grpc::experimental::ServerInterceptorFactoryInterface> InterceptorFactory();

  int in_flight() const;
  // Returns true as soon as no call is in flight, false at `deadline` if some still are.
  bool WaitIdle(std::chrono::steady_clock::time_point deadline);

  // For the interceptor.
  void Started();
  void Done();

 private:
  mutable std::mutex mu_;
  std::condition_variable idle_;
  int in_flight_ ABSL_GUARDED_BY(mu_) = 0;
};

}  // namespace tif::server

#endif  // TIF_SERVER_CALL_TRACKER_H_
