// REST work off the event loop: while a whole-swarm step's work is in flight (held on a latch
// the test controls, so no timing is involved), /healthz and /metrics answer, a request
// pipelined behind the step waits its turn, a full work queue is refused at once in the API's
// error shape, and a stop waits for the work before the service may go.
#include <arpa/inet.h>
#include <netinet/in.h>
#include <sys/resource.h>
#include <sys/socket.h>
#include <unistd.h>

#include <algorithm>
#include <condition_variable>
#include <future>
#include <memory>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include "absl/strings/str_cat.h"
#include "client/trust_client.h"
#include "gmock/gmock.h"
#include "google/protobuf/util/json_util.h"
#include "gtest/gtest.h"
#include "prometheus/registry.h"
#include "proto/convert.h"
#include "server/http_server.h"
#include "server/metrics.h"
#include "server/metrics_http.h"
#include "server/rest_service.h"
#include "server/service_core.h"
#include "server/trust_core.h"
#include "server/work_pool.h"
#include "tests/testing/recordings.h"
// Last: httplib.h pulls in <resolv.h>, whose _res macro breaks Eigen headers included after it.
#include "httplib.h"

namespace tif::server {
namespace {

using ::testing::HasSubstr;

constexpr char kStepRoute[] = "POST /v1/swarms/{swarm}:streamStep";
constexpr int kAgents = 3;
// Long enough for any loaded machine to answer a loop that is free; an answer that never comes
// (a loop held by the work) then fails the test instead of hanging it. Nothing is timed.
constexpr int kNoAnswerSeconds = 60;

const sim::SwarmBaseline& Flights() { return tif::testing::PolicyFlights(4, 7300); }

// Holds the first call of one route on the thread that runs its work until released; later
// calls pass. Thread-safe.
class WorkLatch {
 public:
  explicit WorkLatch(std::string route) : route_(std::move(route)) {}
  ~WorkLatch() { Release(); }

  void Hook(const std::string& route) {
    if (route != route_) return;
    std::unique_lock<std::mutex> lock(mu_);
    if (held_) return;
    held_ = true;
    worker_nice_ = getpriority(PRIO_PROCESS, gettid());
    entered_cv_.notify_all();
    released_cv_.wait(lock, [this] { return released_; });
  }
  void WaitEntered() {
    std::unique_lock<std::mutex> lock(mu_);
    entered_cv_.wait(lock, [this] { return held_; });
  }
  void Release() {
    std::lock_guard<std::mutex> lock(mu_);
    released_ = true;
    released_cv_.notify_all();
  }
  // The nice level of the thread the held call's work ran on. REQUIRES: WaitEntered returned.
  int worker_nice() {
    std::lock_guard<std::mutex> lock(mu_);
    return worker_nice_;
  }

