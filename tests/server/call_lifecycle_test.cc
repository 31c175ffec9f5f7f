// Calls that end badly: a client that cancels mid-stream, a deadline that expires during a Fit,
// a server shutting down with streams in flight. No crash, no leaked stream, and the agent's
// state stays consistent (the next call sees exactly the steps that were processed).
#include <atomic>
#include <limits>
#include <thread>
#include <vector>

#include "absl/strings/str_cat.h"
#include "client/trust_client.h"
#include "gtest/gtest.h"
#include "grpcpp/grpcpp.h"
#include "server/grpc_service.h"
#include "server/trust_core.h"
#include "server/work_pool.h"
#include "tests/testing/recordings.h"
#include "tif/v1/trust_service.grpc.pb.h"

namespace tif::server {
namespace {

using convert::FrameToProto;

const sim::SwarmBaseline& Baseline() { return tif::testing::PolicyFlights(6, 5500); }

class CallLifecycleTest : public ::testing::Test {
 protected:
  void SetUp() override {
    service_ = std::make_unique<TrustGrpcService>(&core_service_);
    grpc::ServerBuilder builder;
    builder.AddListeningPort("127.0.0.1:0", grpc::InsecureServerCredentials(), &port_);
    builder.RegisterService(service_.get());
    server_ = builder.BuildAndStart();
    client_ = std::make_unique<client::TrustClient>(address(), "", client::RetryPolicy{1});
    stub_ = tif::v1::TrustService::NewStub(
        grpc::CreateChannel(address(), grpc::InsecureChannelCredentials()));
    ASSERT_TRUE(client_->Fit("s", "a", client::SwarmDetectorSpec(), Baseline()[0]).ok());
  }
  void TearDown() override {
    if (server_) server_->Shutdown(std::chrono::system_clock::now() + std::chrono::seconds(1));
  }
  std::string address() const { return absl::StrCat("127.0.0.1:", port_); }
  tif::v1::StreamFilterRequest Step(int t) const {
    tif::v1::StreamFilterRequest r;
    r.set_swarm("s");
    r.set_reset(t == 0);
    auto* f = r.add_frames();
    f->set_agent("a");
    *f->mutable_frame() = FrameToProto(Baseline()[0][1][t]);
    return r;
  }

