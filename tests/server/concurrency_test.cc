// The service's shared state under concurrent callers, without the transport: many threads on
// the registry (fit, install, score, filter, stream steps, reset, delete, list on the same and
// different agents), the fit-and-persist path with a real store, the stream quota and the fit
// pool. This is the binary scripts/sanitize runs under ThreadSanitizer: Debian's gRPC is not
// instrumented, so TSan cannot follow its synchronisation, and these tests call the same code
// the reactors call, from plain threads.
#include <array>
#include <atomic>
#include <filesystem>
#include <thread>
#include <vector>

#include "absl/strings/str_cat.h"
#include "client/trust_client.h"
#include "gtest/gtest.h"
#include "server/detector_store.h"
#include "server/service_core.h"
#include "server/trust_core.h"
#include "server/work_pool.h"
#include "tests/testing/recordings.h"

namespace tif::server {
namespace {

using convert::FrameToProto;

const sim::SwarmBaseline& Baseline() { return tif::testing::PolicyFlights(6, 5300); }

FitSession SessionFor(const Limits& limits, const std::string& agent, int drone) {
  FitSession session(limits);
  tif::v1::FitRequest header;
  header.mutable_header()->set_swarm("c");
  header.mutable_header()->set_agent(agent);
  *header.mutable_header()->mutable_spec() = client::SwarmDetectorSpec();
  EXPECT_TRUE(session.Add(header).ok());
  for (int e = 0; e < static_cast<int>(Baseline()[drone].size()); ++e) {
    for (const Frame& f : Baseline()[drone][e]) {
      tif::v1::FitRequest r;
      r.mutable_frame()->set_episode(e);
      *r.mutable_frame()->mutable_frame() = FrameToProto(f);
      EXPECT_TRUE(session.Add(r).ok());
    }
  }
  return session;
}

// Every operation at once on four agents from eight threads, while two threads refit them and
// one deletes and refits one of them. Nothing may fail except with the documented codes.
TEST(CoreConcurrencyTest, EveryOperationAtOnceOnSharedAgents) {
  const std::string dir = ::testing::TempDir() + "/tif_concurrency_" + std::to_string(getpid());
  std::filesystem::remove_all(dir);
  TrustCore core;
  WorkPool pool(2, 16);
  DetectorStore store(dir);
  ServiceCore service(&core, &pool, &store);
  CallContext in_process{Caller{}};  // no auth policy: an anonymous caller may act
  for (int a = 0; a < 4; ++a) {
    FitSession s = SessionFor(core.limits(), absl::StrCat("d", a), a % 3);
    ASSERT_TRUE(service.FitAndCommit(in_process, s).ok());
  }
  std::atomic<bool> stop{false};
  std::atomic<int> unexpected{0};
  // Successes by operation: score, filter, stream step, reset + list, fit, delete.
  std::array<std::atomic<int>, 6> succeeded{};
  auto expect = [&](const absl::Status& s, int operation) {
    if (s.ok()) {
      ++succeeded[operation];
      return;
    }
    // A refit or delete racing a call, or two threads' steps on one agent crossing: the
    // documented answers for that moment.
    if (s.code() != absl::StatusCode::kFailedPrecondition &&
        s.code() != absl::StatusCode::kNotFound) {
      ++unexpected;
      ADD_FAILURE() << s;
    }
  };
  std::vector<std::thread> threads;
  for (int t = 0; t < 8; ++t) {
    threads.emplace_back([&, t] {
      const std::string agent = absl::StrCat("d", t % 4);
      const Episode& episode = Baseline()[t % 3][1];
      int step = 0;
      while (!stop) {
        const tif::v1::Frame frame = FrameToProto(episode[step % episode.size()]);
        switch (t % 4) {
          case 0: {
            tif::v1::ScoreRequest r;
            r.set_swarm("c");
            r.set_agent(agent);
            *r.mutable_frame() = frame;
            expect(core.Score(r).status(), 0);
            break;
          }
          case 1: {
            tif::v1::FilterRequest r;
            r.set_swarm("c");
            r.set_agent(agent);
            *r.mutable_frame() = frame;
            r.mutable_frame()->set_step(step);
            expect(core.Filter(r).status(), 1);
            break;
          }
          case 2: {
            tif::v1::StreamFilterRequest r;
            r.set_swarm("c");
            r.set_reset(step % 50 == 0);
            auto* f = r.add_frames();
            f->set_agent(agent);
            *f->mutable_frame() = frame;
            f->mutable_frame()->set_step(step % 50);
            expect(core.StreamStep(r).status(), 2);
            break;
          }
          case 3: {
            tif::v1::ResetAgentRequest reset;
            reset.set_swarm("c");
            reset.set_agent(agent);
            expect(core.ResetAgent(reset), 3);
            tif::v1::ListDetectorsRequest list;
            expect(core.ListDetectors(list).status(), 3);
            break;
          }
        }
        ++step;
      }
    });
  }
  for (int t = 0; t < 2; ++t) {
    threads.emplace_back([&, t] {
      CallContext call{Caller{}};
      for (int i = 0; i < 3; ++i) {
        FitSession s = SessionFor(core.limits(), absl::StrCat("d", (t + i) % 4), i % 3);
        expect(service.FitAndCommit(call, s).status(), 4);
      }
    });
  }
  threads.emplace_back([&] {
    CallContext call{Caller{}};
    for (int i = 0; i < 3; ++i) {
      tif::v1::DeleteDetectorRequest del;
      del.set_swarm("c");
      del.set_agent("d3");
      expect(service.DeleteAndCommit(call, del), 5);
      FitSession s = SessionFor(core.limits(), "d3", 0);
      expect(service.FitAndCommit(call, s).status(), 4);
    }
  });
  std::this_thread::sleep_for(std::chrono::seconds(3));
  stop = true;
  for (auto& t : threads) t.join();
  EXPECT_EQ(unexpected.load(), 0);
  // Every operation really ran (not only refused): microsecond calls over 3 s, and every fit
  // and delete, which nothing else races to the same answer.
  for (int op = 0; op < 4; ++op) EXPECT_GE(succeeded[op].load(), 100) << "operation " << op;
  EXPECT_EQ(succeeded[4].load(), 2 * 3 + 3);
  EXPECT_EQ(succeeded[5].load(), 3);
  EXPECT_EQ(core.num_agents(), 4);
  // What is stored is what is served.
  const RestoreReport restored = store.LoadAll();
  EXPECT_EQ(restored.detectors.size(), 4u);
  EXPECT_TRUE(restored.skipped.empty());
  std::filesystem::remove_all(dir);
}

TEST(StreamQuotaConcurrencyTest, AcquireAndReleaseFromManyThreads) {
  StreamQuota quota(3);
  std::atomic<int> held{0}, max_held{0};
  std::vector<std::thread> threads;
  for (int t = 0; t < 8; ++t) {
    threads.emplace_back([&] {
      for (int i = 0; i < 2000; ++i) {
        if (quota.Acquire("client")) {
          const int now = ++held;
          int seen = max_held.load();
          while (now > seen && !max_held.compare_exchange_weak(seen, now)) {
          }
          --held;
          quota.Release("client");
        }
      }
    });
  }
  for (auto& t : threads) t.join();
  EXPECT_LE(max_held.load(), 3);
  EXPECT_TRUE(quota.Acquire("client"));  // everything was released
}

TEST(WorkPoolConcurrencyTest, SubmitFromManyThreadsRunsEveryAcceptedTask) {
  std::atomic<int> ran{0}, accepted{0};
  {
    WorkPool pool(2, 1000);
    std::vector<std::thread> threads;
    for (int t = 0; t < 6; ++t) {
      threads.emplace_back([&] {
        for (int i = 0; i < 200; ++i) {
          if (pool.Submit([&] { ++ran; })) ++accepted;
        }
      });
    }
    for (auto& t : threads) t.join();
  }  // the destructor runs what is queued
  EXPECT_EQ(ran.load(), accepted.load());
  EXPECT_GT(accepted.load(), 0);
}

}  // namespace
}  // namespace tif::server