 private:
  const std::string route_;
  std::mutex mu_;
  std::condition_variable entered_cv_, released_cv_;
  bool held_ = false;
  bool released_ = false;
  int worker_nice_ = 0;
};

std::string StepBody(int t) {
  tif::v1::StreamFilterRequest r;
  r.set_reset(t == 0);
  for (int agent = 0; agent < kAgents; ++agent) {
    auto* af = r.add_frames();
    af->set_agent(absl::StrCat("drone_", agent));
    *af->mutable_frame() = convert::FrameToProto(Flights()[agent][0][t]);
  }
  std::string json;
  (void)google::protobuf::util::MessageToJsonString(r, &json);
  return json;
}

std::unique_ptr<httplib::Client> ClientOf(int port) {
  auto client = std::make_unique<httplib::Client>("127.0.0.1", port);
  client->set_read_timeout(kNoAnswerSeconds, 0);
  return client;
}

// A loopback connection to `port` whose reads give up after kNoAnswerSeconds; -1 on failure.
int Connect(int port) {
  const int fd = ::socket(AF_INET, SOCK_STREAM, 0);
  sockaddr_in address{};
  address.sin_family = AF_INET;
  address.sin_port = htons(static_cast<uint16_t>(port));
  address.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  if (fd < 0 || ::connect(fd, reinterpret_cast<sockaddr*>(&address), sizeof(address)) != 0) {
    if (fd >= 0) ::close(fd);
    return -1;
  }
  timeval wait{kNoAnswerSeconds, 0};
  ::setsockopt(fd, SOL_SOCKET, SO_RCVTIMEO, &wait, sizeof(wait));
  return fd;
}

class RestOffloadTest : public ::testing::Test {
 protected:
  // A swarm of kAgents fitted drones behind a REST server whose step work waits on `latch_`,
  // and /metrics on its own server, as tif-server has them.
  void Start(int work_threads = 2, int max_queued_work = 8) {
    service_ = std::make_unique<ServiceCore>(&core_, &fit_pool_);
    for (int agent = 0; agent < kAgents; ++agent) Fit(absl::StrCat("drone_", agent), agent);
    metrics_ = std::make_unique<ServiceMetrics>(registry_);
    RestOptions options;
    options.work_threads = work_threads;
    options.max_queued_work = max_queued_work;
    options.before_work = [this](const std::string& route) { latch_->Hook(route); };
    options.on_answer = [this](const std::string& route, int status, double seconds) {
      metrics_->HttpHandled(route, status, seconds);
      std::lock_guard<std::mutex> lock(answered_mu_);
      answered_.push_back(absl::StrCat(route, " ", status));
      answered_cv_.notify_all();
    };
    rest_ = std::make_unique<RestServer>(service_.get(), options);
    auto port = rest_->Start("127.0.0.1", 0);
    ASSERT_TRUE(port.ok()) << port.status();
    rest_->set_serving(true);
    port_ = *port;
    metrics_http_ = MetricsHttpServer(registry_);
    auto metrics_port = metrics_http_->Start("127.0.0.1", 0);
    ASSERT_TRUE(metrics_port.ok()) << metrics_port.status();
    metrics_port_ = *metrics_port;
  }
  void TearDown() override {
    latch_->Release();
    if (rest_) rest_->Stop();
    if (metrics_http_) metrics_http_->Stop();
  }

  void Fit(const std::string& agent, int index) {
    FitSession session(core_.limits());
    tif::v1::FitRequest header;
    header.mutable_header()->set_swarm("alpha");
    header.mutable_header()->set_agent(agent);
    *header.mutable_header()->mutable_spec() = client::SwarmDetectorSpec();
    ASSERT_TRUE(session.Add(header).ok());
    for (int e = 0; e < static_cast<int>(Flights()[index].size()); ++e) {
      for (const Frame& f : Flights()[index][e]) {
        tif::v1::FitRequest r;
        r.mutable_frame()->set_episode(e);
        *r.mutable_frame()->mutable_frame() = convert::FrameToProto(f);
        ASSERT_TRUE(session.Add(r).ok());
      }
    }
    CallContext call{Caller{}};
    ASSERT_TRUE(service_->FitAndCommit(call, session).ok());
  }

  // A step posted from another thread: its status, or -1 when no answer came.
  std::future<httplib::Result> PostStep(int t) {
    return std::async(std::launch::async, [this, t] {
      return ClientOf(port_)->Post("/v1/swarms/alpha:streamStep", StepBody(t), "application/json");
    });
  }

  std::vector<std::string> Answered() {
    std::lock_guard<std::mutex> lock(answered_mu_);
    return answered_;
  }
  // Until the server has answered `answer` ("<route> <status>").
  void WaitAnswered(const std::string& answer) {
    std::unique_lock<std::mutex> lock(answered_mu_);
    answered_cv_.wait(lock, [&] {
      return std::find(answered_.begin(), answered_.end(), answer) != answered_.end();
    });
  }