  TrustCore core_;
  WorkPool pool_{2, 8};
  ServiceCore core_service_{&core_, &pool_, nullptr, AuthGate{}, /*max_streams_per_client=*/4};
  std::unique_ptr<TrustGrpcService> service_;
  std::unique_ptr<grpc::Server> server_;
  int port_ = 0;
  std::unique_ptr<client::TrustClient> client_;
  std::unique_ptr<tif::v1::TrustService::Stub> stub_;
};

TEST_F(CallLifecycleTest, ClientCancelsMidStreamAndTheAgentContinuesWhereItStopped) {
  for (int round = 0; round < 8; ++round) {  // more rounds than the stream quota: none leak
    grpc::ClientContext ctx;
    auto stream = stub_->StreamFilter(&ctx);
    tif::v1::StreamFilterResponse out;
    const int first = round * 5;
    for (int t = first; t < first + 5; ++t) {
      ASSERT_TRUE(stream->Write(Step(t)) && stream->Read(&out)) << "round " << round;
      EXPECT_EQ(out.results(0).step(), t);
    }
    ctx.TryCancel();  // the client goes away without closing
    EXPECT_EQ(stream->Finish().error_code(), grpc::StatusCode::CANCELLED);
  }
  // The agent processed exactly steps 0..39: 39 again is refused, 40 is accepted.
  std::this_thread::sleep_for(std::chrono::milliseconds(100));
  grpc::ClientContext ctx;
  auto stream = stub_->StreamFilter(&ctx);
  tif::v1::StreamFilterResponse out;
  ASSERT_TRUE(stream->Write(Step(40)) && stream->Read(&out));
  EXPECT_EQ(out.results(0).step(), 40);
  stream->WritesDone();
  EXPECT_TRUE(stream->Finish().ok());
  grpc::ClientContext again;
  auto repeat = stub_->StreamFilter(&again);
  repeat->Write(Step(40));
  repeat->WritesDone();
  while (repeat->Read(&out)) {
  }
  EXPECT_EQ(repeat->Finish().error_code(), grpc::StatusCode::FAILED_PRECONDITION);
}

// Writes a Fit header and the first `frames` frames of Baseline()[1]'s first six episodes.
bool WriteFitPrefix(grpc::ClientWriter<tif::v1::FitRequest>& writer, const std::string& agent,
                    size_t frames) {
  tif::v1::FitRequest header;
  header.mutable_header()->set_swarm("s");
  header.mutable_header()->set_agent(agent);
  *header.mutable_header()->mutable_spec() = client::SwarmDetectorSpec();
  if (!writer.Write(header)) return false;
  size_t written = 0;
  for (int e = 0; e < 6; ++e) {
    for (const Frame& f : Baseline()[1][e]) {
      if (written++ == frames) return true;
      tif::v1::FitRequest r;
      r.mutable_frame()->set_episode(e);
      *r.mutable_frame()->mutable_frame() = FrameToProto(f);
      if (!writer.Write(r)) return false;
    }
  }
  return true;
}

TEST_F(CallLifecycleTest, ARefusedStreamRequestChangesNoAgent) {
  ASSERT_TRUE(client_->Fit("s", "b", client::SwarmDetectorSpec(), Baseline()[1]).ok());
  auto request = [&](std::vector<std::pair<std::string, int>> frames) {
    tif::v1::StreamFilterRequest r;
    r.set_swarm("s");
    for (const auto& [agent, t] : frames) {
      auto* f = r.add_frames();
      f->set_agent(agent);
      *f->mutable_frame() = FrameToProto(Baseline()[agent == "a" ? 0 : 1][1][t]);
    }
    return core_.StreamStep(r);
  };
  ASSERT_TRUE(request({{"a", 42}, {"b", 42}}).ok());
  // The same agent twice: refused, and neither agent's step 43 is taken.
  EXPECT_EQ(request({{"b", 43}, {"a", 43}, {"a", 43}}).status().code(),
            absl::StatusCode::kInvalidArgument);
  // An unknown agent after a good one: refused, and the good one's step is not taken either.
  EXPECT_EQ(request({{"a", 43}, {"nobody", 43}}).status().code(), absl::StatusCode::kNotFound);
  // A step out of order for one agent: the other agent's step is not taken.
  EXPECT_EQ(request({{"a", 43}, {"b", 41}}).status().code(),
            absl::StatusCode::kFailedPrecondition);
  auto accepted = request({{"a", 43}, {"b", 43}});
  ASSERT_TRUE(accepted.ok()) << accepted.status();
  EXPECT_EQ(accepted->results(0).step(), 43);
}

TEST_F(CallLifecycleTest, ACancelledFitIsNeitherFittedNorServed) {
  for (size_t frames : {size_t{100}, size_t{700}}) {
    grpc::ClientContext ctx;
    tif::v1::Detector d;
    auto writer = stub_->Fit(&ctx, &d);
    const std::string agent = absl::StrCat("cancelled_", frames);
    ASSERT_TRUE(WriteFitPrefix(*writer, agent, frames));
    std::this_thread::sleep_for(std::chrono::milliseconds(200));  // the server has read them
    ctx.TryCancel();
    EXPECT_EQ(writer->Finish().error_code(), grpc::StatusCode::CANCELLED);
    std::this_thread::sleep_for(std::chrono::milliseconds(500));  // a fit would be done by now
    grpc::ClientContext get_ctx;
    tif::v1::GetDetectorRequest get;
    get.set_swarm("s");
    get.set_agent(agent);
    EXPECT_EQ(stub_->GetDetector(&get_ctx, get, &d).error_code(), grpc::StatusCode::NOT_FOUND)
        << frames << " frames then cancel: " << d.baseline_vectors() << " vectors served";
  }
}

TEST_F(CallLifecycleTest, AnExpiredFitDeadlineLeavesAllOrNothing) {
  // What the whole upload fits to, for comparison.
  uint64_t whole_vectors = 0;
  {
    grpc::ClientContext ctx;
    tif::v1::Detector d;
    auto writer = stub_->Fit(&ctx, &d);
    ASSERT_TRUE(WriteFitPrefix(*writer, "whole", std::numeric_limits<size_t>::max()));
    writer->WritesDone();
    ASSERT_TRUE(writer->Finish().ok());
    whole_vectors = d.baseline_vectors();
  }
  for (int deadline_ms : {1, 5, 20, 60}) {
    grpc::ClientContext ctx;
    ctx.set_deadline(std::chrono::system_clock::now() + std::chrono::milliseconds(deadline_ms));
    tif::v1::Detector d;
    auto writer = stub_->Fit(&ctx, &d);
    tif::v1::FitRequest header;
    header.mutable_header()->set_swarm("s");
    header.mutable_header()->set_agent(absl::StrCat("late_", deadline_ms));
    *header.mutable_header()->mutable_spec() = client::SwarmDetectorSpec();
    writer->Write(header);
    for (int e = 0; e < 6; ++e) {
      for (const Frame& f : Baseline()[1][e]) {
        tif::v1::FitRequest r;
        r.mutable_frame()->set_episode(e);
        *r.mutable_frame()->mutable_frame() = FrameToProto(f);
        if (!writer->Write(r)) break;
      }
    }
    writer->WritesDone();
    const grpc::Status s = writer->Finish();
    // The deadline may end the stream before the client's own timer fires: the server then
    // sees a cancelled stream and says so. Either way the check below is what matters.
    EXPECT_TRUE(s.ok() || s.error_code() == grpc::StatusCode::DEADLINE_EXCEEDED ||
                s.error_code() == grpc::StatusCode::CANCELLED)
        << s.error_message();
  }
  // Let fits that were already queued finish; then every late agent is whole or absent.
  std::this_thread::sleep_for(std::chrono::seconds(2));
  for (int deadline_ms : {1, 5, 20, 60}) {
    grpc::ClientContext ctx;
    tif::v1::GetDetectorRequest get;
    get.set_swarm("s");
    get.set_agent(absl::StrCat("late_", deadline_ms));
    tif::v1::Detector d;
    const grpc::Status s = stub_->GetDetector(&ctx, get, &d);
    if (s.ok()) {
      EXPECT_EQ(d.baseline_vectors(), whole_vectors) << "a partial upload was fitted";
      grpc::ClientContext score_ctx;
      tif::v1::ScoreRequest r;
      r.set_swarm("s");
      r.set_agent(get.agent());
      *r.mutable_frame() = FrameToProto(Baseline()[1][0][0]);
      tif::v1::ScoreResponse out;
      EXPECT_TRUE(stub_->Score(&score_ctx, r, &out).ok());
    } else {
      EXPECT_EQ(s.error_code(), grpc::StatusCode::NOT_FOUND);
    }
  }
}

TEST_F(CallLifecycleTest, ShutdownWithStreamsInFlight) {
  std::atomic<bool> started{false};
  std::vector<std::thread> clients;
  std::atomic<int> finished{0};
  for (int c = 0; c < 4; ++c) {
    clients.emplace_back([&, c] {
      grpc::ClientContext ctx;
      auto stream = stub_->StreamFilter(&ctx);
      tif::v1::StreamFilterResponse out;
      for (int t = 0;; ++t) {
        tif::v1::StreamFilterRequest r = Step(t % 200);
        r.set_reset(t % 200 == 0);
        r.set_score_only(true);  // concurrent streams on one agent: scores only
        if (!stream->Write(r) || !stream->Read(&out)) break;
        started = true;
      }
      stream->Finish();  // whatever the status: the point is that it returns
      ++finished;
    });
  }
  while (!started) std::this_thread::sleep_for(std::chrono::milliseconds(5));
  std::this_thread::sleep_for(std::chrono::milliseconds(100));
  server_->Shutdown(std::chrono::system_clock::now() + std::chrono::milliseconds(200));
  for (auto& t : clients) t.join();
  EXPECT_EQ(finished.load(), 4);
  server_.reset();
}

}  // namespace
}  // namespace tif::server