  TrustCore core_;
  WorkPool fit_pool_{1, 4};
  std::unique_ptr<ServiceCore> service_;
  std::shared_ptr<prometheus::Registry> registry_ = std::make_shared<prometheus::Registry>();
  std::unique_ptr<ServiceMetrics> metrics_;
  std::unique_ptr<WorkLatch> latch_ = std::make_unique<WorkLatch>(kStepRoute);
  std::unique_ptr<RestServer> rest_;
  std::unique_ptr<HttpServer> metrics_http_;
  int port_ = 0;
  int metrics_port_ = 0;
  std::mutex answered_mu_;
  std::condition_variable answered_cv_;
  std::vector<std::string> answered_;
};

TEST_F(RestOffloadTest, StepWorkRunsBelowTheLoopsPriority) {
  Start();
  // The loop thread keeps the process's priority (this thread's); the workers yield to it.
  const int loop_nice = getpriority(PRIO_PROCESS, gettid());
  auto step = PostStep(0);
  latch_->WaitEntered();
  EXPECT_EQ(latch_->worker_nice(), std::min(19, loop_nice + RestOptions{}.work_nice));
  EXPECT_GT(RestOptions{}.work_nice, 0);
  latch_->Release();
  auto answer = step.get();
  ASSERT_TRUE(answer);
  EXPECT_EQ(answer->status, 200) << answer->body;
}

TEST_F(RestOffloadTest, HealthAndMetricsAnswerWhileAStepIsInFlight) {
  Start();
  auto step = PostStep(0);
  latch_->WaitEntered();
  // The step's work has begun and cannot finish: a loop that ran it could answer nothing now.
  auto health = ClientOf(port_)->Get("/healthz");
  ASSERT_TRUE(health) << "GET /healthz got no answer while a step's work was in flight: the "
                         "work holds the event loop ("
                      << httplib::to_string(health.error()) << ")";
  EXPECT_EQ(health->status, 200);
  EXPECT_EQ(health->body, R"({"status":"SERVING"})");
  auto metrics = ClientOf(metrics_port_)->Get("/metrics");
  ASSERT_TRUE(metrics) << "GET /metrics got no answer while a step's work was in flight";
  EXPECT_EQ(metrics->status, 200);
  EXPECT_THAT(metrics->body,
              HasSubstr(R"(tif_http_requests_total{code="200",route="GET /healthz"} 1)"));
  // Other REST calls are served meanwhile too (on another worker).
  auto listing = ClientOf(port_)->Get("/v1/swarms/alpha/agents");
  ASSERT_TRUE(listing);
  EXPECT_EQ(listing->status, 200) << listing->body;
  EXPECT_THAT(listing->body, HasSubstr("swarms/alpha/agents/drone_2"));

  latch_->Release();
  auto answer = step.get();
  ASSERT_TRUE(answer);
  ASSERT_EQ(answer->status, 200) << answer->body;
  tif::v1::StreamFilterResponse response;
  ASSERT_TRUE(google::protobuf::util::JsonStringToMessage(answer->body, &response).ok());
  EXPECT_EQ(response.results_size(), kAgents);
}

TEST_F(RestOffloadTest, AFullWorkQueueIsRefusedAtOnceInTheApiErrorShape) {
  // One worker, held by the first step; one place in the queue for the next.
  Start(/*work_threads=*/1, /*max_queued_work=*/1);
  auto held = PostStep(0);
  latch_->WaitEntered();
  std::mutex mu;
  std::condition_variable done_cv;
  std::vector<int> done;  // statuses in the order they came
  auto post = [&](int t) {
    auto res =
        ClientOf(port_)->Post("/v1/swarms/alpha:streamStep", StepBody(t), "application/json");
    std::lock_guard<std::mutex> lock(mu);
    done.push_back(res ? res->status : -1);
    if (res && res->status != 200) {
      EXPECT_THAT(res->body, HasSubstr(R"("code":"RESOURCE_EXHAUSTED")"));
      EXPECT_THAT(res->body, HasSubstr("type.googleapis.com/google.rpc.RetryInfo"));
      EXPECT_THAT(res->body, HasSubstr("retry later"));
      EXPECT_EQ(res->get_header_value("Content-Type"), "application/json");
    }
    done_cv.notify_all();
  };
  std::thread second(post, 1), third(post, 2);
  {
    // Whichever came second finds the queue full and is answered while the worker is held.
    std::unique_lock<std::mutex> lock(mu);
    done_cv.wait(lock, [&] { return !done.empty(); });
    EXPECT_EQ(done[0], 429);
  }
  latch_->Release();
  second.join();
  third.join();
  auto first = held.get();
  ASSERT_TRUE(first);
  EXPECT_EQ(first->status, 200) << first->body;
  ASSERT_EQ(done.size(), 2u);
  EXPECT_EQ(done[1], 200);
}

// A connection's next request waits for the answer to the one in flight, even when it arrives
// while that one's work runs elsewhere, and is answered after it.
TEST_F(RestOffloadTest, ARequestPipelinedBehindOneInFlightIsAnsweredAfterIt) {
  latch_ = std::make_unique<WorkLatch>("GET /v1/detectors");
  Start();
  const int fd = Connect(port_);
  ASSERT_GE(fd, 0);
  auto send_all = [fd](const std::string& bytes) {
    ASSERT_EQ(::send(fd, bytes.data(), bytes.size(), MSG_NOSIGNAL),
              static_cast<ssize_t>(bytes.size()));
  };
  send_all("GET /v1/detectors HTTP/1.1\r\nHost: t\r\n\r\n");
  latch_->WaitEntered();
  // The next request arrives while the listing's work is held; it closes the connection.
  send_all("GET /healthz HTTP/1.1\r\nHost: t\r\nConnection: close\r\n\r\n");
  // The loop is free meanwhile (and has had the chance to read what was sent before).
  auto health = ClientOf(port_)->Get("/healthz");
  ASSERT_TRUE(health) << "GET /healthz got no answer while a listing's work was in flight";
  EXPECT_EQ(health->status, 200);
  latch_->Release();
  std::string answers;
  char buffer[65536];
  for (ssize_t n; (n = ::recv(fd, buffer, sizeof(buffer), 0)) > 0;) answers.append(buffer, n);
  ::close(fd);
  const size_t listing = answers.find("swarms/alpha/agents/drone_0");
  const size_t serving = answers.find(R"({"status":"SERVING"})");
  ASSERT_NE(listing, std::string::npos) << answers;
  ASSERT_NE(serving, std::string::npos) << answers;
  EXPECT_LT(listing, serving);
  EXPECT_EQ(answers.rfind("HTTP/1.1 200", 0), 0u) << answers;
}

// A client that goes away while its step's work runs: the answer is dropped when it is
// written (the request stays valid until then), and the server serves on.
TEST_F(RestOffloadTest, AClientThatLeavesDuringTheWorkCostsNothingButItsAnswer) {
  Start();
  const int fd = Connect(port_);
  ASSERT_GE(fd, 0);
  const std::string body = StepBody(0);
  const std::string request = absl::StrCat(
      "POST /v1/swarms/alpha:streamStep HTTP/1.1\r\nHost: t\r\n",
      "Content-Type: application/json\r\nContent-Length: ", body.size(), "\r\n\r\n", body);
  ASSERT_EQ(::send(fd, request.data(), request.size(), MSG_NOSIGNAL),
            static_cast<ssize_t>(request.size()));
  latch_->WaitEntered();
  ::close(fd);
  latch_->Release();
  WaitAnswered(std::string(kStepRoute) + " 200");
  auto next = ClientOf(port_)->Post("/v1/swarms/alpha:streamStep", StepBody(1), "application/json");
  ASSERT_TRUE(next);
  EXPECT_EQ(next->status, 200) << next->body;
  auto health = ClientOf(port_)->Get("/healthz");
  ASSERT_TRUE(health);
  EXPECT_EQ(health->status, 200);
}

// Stop closes the connections, then waits for the work that is running: when it returns, the
// step's work has finished (its answer counted, then dropped) and the service may go.
TEST_F(RestOffloadTest, StopWaitsForTheRunningWorkAndDropsItsAnswer) {
  Start();
  auto step = PostStep(0);
  latch_->WaitEntered();
  std::thread stop([this] { rest_->Stop(); });
  // The stop closes the step's connection while its work is still held...
  auto answer = step.get();
  EXPECT_FALSE(answer) << "an answer to a step whose work had not finished: " << answer->status;
  // ... and returns only once that work has finished.
  latch_->Release();
  stop.join();
  EXPECT_THAT(Answered(), ::testing::Contains(std::string(kStepRoute) + " 200"));
  service_.reset();
}

}  // namespace
}  // namespace tif::server
