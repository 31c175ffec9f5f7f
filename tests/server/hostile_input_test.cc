// Malformed and hostile requests, table-driven, over gRPC and REST against one in-process server
// with tight limits, and over the metrics port: every request gets its documented status, the
// server stays up, and a control request gives byte for byte the answer it gave before the first
// hostile one.
#include <arpa/inet.h>
#include <netinet/in.h>
#include <netinet/tcp.h>
#include <poll.h>
#include <sys/socket.h>
#include <unistd.h>

#include <algorithm>
#include <cctype>
#include <chrono>
#include <cmath>
#include <cstdlib>
#include <functional>
#include <limits>
#include <string>
#include <thread>
#include <vector>

#include "absl/strings/str_cat.h"
#include "client/trust_client.h"
#include "gmock/gmock.h"
#include "google/protobuf/struct.pb.h"
#include "google/protobuf/util/json_util.h"
#include "grpcpp/grpcpp.h"
#include "gtest/gtest.h"
#include "prometheus/registry.h"
#include "server/grpc_service.h"
#include "server/http_server.h"
#include "server/metrics.h"
#include "server/metrics_http.h"
#include "server/rest_service.h"
#include "server/trust_core.h"
#include "tests/testing/recordings.h"
#include "tif/v1/trust_service.grpc.pb.h"
// Last: httplib.h pulls in <resolv.h>, whose _res macro breaks Eigen headers included after it.
#include "httplib.h"

namespace tif::server {
namespace {

using convert::FrameToProto;

using Code = grpc::StatusCode;
using tif::v1::FitRequest;

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
constexpr double kInf = std::numeric_limits<double>::infinity();
constexpr int kMaxReceiveBytes = 1 << 20;

const sim::SwarmBaseline& Baseline() { return tif::testing::PolicyFlights(6, 5100); }

tif::v1::Frame GoodFrame(int agent = 0, int episode = 0, int step = 0) {
  return FrameToProto(Baseline()[agent][episode][step]);
}

FitRequest Header(const std::string& swarm, const std::string& agent,
                  const tif::v1::DetectorSpec& spec = client::SwarmDetectorSpec()) {
  FitRequest r;
  r.mutable_header()->set_swarm(swarm);
  r.mutable_header()->set_agent(agent);
  *r.mutable_header()->mutable_spec() = spec;
  return r;
}

FitRequest FrameRequest(uint32_t episode, const tif::v1::Frame& frame) {
  FitRequest r;
  r.mutable_frame()->set_episode(episode);
  *r.mutable_frame()->mutable_frame() = frame;
  return r;
}

// A whole valid baseline for agent 0, after `header`.
std::vector<FitRequest> ValidFit(FitRequest header) {
  std::vector<FitRequest> requests = {std::move(header)};
  for (int e = 0; e < static_cast<int>(Baseline()[0].size()); ++e) {
    for (const Frame& f : Baseline()[0][e]) requests.push_back(FrameRequest(e, FrameToProto(f)));
  }
  return requests;
}

tif::v1::DetectorSpec SpecWith(const std::function<void(tif::v1::DetectorSpec&)>& change) {
  tif::v1::DetectorSpec spec = client::SwarmDetectorSpec();
  change(spec);
  return spec;
}

std::string Json(const google::protobuf::Message& m) {
  std::string out;
  (void)google::protobuf::util::MessageToJsonString(m, &out);
  return out;
}

class HostileInputTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    Limits limits;
    limits.max_agents = 3;
    limits.max_baseline_vectors = 20'000;
    limits.max_message_values = 64;
    limits.max_senders = 16;
    limits.max_frames_per_request = 64;
    core_ = new TrustCore(limits);
    pool_ = new WorkPool(2, 8);
    core_service_ = new ServiceCore(core_, pool_);
    service_ = new TrustGrpcService(core_service_);
    grpc::ServerBuilder builder;
    int port = 0;
    builder.AddListeningPort("127.0.0.1:0", grpc::InsecureServerCredentials(), &port);
    builder.RegisterService(service_);
    builder.SetMaxReceiveMessageSize(kMaxReceiveBytes);
    server_ = builder.BuildAndStart().release();
    channel_ = new std::shared_ptr<grpc::Channel>(grpc::CreateChannel(
        "127.0.0.1:" + std::to_string(port), grpc::InsecureChannelCredentials()));
    stub_ = tif::v1::TrustService::NewStub(*channel_).release();
    RestOptions rest_options;
    rest_options.max_body_bytes = kMaxReceiveBytes;
    rest_ = new RestServer(core_service_, rest_options);
    auto rest_port = rest_->Start("127.0.0.1", 0);
    ASSERT_TRUE(rest_port.ok());
    rest_port_ = *rest_port;
    rest_->set_serving(true);
    http_ = new httplib::Client("127.0.0.1", *rest_port);
    // Two fitted agents: drone_0 for the control request (Score never changes state), drone_1
    // for stateful cases.
    ASSERT_EQ(FitStream(ValidFit(Header("alpha", "drone_0"))).error_code(), Code::OK);
    ASSERT_EQ(FitStream(ValidFit(Header("alpha", "drone_1"))).error_code(), Code::OK);
    tif::v1::FilterResponse out;
    ASSERT_EQ(FilterAt("drone_1", 0, &out).error_code(), Code::OK);
    ASSERT_EQ(FilterAt("drone_1", 1, &out).error_code(), Code::OK);
    control_ = new std::string(Control());
    ASSERT_FALSE(control_->empty());
  }
  static void TearDownTestSuite() {
    rest_->Stop();
    server_->Shutdown();
  }

  static grpc::Status FitStream(const std::vector<FitRequest>& requests) {
    grpc::ClientContext ctx;
    tif::v1::Detector out;
    auto writer = stub_->Fit(&ctx, &out);
    for (const auto& r : requests) {
      if (!writer->Write(r)) break;
    }
    writer->WritesDone();
    return writer->Finish();
  }
  static grpc::Status FilterAt(const std::string& agent, int step, tif::v1::FilterResponse* out) {
    grpc::ClientContext ctx;
    tif::v1::FilterRequest r;
    r.set_swarm("alpha");
    r.set_agent(agent);
    *r.mutable_frame() = GoodFrame(1, 0, step);
    r.mutable_frame()->set_step(step);
    return stub_->Filter(&ctx, r, out);
  }
  static grpc::Status ScoreFrame(const std::string& swarm, const std::string& agent,
                                 const tif::v1::Frame& frame) {
    grpc::ClientContext ctx;
    tif::v1::ScoreRequest r;
    r.set_swarm(swarm);
    r.set_agent(agent);
    *r.mutable_frame() = frame;
    tif::v1::ScoreResponse out;
    return stub_->Score(&ctx, r, &out);
  }
  // The control answer: drone_0's scores of three fixed frames, serialised.
  static std::string Control() {
    std::string out;
    for (int t = 0; t < 3; ++t) {
      grpc::ClientContext ctx;
      tif::v1::ScoreRequest r;
      r.set_swarm("alpha");
      r.set_agent("drone_0");
      *r.mutable_frame() = GoodFrame(0, 1, t);
      tif::v1::ScoreResponse response;
      if (!stub_->Score(&ctx, r, &response).ok()) return "";
      out += response.SerializeAsString();
    }
    return out;
  }

  static TrustCore* core_;
  static WorkPool* pool_;
  static ServiceCore* core_service_;
  static TrustGrpcService* service_;
  static grpc::Server* server_;
  static std::shared_ptr<grpc::Channel>* channel_;
  static tif::v1::TrustService::Stub* stub_;
  static RestServer* rest_;
  static int rest_port_;
  static httplib::Client* http_;
  static std::string* control_;
};

TrustCore* HostileInputTest::core_;
WorkPool* HostileInputTest::pool_;
ServiceCore* HostileInputTest::core_service_;
TrustGrpcService* HostileInputTest::service_;
grpc::Server* HostileInputTest::server_;
std::shared_ptr<grpc::Channel>* HostileInputTest::channel_;
tif::v1::TrustService::Stub* HostileInputTest::stub_;
RestServer* HostileInputTest::rest_;
int HostileInputTest::rest_port_ = 0;
httplib::Client* HostileInputTest::http_;
std::string* HostileInputTest::control_;

struct GrpcCase {
  std::string name;
  Code expected;
  std::function<grpc::Status()> call;
};

TEST_F(HostileInputTest, GrpcRequestsGetTheirDocumentedCodes) {
  auto fit_with = [](std::vector<FitRequest> r) { return [r] { return FitStream(r); }; };
  auto bad_spec = [&](std::function<void(tif::v1::DetectorSpec&)> change) {
    return fit_with(ValidFit(Header("alpha", "drone_9", SpecWith(change))));
  };
  auto bad_frame = [&](std::function<void(tif::v1::Frame&)> change) {
    std::vector<FitRequest> r = ValidFit(Header("alpha", "drone_9"));
    change(*r[5].mutable_frame()->mutable_frame());
    return fit_with(r);
  };
  auto score_with = [](std::function<void(tif::v1::Frame&)> change) {
    return [change] {
      tif::v1::Frame f = GoodFrame();
      change(f);
      return ScoreFrame("alpha", "drone_0", f);
    };
  };
  const std::string long_id(10'000, 'a');
  const std::vector<GrpcCase> cases = {
      {"fit: a frame before the header", Code::INVALID_ARGUMENT,
       fit_with({FrameRequest(0, GoodFrame()), Header("alpha", "drone_9")})},
      {"fit: two headers", Code::INVALID_ARGUMENT,
       fit_with({Header("alpha", "drone_9"), Header("alpha", "drone_9")})},
      {"fit: a header and no baseline", Code::INVALID_ARGUMENT, fit_with({Header("alpha", "drone_9")})},
      {"fit: empty stream", Code::INVALID_ARGUMENT, fit_with({})},
      {"fit: empty swarm id", Code::INVALID_ARGUMENT, fit_with(ValidFit(Header("", "drone_9")))},
      {"fit: path traversal in the swarm", Code::INVALID_ARGUMENT,
       fit_with(ValidFit(Header("../../etc", "drone_9")))},
      {"fit: swarm '..'", Code::INVALID_ARGUMENT, fit_with(ValidFit(Header("..", "drone_9")))},
      {"fit: a slash in the agent", Code::INVALID_ARGUMENT,
       fit_with(ValidFit(Header("alpha", "a/b")))},
      {"fit: a 10,000-character agent id", Code::INVALID_ARGUMENT,
       fit_with(ValidFit(Header("alpha", long_id)))},
      {"fit: unknown detector kind", Code::INVALID_ARGUMENT,
       bad_spec([](auto& s) { s.set_kind("svm"); })},
      {"fit: unknown feature configuration", Code::INVALID_ARGUMENT,
       bad_spec([](auto& s) { s.set_feature_configuration("everything"); })},
      {"fit: contamination 0.9", Code::INVALID_ARGUMENT,
       bad_spec([](auto& s) { s.set_contamination(0.9); })},
      {"fit: contamination NaN", Code::INVALID_ARGUMENT,
       bad_spec([](auto& s) { s.set_contamination(kNaN); })},
      {"fit: negative n_neighbors", Code::INVALID_ARGUMENT,
       bad_spec([](auto& s) {
         s.set_kind("lof");
         s.set_n_neighbors(-3);
       })},
      {"fit: false-alarm budget above 0.5", Code::INVALID_ARGUMENT,
       bad_spec([](auto& s) { s.set_false_alarm_budget(0.7); })},
      {"fit: a feature configuration for the dynamics detector", Code::INVALID_ARGUMENT,
       bad_spec([](auto& s) { s.set_feature_configuration("comprehensive"); })},
      {"fit: model recovery without the dynamics detector", Code::INVALID_ARGUMENT,
       bad_spec([](auto& s) {
         s.set_kind("lof");
         s.set_recovery("model");
       })},
      {"fit: message_size 0", Code::INVALID_ARGUMENT,
       bad_spec([](auto& s) { s.mutable_schema()->set_message_size(0); })},
      {"fit: a huge message dimension", Code::RESOURCE_EXHAUSTED,
       bad_spec([](auto& s) { s.mutable_schema()->set_message_size(1'000'000); })},
      {"fit: velocity block past the message", Code::INVALID_ARGUMENT,
       bad_spec([](auto& s) { s.mutable_schema()->set_velocity_offset(3); })},
      {"fit: negative time step", Code::INVALID_ARGUMENT,
       bad_spec([](auto& s) { s.mutable_schema()->set_dt(-0.1); })},
      {"fit: unknown temporal reference", Code::INVALID_ARGUMENT,
       bad_spec([](auto& s) { s.set_temporal_reference("future"); })},
      {"fit: unknown recovery", Code::INVALID_ARGUMENT,
       bad_spec([](auto& s) { s.set_recovery("magic"); })},
      {"fit: calibration fraction 1", Code::INVALID_ARGUMENT,
       bad_spec([](auto& s) { s.set_calibration_fraction(1.0); })},
      {"fit: NaN in a baseline message", Code::INVALID_ARGUMENT,
       bad_frame([](auto& f) { f.mutable_messages(0)->set_values(0, kNaN); })},
      {"fit: Inf in the own state", Code::INVALID_ARGUMENT,
       bad_frame([](auto& f) { f.set_own(1, kInf); })},
      {"fit: a message of the wrong size", Code::INVALID_ARGUMENT,
       bad_frame([](auto& f) { f.mutable_messages(0)->add_values(1.0); })},
      {"fit: a duplicate step", Code::INVALID_ARGUMENT,
       bad_frame([](auto& f) { f.set_step(f.step() - 1); })},
      {"fit: steps out of order", Code::INVALID_ARGUMENT,
       bad_frame([](auto& f) { f.set_step(1); })},
      {"fit: a duplicate sender in a frame", Code::INVALID_ARGUMENT,
       bad_frame([](auto& f) { *f.add_messages() = f.messages(0); })},
      {"fit: more senders than max_senders", Code::RESOURCE_EXHAUSTED,
       bad_frame([](auto& f) {
         for (int s = 10; s < 30; ++s) {
           auto* m = f.add_messages();
           *m = f.messages(0);
           m->set_sender(s);
         }
       })},
      {"fit: a baseline past max_baseline_vectors", Code::RESOURCE_EXHAUSTED, [] {
         std::vector<FitRequest> r = {Header("alpha", "drone_9")};
         for (int e = 0; e < 60; ++e) {
           for (const Frame& f : Baseline()[0][e % 6]) r.push_back(FrameRequest(e, FrameToProto(f)));
         }
         return FitStream(r);
       }},
      {"fit: one frame, fewer vectors than neighbours", Code::INVALID_ARGUMENT,
       fit_with({Header("alpha", "drone_9"), FrameRequest(0, GoodFrame())})},
      {"fit: a request past the message size limit", Code::RESOURCE_EXHAUSTED, [] {
         FitRequest big = Header("alpha", "drone_9");
         big.mutable_header()->set_agent(std::string(kMaxReceiveBytes + 10, 'x'));
         return FitStream({big});
       }},
      {"fit: past max_agents", Code::RESOURCE_EXHAUSTED, [] {
         // The third agent fits (limit 3); the fourth does not.
         if (FitStream(ValidFit(Header("alpha", "drone_2"))).error_code() != Code::OK) {
           return grpc::Status(Code::INTERNAL, "the setup fit failed");
         }
         return FitStream(ValidFit(Header("alpha", "drone_3")));
       }},
      {"score: unknown agent", Code::NOT_FOUND,
       [] { return ScoreFrame("alpha", "nobody", GoodFrame()); }},
      {"score: unknown swarm", Code::NOT_FOUND,
       [] { return ScoreFrame("beta", "drone_0", GoodFrame()); }},
      {"score: an invalid swarm id", Code::INVALID_ARGUMENT,
       [] { return ScoreFrame("bad id!", "drone_0", GoodFrame()); }},
      {"score: NaN in a message", Code::INVALID_ARGUMENT,
       score_with([](auto& f) { f.mutable_messages(0)->set_values(2, kNaN); })},
      {"score: -Inf in a message", Code::INVALID_ARGUMENT,
       score_with([](auto& f) { f.mutable_messages(1)->set_values(0, -kInf); })},
      {"score: a message of the wrong size", Code::INVALID_ARGUMENT,
       score_with([](auto& f) { f.mutable_messages(0)->clear_values(); })},
      {"score: a duplicate sender", Code::INVALID_ARGUMENT,
       score_with([](auto& f) { f.mutable_messages(1)->set_sender(f.messages(0).sender()); })},
      {"score: a negative sender", Code::INVALID_ARGUMENT,
       score_with([](auto& f) { f.mutable_messages(0)->set_sender(-1); })},
      {"score: own state of the wrong size", Code::INVALID_ARGUMENT,
       score_with([](auto& f) { f.add_own(0.0); })},
      {"score: more senders than max_senders", Code::RESOURCE_EXHAUSTED, score_with([](auto& f) {
         for (int s = 10; s < 30; ++s) {
           auto* m = f.add_messages();
           *m = f.messages(0);
           m->set_sender(s);
         }
       })},
      {"filter: the same step again", Code::FAILED_PRECONDITION,
       [] {
         tif::v1::FilterResponse out;
         return FilterAt("drone_1", 1, &out);
       }},
      {"filter: an earlier step", Code::FAILED_PRECONDITION,
       [] {
         tif::v1::FilterResponse out;
         return FilterAt("drone_1", 0, &out);
       }},
      {"stream: no swarm", Code::INVALID_ARGUMENT,
       [] {
         grpc::ClientContext ctx;
         auto stream = stub_->StreamFilter(&ctx);
         tif::v1::StreamFilterRequest r;
         auto* f = r.add_frames();
         f->set_agent("drone_0");
         *f->mutable_frame() = GoodFrame();
         stream->Write(r);
         stream->WritesDone();
         tif::v1::StreamFilterResponse out;
         while (stream->Read(&out)) {
         }
         return stream->Finish();
       }},
      {"stream: more agent frames than max_frames_per_request", Code::RESOURCE_EXHAUSTED,
       [] {
         grpc::ClientContext ctx;
         auto stream = stub_->StreamFilter(&ctx);
         tif::v1::StreamFilterRequest r;
         r.set_swarm("alpha");
         for (int i = 0; i < 100; ++i) {
           auto* f = r.add_frames();
           f->set_agent("drone_0");
           *f->mutable_frame() = GoodFrame();
         }
         r.set_score_only(true);
         stream->Write(r);
         stream->WritesDone();
         tif::v1::StreamFilterResponse out;
         while (stream->Read(&out)) {
         }
         return stream->Finish();
       }},
      {"get: a slash in the agent", Code::INVALID_ARGUMENT,
       [] {
         grpc::ClientContext ctx;
         tif::v1::GetDetectorRequest r;
         r.set_swarm("alpha");
         r.set_agent("../drone_0");
         tif::v1::Detector out;
         return stub_->GetDetector(&ctx, r, &out);
       }},
      {"delete: unknown agent", Code::NOT_FOUND,
       [] {
         grpc::ClientContext ctx;
         tif::v1::DeleteDetectorRequest r;
         r.set_swarm("alpha");
         r.set_agent("nobody");
         tif::v1::DeleteDetectorResponse out;
         return stub_->DeleteDetector(&ctx, r, &out);
       }},
      {"list: an invalid swarm id", Code::INVALID_ARGUMENT,
       [] {
         grpc::ClientContext ctx;
         tif::v1::ListDetectorsRequest r;
         r.set_swarm(std::string(300, 'z'));
         tif::v1::ListDetectorsResponse out;
         return stub_->ListDetectors(&ctx, r, &out);
       }},
  };
  ASSERT_GE(cases.size(), 30u);
  for (const auto& c : cases) {
    const grpc::Status s = c.call();
    EXPECT_EQ(s.error_code(), c.expected) << c.name << ": " << s.error_message();
    EXPECT_FALSE(s.error_message().empty()) << c.name << ": an error must say what was wrong";
    EXPECT_LT(s.error_message().size(), 2000u) << c.name << ": echoes the hostile input back";
    EXPECT_EQ(Control(), *control_) << "after " << c.name;
  }
  std::printf("%zu hostile gRPC requests, each with its code; the control answer never changed\n",
              cases.size());
}

struct RestCase {
  std::string name;
  int expected;
  std::function<httplib::Result()> call;
};

TEST_F(HostileInputTest, RestRequestsGetTheirDocumentedStatuses) {
  auto post = [](std::string path, std::string body) {
    return [path, body] { return http_->Post(path, body, "application/json"); };
  };
  const std::string score = "/v1/swarms/alpha/agents/drone_0:score";
  tif::v1::ScoreRequest good;
  *good.mutable_frame() = GoodFrame();
  const std::string good_json = Json(good);
  std::string nested(20'000, '[');
  nested += std::string(20'000, ']');
  const std::vector<RestCase> cases = {
      {"not JSON", 400, post(score, "{not json")},
      {"empty body", 400, post(score, "")},
      {"a JSON array", 400, post(score, "[1, 2, 3]")},
      {"deeply nested arrays", 400, post(score, nested)},
      {"an unknown field", 400, post(score, R"({"frame": {"step": 1}, "bogus": 3})")},
      {"a string where a number goes", 400, post(score, R"({"frame": {"step": "soon"}})")},
      {"an object where a list goes", 400, post(score, R"({"frame": {"own": {"x": 1}}})")},
      {"a number too large for a double", 400,
       post(score, R"({"frame": {"step": 1, "own": [1e400, 0, 0, 0]}})")},
      {"NaN spelled as a JSON string", 400,
       post(score, R"({"frame": {"step": 1, "own": ["NaN", 0, 0, 0]}})")},
      {"a step past int64", 400, post(score, R"({"frame": {"step": "99999999999999999999"}})")},
      {"a body naming another swarm", 400, post(score, R"({"swarm": "beta", "frame": {}})")},
      {"unknown agent", 404, post("/v1/swarms/alpha/agents/nobody:score", good_json)},
      // httplib decodes %2F before routing, so the path matches no route.
      {"path traversal, encoded", 404,
       post("/v1/swarms/..%2F..%2Fetc/agents/drone_0:score", good_json)},
      {"swarm '..' in the path", 400, post("/v1/swarms/../agents/drone_0:score", good_json)},
      // Found by fuzz_rest: an overlong UTF-8 form in the path was quoted into a JSON error.
      {"invalid UTF-8 in the path", 404, [] { return http_->Get("/v1/\xc1\xbe\xb5/x"); }},
      {"invalid UTF-8 in an id", 400,
       post("/v1/swarms/\xc1\xbe/agents/drone_0:score", good_json)},
      {"a 10,000-character agent id", 414,
       post("/v1/swarms/alpha/agents/" + std::string(10'000, 'a') + ":score", good_json)},
      {"a body past the size limit", 413,
       post(score, "{\"frame\": {\"own\": [" + std::string(kMaxReceiveBytes, '1') + "]}}")},
      {"unknown route", 404, [] { return http_->Get("/v2/nothing"); }},
      {"unknown verb", 404, post("/v1/swarms/alpha/agents/drone_0:explode", good_json)},
      {"GET on a POST route", 404, [] { return http_->Get("/v1/swarms/alpha/agents/drone_0:score"); }},
      {"fit: no frames", 400,
       post("/v1/swarms/alpha/agents/drone_8:fit",
            Json([] {
              tif::v1::FitBatch b;
              *b.mutable_spec() = client::SwarmDetectorSpec();
              return b;
            }()))},
      {"fit: wrong type in the spec", 400,
       post("/v1/swarms/alpha/agents/drone_8:fit", R"({"spec": {"contamination": "high"}})")},
      {"fit: NaN contamination", 400,
       post("/v1/swarms/alpha/agents/drone_8:fit", R"({"spec": {"contamination": "NaN"}})")},
      {"streamStep: frames of the wrong type", 400,
       post("/v1/swarms/alpha:streamStep", R"({"frames": "drone_0"})")},
      {"streamStep: an unknown agent", 404,
       post("/v1/swarms/alpha:streamStep",
            R"({"scoreOnly": true, "frames": [{"agent": "nobody", "frame": {"step": 0}}]})")},
      {"delete: unknown agent", 404, [] { return http_->Delete("/v1/swarms/alpha/agents/nobody"); }},
      // FAILED_PRECONDITION maps to 400, as in Google's HTTP mapping of gRPC codes.
      {"filter: the same step again", 400,
       post("/v1/swarms/alpha/agents/drone_1:filter", [] {
         tif::v1::FilterRequest r;
         *r.mutable_frame() = GoodFrame(1, 0, 1);
         return Json(r);
       }())},
  };
  ASSERT_GE(cases.size(), 20u);
  for (const auto& c : cases) {
    auto res = c.call();
    ASSERT_TRUE(res) << c.name << ": no answer (" << httplib::to_string(res.error()) << ")";
    EXPECT_EQ(res->status, c.expected) << c.name << ": " << res->body.substr(0, 300);
    EXPECT_LT(res->body.size(), 2000u) << c.name << ": echoes the hostile input back";
    if (res->get_header_value("Content-Type") == "application/json") {
      google::protobuf::Value parsed;
      EXPECT_TRUE(google::protobuf::util::JsonStringToMessage(res->body, &parsed).ok())
          << c.name << ": the answer is not valid JSON: " << res->body.substr(0, 300);
    }
    EXPECT_EQ(Control(), *control_) << "after " << c.name;
    auto health = http_->Get("/healthz");
    ASSERT_TRUE(health) << "after " << c.name;
    EXPECT_EQ(health->status, 200) << "after " << c.name;
  }
  std::printf("%zu hostile REST requests, each with its status; the control answer never changed\n",
              cases.size());
}

// One client may hold at most max_streams_per_client open streams; closing one frees a place,
// and other clients (another token) are not affected.
// Sends `bytes` on a fresh connection to the REST port (half-closing when `half_close`) and
// returns everything answered until the server closes or `wait` passes, with the time the first
// byte of the answer took (`wait` when none came).
struct Exchange {
  std::string answer;
  double first_byte_s;  // `wait` when nothing came
  double closed_s;      // when the server closed the connection; `wait` when it did not
};
Exchange RawExchange(int port, const std::string& bytes, bool half_close,
                     std::chrono::milliseconds wait) {
  const auto started = std::chrono::steady_clock::now();
  const int fd = ::socket(AF_INET, SOCK_STREAM | SOCK_CLOEXEC, 0);
  sockaddr_in address{};
  address.sin_family = AF_INET;
  address.sin_port = htons(static_cast<uint16_t>(port));
  address.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  std::string answer;
  double first_byte_s = std::chrono::duration<double>(wait).count();
  double closed_s = first_byte_s;
  if (::connect(fd, reinterpret_cast<sockaddr*>(&address), sizeof(address)) == 0 &&
      ::send(fd, bytes.data(), bytes.size(), MSG_NOSIGNAL) == static_cast<ssize_t>(bytes.size())) {
    if (half_close) ::shutdown(fd, SHUT_WR);
    char buffer[4096];
    while (true) {
      const auto left = wait - (std::chrono::steady_clock::now() - started);
      if (left <= std::chrono::milliseconds(0)) break;
      pollfd p{fd, POLLIN, 0};
      if (::poll(&p, 1, static_cast<int>(std::chrono::duration_cast<std::chrono::milliseconds>(left).count())) <= 0) break;
      const ssize_t n = ::recv(fd, buffer, sizeof(buffer), 0);
      if (n <= 0) {
        closed_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - started).count();
        break;
      }
      if (answer.empty()) {
        first_byte_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - started).count();
      }
      answer.append(buffer, static_cast<size_t>(n));
    }
  }
  ::close(fd);
  return {answer, first_byte_s, closed_s};
}

int CountOf(const std::string& text, const std::string& what) {
  int n = 0;
  for (size_t at = text.find(what); at != std::string::npos; at = text.find(what, at + 1)) ++n;
  return n;
}

TEST_F(HostileInputTest, HttpFramingIsStrictAndPipelinedRequestsAreAllAnswered) {
  const std::string get = "GET /healthz HTTP/1.1\r\nHost: t\r\n\r\n";
  // Three requests in one write: three answers, in order.
  auto pipelined = RawExchange(rest_port_, get + get + get, false, std::chrono::milliseconds(1500));
  EXPECT_EQ(CountOf(pipelined.answer, "HTTP/1.1 200"), 3) << pipelined.answer;
  const std::string post = "POST /v1/swarms/alpha/agents/drone_0:score HTTP/1.1\r\nHost: t\r\n";
  // RFC 7230 3.3.3: conflicting lengths, or a length with chunked coding, are refused.
  auto twice = RawExchange(
      rest_port_, post + "Content-Length: 2\r\nContent-Length: 3\r\n\r\n{}", false,
      std::chrono::seconds(3));
  EXPECT_EQ(twice.answer.rfind("HTTP/1.1 400", 0), 0u) << twice.answer;
  EXPECT_LT(twice.first_byte_s, 1.0);
  auto both = RawExchange(
      rest_port_,
      post + "Content-Length: 2\r\nTransfer-Encoding: chunked\r\n\r\n2\r\n{}\r\n0\r\n\r\n", false,
      std::chrono::seconds(3));
  EXPECT_EQ(both.answer.rfind("HTTP/1.1 400", 0), 0u) << both.answer;
  // A negative length is refused at once, not after the read timeout.
  auto negative = RawExchange(rest_port_, post + "Content-Length: -1\r\n\r\n", false, std::chrono::seconds(3));
  EXPECT_EQ(negative.answer.rfind("HTTP/1.1 400", 0), 0u) << negative.answer;
  EXPECT_LT(negative.first_byte_s, 1.0);
  // A body past the limit is refused from its Content-Length (and read off, so a client that
  // sends it all still gets the answer); an absurd one within the limit fails parsing quickly.
  const std::string large_body(2 * kMaxReceiveBytes, '1');
  auto large = RawExchange(
      rest_port_, post + "Content-Length: " + std::to_string(large_body.size()) + "\r\n\r\n" +
                      large_body, false, std::chrono::seconds(3));
  EXPECT_EQ(large.answer.rfind("HTTP/1.1 413", 0), 0u) << large.answer.substr(0, 200);
  EXPECT_LT(large.first_byte_s, 1.0);
  // (A fit's body may use the whole limit; a score request's is bounded by one frame.)
  const std::string fit = "POST /v1/swarms/alpha/agents/drone_8:fit HTTP/1.1\r\nHost: t\r\n";
  const std::string absurd_body(kMaxReceiveBytes - 1024, '[');
  auto absurd = RawExchange(
      rest_port_,
      fit + "Content-Length: " + std::to_string(absurd_body.size()) + "\r\n\r\n" + absurd_body,
      false, std::chrono::seconds(3));
  EXPECT_EQ(absurd.answer.rfind("HTTP/1.1 400", 0), 0u) << absurd.answer.substr(0, 200);
  EXPECT_LT(absurd.first_byte_s, 1.0);
  // So may a stream step's (every agent's frame of the step): read and parsed, not a 413.
  const std::string step = "POST /v1/swarms/alpha:streamStep HTTP/1.1\r\nHost: t\r\n";
  auto absurd_step = RawExchange(
      rest_port_,
      step + "Content-Length: " + std::to_string(absurd_body.size()) + "\r\n\r\n" + absurd_body,
      false, std::chrono::seconds(3));
  EXPECT_EQ(absurd_step.answer.rfind("HTTP/1.1 400", 0), 0u) << absurd_step.answer.substr(0, 200);
  // A body shorter than announced, from a client that closed its side: no request, no wait.
  auto short_body = RawExchange(rest_port_, post + "Content-Length: 100\r\n\r\n{}",
                                           true, std::chrono::seconds(3));
  EXPECT_LT(short_body.closed_s, 1.0) << short_body.answer;
  EXPECT_EQ(Control(), *control_);
}

// One HTTP answer taken apart: the status, the Content-Type and the body (by Content-Length).
struct HttpAnswer {
  int status = 0;
  std::string content_type;
  std::string body;
};
HttpAnswer ParseAnswer(const std::string& raw) {
  HttpAnswer a;
  const size_t head_end = raw.find("\r\n\r\n");
  if (raw.rfind("HTTP/1.", 0) != 0 || head_end == std::string::npos || raw.size() < 12) return a;
  a.status = std::atoi(raw.substr(9, 3).c_str());
  size_t length = 0;
  for (size_t at = raw.find("\r\n") + 2; at < head_end;) {
    const size_t eol = raw.find("\r\n", at);
    const std::string line = raw.substr(at, eol - at);
    const size_t colon = line.find(':');
    if (colon != std::string::npos) {
      std::string name = line.substr(0, colon);
      std::string value = line.substr(colon + 1);
      value.erase(0, value.find_first_not_of(' '));
      for (char& c : name) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
      if (name == "content-type") a.content_type = value;
      if (name == "content-length") length = std::strtoul(value.c_str(), nullptr, 10);
    }
    at = eol + 2;
  }
  a.body = raw.substr(head_end + 4, length);
  return a;
}

// The REST adapter's error shape: {"code": "NAME", "message": "...", "details": [...]}.
void ExpectApiError(const std::string& name, const std::string& raw,
                    const std::vector<int>& statuses) {
  const HttpAnswer a = ParseAnswer(raw);
  EXPECT_THAT(statuses, ::testing::Contains(a.status)) << name << ": " << raw.substr(0, 300);
  EXPECT_EQ(a.content_type.rfind("application/json", 0), 0u)
      << name << ": Content-Type '" << a.content_type << "'";
  google::protobuf::Struct error;
  ASSERT_TRUE(google::protobuf::util::JsonStringToMessage(a.body, &error).ok())
      << name << ": the body is not a JSON object: " << a.body.substr(0, 300);
  const auto& f = error.fields();
  ASSERT_TRUE(f.count("code") && f.count("message") && f.count("details"))
      << name << ": " << a.body;
  EXPECT_THAT(f.at("code").string_value(), ::testing::MatchesRegex("[A-Z_]+")) << name;
  EXPECT_FALSE(f.at("message").string_value().empty()) << name;
  EXPECT_TRUE(f.at("details").has_list_value()) << name << ": " << a.body;
  EXPECT_LT(a.body.size(), 2000u) << name << ": echoes the hostile input back";
}

struct RawCase {
  std::string name;
  std::string bytes;
  std::vector<int> statuses;
};

// Framing errors evhttp used to answer with its own HTML pages (or not at all): each gets the
// API's JSON error at once, and the server stays up.
TEST_F(HostileInputTest, HttpFramingErrorsAreAnsweredInTheApiErrorShape) {
  static constexpr char kNulInPath[] = "GET /v1/\0detectors HTTP/1.1\r\nHost: t\r\n\r\n";
  const std::string post = "POST /v1/swarms/alpha/agents/drone_0:score HTTP/1.1\r\nHost: t\r\n";
  const std::string chunked = post + "Transfer-Encoding: chunked\r\n\r\n";
  std::string many_headers = "GET /healthz HTTP/1.1\r\nHost: t\r\n";
  for (int i = 0; i < 20'000; ++i) many_headers += absl::StrCat("X-", i, ": a\r\n");
  const std::vector<RawCase> cases = {
      {"a NUL byte in the path", std::string(kNulInPath, sizeof(kNulInPath) - 1), {400}},
      {"Content-Length -1", post + "Content-Length: -1\r\n\r\n", {400}},
      {"Content-Length and chunked",
       post + "Content-Length: 2\r\nTransfer-Encoding: chunked\r\n"
              "\r\n2\r\n{}\r\n0\r\n\r\n",
       {400}},
      {"chunk size ZZZ", chunked + "ZZZ\r\n{}\r\n0\r\n\r\n", {400}},
      {"a chunk past the body limit", chunked + "ffffffffffffffff\r\n{}\r\n0\r\n\r\n", {413}},
      {"no CRLF after a chunk", chunked + "2\r\n{}XX0\r\n\r\n", {400}},
      {"an HTTP/0.9 request line", "GET /healthz\r\n\r\n", {400, 505}},
      {"HTTP/2.0 in the request line", "GET /healthz HTTP/2.0\r\nHost: t\r\n\r\n", {505}},
      {"a 1 MiB header",
       "GET /healthz HTTP/1.1\r\nHost: t\r\nX-Big: " + std::string(1 << 20, 'a') + "\r\n\r\n",
       {431}},
      {"20,000 header lines", many_headers + "\r\n", {431}},
      {"a header line without a colon", "GET /healthz HTTP/1.1\r\nHost t\r\n\r\n", {400}},
      {"an obsolete folded header", "GET /healthz HTTP/1.1\r\nHost: t\r\n folded\r\n\r\n", {400}},
      {"TRACE", "TRACE / HTTP/1.1\r\nHost: t\r\n\r\n", {501}},
      {"CONNECT", "CONNECT 127.0.0.1:22 HTTP/1.1\r\nHost: 127.0.0.1:22\r\n\r\n", {405, 501}},
      {"an unknown method", "BREW /healthz HTTP/1.1\r\nHost: t\r\n\r\n", {501}},
      {"a transfer coding other than chunked", post + "Transfer-Encoding: gzip\r\n\r\n", {501}},
      {"an unknown expectation", post + "Expect: 200-ok\r\nContent-Length: 2\r\n\r\n{}", {417}},
      // Refused from the header, before the body is read (none is sent): the server's limit.
      {"Content-Length past the body limit", post + "Content-Length: 60000000\r\n\r\n", {413}},
      // A score request is one frame: far less than the server's limit is already too much.
      {"Content-Length past the route's limit",
       post + "Content-Length: " + std::to_string(kMaxReceiveBytes / 2) + "\r\n\r\n",
       {413}},
  };
  for (const auto& c : cases) {
    const Exchange e = RawExchange(rest_port_, c.bytes, false, std::chrono::seconds(3));
    ExpectApiError(c.name, e.answer, c.statuses);
    EXPECT_LT(e.first_byte_s, 1.0) << c.name << ": not answered at once";
    auto health = http_->Get("/healthz");
    ASSERT_TRUE(health) << "after " << c.name;
    EXPECT_EQ(health->status, 200) << "after " << c.name;
  }
  EXPECT_EQ(Control(), *control_);
}

// Framing the RFC allows and evhttp did not parse is served like any other request.
TEST_F(HostileInputTest, ValidUnusualFramingIsServed) {
  tif::v1::ScoreRequest r;
  *r.mutable_frame() = GoodFrame();
  const std::string json = Json(r);
  const std::string head =
      "POST /v1/swarms/alpha/agents/drone_0:score HTTP/1.1\r\nHost: t\r\n"
      "Content-Type: application/json\r\nConnection: close\r\n";
  const std::vector<RawCase> cases = {
      {"a chunk extension and a trailer",
       head + "Transfer-Encoding: chunked\r\n\r\n" + absl::StrCat(absl::Hex(json.size())) +
           ";name=value\r\n" + json + "\r\n0\r\nX-Trailer: 1\r\n\r\n",
       {200}},
      {"an empty line before the request line",
       "\r\n" + head + "Content-Length: " + std::to_string(json.size()) + "\r\n\r\n" + json,
       {200}},
  };
  for (const auto& c : cases) {
    const Exchange e = RawExchange(rest_port_, c.bytes, false, std::chrono::seconds(3));
    const HttpAnswer a = ParseAnswer(e.answer);
    EXPECT_EQ(a.status, 200) << c.name << ": " << e.answer.substr(0, 300);
    EXPECT_NE(a.body.find("verdicts"), std::string::npos) << c.name << ": " << a.body;
  }
  // A POST without a length has an empty body (evhttp refused it when a Connection header
  // came with it): the adapter judges the empty request.
  const Exchange no_length = RawExchange(
      rest_port_,
      "POST /v1/swarms/alpha/agents/drone_0:score HTTP/1.1\r\nHost: t\r\n"
      "Connection: keep-alive\r\n\r\n",
      false, std::chrono::seconds(1));
  ExpectApiError("a POST without a length", no_length.answer, {400});
  EXPECT_NE(no_length.answer.find("frame"), std::string::npos) << no_length.answer;
}

// Sends `bytes` a few at a time (so that they arrive in many reads), then reads the answers
// until the server closes or `wait` passes.
std::string DrippedExchange(int port, const std::string& bytes, std::chrono::milliseconds wait) {
  const int fd = ::socket(AF_INET, SOCK_STREAM | SOCK_CLOEXEC, 0);
  sockaddr_in address{};
  address.sin_family = AF_INET;
  address.sin_port = htons(static_cast<uint16_t>(port));
  address.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  std::string answer;
  if (::connect(fd, reinterpret_cast<sockaddr*>(&address), sizeof(address)) == 0) {
    const int on = 1;
    ::setsockopt(fd, IPPROTO_TCP, TCP_NODELAY, &on, sizeof(on));
    for (size_t at = 0; at < bytes.size(); at += 3) {
      ::send(fd, bytes.data() + at, std::min<size_t>(3, bytes.size() - at), MSG_NOSIGNAL);
      if (at % 96 == 0) std::this_thread::sleep_for(std::chrono::milliseconds(1));
    }
    const auto until = std::chrono::steady_clock::now() + wait;
    char buffer[4096];
    while (std::chrono::steady_clock::now() < until) {
      pollfd p{fd, POLLIN, 0};
      if (::poll(&p, 1, 100) <= 0) continue;
      const ssize_t n = ::recv(fd, buffer, sizeof(buffer), 0);
      if (n <= 0) break;
      answer.append(buffer, static_cast<size_t>(n));
    }
  }
  ::close(fd);
  return answer;
}

// A request split anywhere is the same request, and a refusal is answered after the answers
// to the requests before it on the connection, in their order.
TEST_F(HostileInputTest, SplitRequestsAndPipelinedRefusalsKeepTheirOrder) {
  tif::v1::ScoreRequest r;
  *r.mutable_frame() = GoodFrame();
  const std::string json = Json(r);
  const std::string head = "POST /v1/swarms/alpha/agents/drone_0:score HTTP/1.1\r\nHost: t\r\n";
  std::string chunks;
  for (size_t at = 0; at < json.size(); at += 50) {
    const std::string piece = json.substr(at, 50);
    chunks += absl::StrCat(absl::Hex(piece.size()), "\r\n", piece, "\r\n");
  }
  const std::string chunked = head + "Transfer-Encoding: chunked\r\n\r\n" + chunks + "0\r\n\r\n";
  const std::string sized =
      head + "Content-Length: " + std::to_string(json.size()) + "\r\n\r\n" + json;
  const std::string answers = DrippedExchange(
      rest_port_, chunked + sized + "TRACE / HTTP/1.1\r\n\r\n" + sized, std::chrono::seconds(5));
  // Two scores, then the refusal; the request after it is not served.
  std::vector<HttpAnswer> parsed;
  for (size_t at = 0; at < answers.size();) {
    const size_t next = answers.find("HTTP/1.1 ", at + 1);
    parsed.push_back(ParseAnswer(answers.substr(at, next == std::string::npos ? next : next - at)));
    at = next == std::string::npos ? answers.size() : next;
  }
  ASSERT_EQ(parsed.size(), 3u) << answers;
  EXPECT_EQ(parsed[0].status, 200) << answers;
  EXPECT_EQ(parsed[1].status, 200) << answers;
  EXPECT_EQ(parsed[0].body, parsed[1].body);
  EXPECT_EQ(parsed[2].status, 501) << answers;
  EXPECT_NE(parsed[2].body.find("TRACE"), std::string::npos) << parsed[2].body;
}

// Only JSON bodies are parsed; a request without a Content-Type is taken as JSON.
TEST_F(HostileInputTest, NonJsonBodiesAreRefusedWith415) {
  tif::v1::ScoreRequest r;
  *r.mutable_frame() = GoodFrame();
  const std::string json = Json(r);
  const std::string score = "/v1/swarms/alpha/agents/drone_0:score";
  for (const std::string type : {"multipart/form-data; boundary=x", "text/plain",
                                 "application/x-www-form-urlencoded", "application/jsonx"}) {
    auto res = http_->Post(score, json, type);
    ASSERT_TRUE(res) << type;
    ExpectApiError(type,
                   absl::StrCat("HTTP/1.1 ", res->status,
                                " X\r\nContent-Type: ", res->get_header_value("Content-Type"),
                                "\r\nContent-Length: ", res->body.size(), "\r\n\r\n", res->body),
                   {415});
  }
  for (const std::string type :
       {"application/json", "application/json; charset=utf-8", "Application/JSON;charset=UTF-8"}) {
    auto res = http_->Post(score, json, type);
    ASSERT_TRUE(res) << type;
    EXPECT_EQ(res->status, 200) << type << ": " << res->body;
  }
  const std::string bare =
      absl::StrCat("POST ", score, " HTTP/1.1\r\nHost: t\r\nConnection: close\r\n",
                   "Content-Length: ", json.size(), "\r\n\r\n", json);
  EXPECT_EQ(
      ParseAnswer(RawExchange(rest_port_, bare, false, std::chrono::seconds(3)).answer).status,
      200);
  // A 415 for a fit, too, refused before the body reaches the fit pool.
  auto fit = http_->Post("/v1/swarms/alpha/agents/drone_8:fit", "{}", "text/csv");
  ASSERT_TRUE(fit);
  EXPECT_EQ(fit->status, 415) << fit->body;
}

// The metrics port is the server's too: what it does not serve is answered in the API's error
// shape with its status, as an unmatched REST route is, while a scrape gets the exposition format.
TEST(MetricsPortTest, EveryErrorIsTheApiErrorAndAScrapeIsTheExpositionFormat) {
  auto registry = std::make_shared<prometheus::Registry>();
  ServiceMetrics metrics(registry);
  const std::unique_ptr<HttpServer> server = MetricsHttpServer(registry);
  auto port = server->Start("127.0.0.1", 0);
  ASSERT_TRUE(port.ok()) << port.status();
  const std::string close = "Host: t\r\nConnection: close\r\n";
  const std::vector<RawCase> cases = {
      {"another path", "GET /healthz HTTP/1.1\r\n" + close + "\r\n", {404}},
      {"the root", "GET / HTTP/1.1\r\n" + close + "\r\n", {404}},
      {"a path below /metrics", "GET /metrics/x HTTP/1.1\r\n" + close + "\r\n", {404}},
      {"POST /metrics",
       "POST /metrics HTTP/1.1\r\n" + close + "Content-Length: 2\r\n\r\n{}",
       {404}},
      {"a header line without a colon", "GET /metrics HTTP/1.1\r\nHost t\r\n\r\n", {400}},
      {"TRACE", "TRACE /metrics HTTP/1.1\r\n" + close + "\r\n", {501}},
  };
  for (const auto& c : cases) {
    const Exchange e = RawExchange(*port, c.bytes, false, std::chrono::seconds(3));
    ExpectApiError(c.name, e.answer, c.statuses);
  }
  const HttpAnswer scrape =
      ParseAnswer(RawExchange(*port, "GET /metrics HTTP/1.1\r\n" + close + "\r\n", false,
                              std::chrono::seconds(3))
                      .answer);
  EXPECT_EQ(scrape.status, 200);
  EXPECT_EQ(scrape.content_type, "text/plain; version=0.0.4");
  EXPECT_THAT(scrape.body, ::testing::HasSubstr("tif_fitted_detectors"));
}

// Overflowing messages (finite, but past what the features can square or difference) still get
// finite scores over both transports, for each of the paper's feature detectors.
TEST(FiniteScoreTest, HugeValuesGiveFiniteScoresOverGrpcAndRest) {
  TrustCore core;
  WorkPool pool(1, 4);
  ServiceCore service(&core, &pool);
  TrustGrpcService grpc_service(&service);
  grpc::ServerBuilder builder;
  int port = 0;
  builder.AddListeningPort("127.0.0.1:0", grpc::InsecureServerCredentials(), &port);
  builder.RegisterService(&grpc_service);
  auto server = builder.BuildAndStart();
  auto stub = tif::v1::TrustService::NewStub(
      grpc::CreateChannel("127.0.0.1:" + std::to_string(port), grpc::InsecureChannelCredentials()));
  RestServer rest(&service);
  auto rest_port = rest.Start("127.0.0.1", 0);
  ASSERT_TRUE(rest_port.ok());
  httplib::Client http("127.0.0.1", *rest_port);
  for (const std::string kind : {"lof", "iforest", "autoencoder"}) {
    tif::v1::DetectorSpec spec = client::SwarmDetectorSpec();
    spec.set_kind(kind);
    spec.set_feature_configuration("comprehensive");
    {
      grpc::ClientContext ctx;
      tif::v1::Detector out;
      auto writer = stub->Fit(&ctx, &out);
      for (const auto& r : ValidFit(Header("alpha", kind, spec))) writer->Write(r);
      writer->WritesDone();
      ASSERT_TRUE(writer->Finish().ok()) << kind;
    }
    tif::v1::ScoreRequest r;
    r.set_swarm("alpha");
    r.set_agent(kind);
    *r.mutable_frame() = GoodFrame(0, 1, 5);
    for (auto& v : *r.mutable_frame()->mutable_messages(1)->mutable_values()) v = 1e308;
    grpc::ClientContext ctx;
    tif::v1::ScoreResponse out;
    const grpc::Status s = stub->Score(&ctx, r, &out);
    ASSERT_TRUE(s.ok()) << kind << ": " << s.error_message();
    for (const auto& v : out.verdicts()) {
      EXPECT_TRUE(std::isfinite(v.score()))
          << kind << " sender " << v.sender() << ": " << v.score();
      EXPECT_TRUE(v.trust() >= 0 && v.trust() <= 1) << kind << ": " << v.trust();
    }
    EXPECT_FALSE(out.verdicts(1).trusted()) << kind;
    auto res = http.Post("/v1/swarms/alpha/agents/" + kind + ":score", Json(r), "application/json");
    ASSERT_TRUE(res);
    EXPECT_EQ(res->status, 200) << res->body;
    google::protobuf::Struct body;
    ASSERT_TRUE(google::protobuf::util::JsonStringToMessage(res->body, &body).ok()) << res->body;
    for (const auto& v : body.fields().at("verdicts").list_value().values()) {
      const auto& fields = v.struct_value().fields();
      ASSERT_TRUE(fields.count("score")) << res->body;
      EXPECT_TRUE(fields.at("score").has_number_value()) << kind << ": " << res->body;
    }
  }
  rest.Stop();
  server->Shutdown();
}

// A server whose stream quota is 2 per client, with an optional auth policy.
struct QuotaServer {
  explicit QuotaServer(const AuthPolicy* policy) {
    AuthGate gate;
    gate.policy = policy;
    core_service = std::make_unique<ServiceCore>(&core, &pool, nullptr, gate,
                                                 /*max_streams_per_client=*/2);
    service = std::make_unique<TrustGrpcService>(core_service.get());
    grpc::ServerBuilder builder;
    builder.AddListeningPort("127.0.0.1:0", grpc::InsecureServerCredentials(), &port);
    builder.RegisterService(service.get());
    server = builder.BuildAndStart();
    stub = tif::v1::TrustService::NewStub(grpc::CreateChannel(
        "127.0.0.1:" + std::to_string(port), grpc::InsecureChannelCredentials()));
  }
  ~QuotaServer() { server->Shutdown(std::chrono::system_clock::now()); }

  struct Open {
    grpc::ClientContext ctx;
    std::unique_ptr<grpc::ClientReaderWriter<tif::v1::StreamFilterRequest,
                                             tif::v1::StreamFilterResponse>> stream;
    // Closes the stream and gives its status.
    grpc::Status Close() {
      stream->WritesDone();
      tif::v1::StreamFilterResponse out;
      while (stream->Read(&out)) {
      }
      return stream->Finish();
    }
  };
  // A stream is open on the server once it answered a request (an empty one: no frames).
  std::pair<std::unique_ptr<Open>, bool> OpenAnswered(const std::string& token) {
    auto o = OpenSilent(token);
    tif::v1::StreamFilterRequest r;
    r.set_swarm("alpha");
    tif::v1::StreamFilterResponse out;
    const bool answered = o->stream->Write(r) && o->stream->Read(&out);
    return {std::move(o), answered};
  }
  // A stream that sends nothing: it holds its place from the moment the server admits it.
  std::unique_ptr<Open> OpenSilent(const std::string& token) {
    auto o = std::make_unique<Open>();
    // A stream wrongly admitted must not hang the test.
    o->ctx.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(10));
    if (!token.empty()) o->ctx.AddMetadata("authorization", "Bearer " + token);
    o->stream = stub->StreamFilter(&o->ctx);
    return o;
  }

  TrustCore core;
  WorkPool pool{1, 4};
  std::unique_ptr<ServiceCore> core_service;
  std::unique_ptr<TrustGrpcService> service;
  std::unique_ptr<grpc::Server> server;
  int port = 0;
  std::unique_ptr<tif::v1::TrustService::Stub> stub;
};

// A stream's share of the quota is free before its client hears the end: a client that opens
// its next stream right after the last one finished is never refused for it (the share used to
// be given back only in OnDone, after the status had gone out).
TEST(StreamQuotaTest, AFinishedStreamNoLongerCounts) {
  QuotaServer server(nullptr);
  auto [held, held_answered] = server.OpenAnswered("");
  ASSERT_TRUE(held_answered);
  int refused = 0;
  for (int i = 0; i < 300; ++i) {
    auto [next, answered] = server.OpenAnswered("");
    const grpc::Status closed = next->Close();
    if (!answered || !closed.ok()) ++refused;
  }
  EXPECT_EQ(refused, 0);
  EXPECT_TRUE(held->Close().ok());
}

TEST(StreamQuotaTest, StreamsPerClientAreLimited) {
  QuotaServer s(nullptr);
  auto first = s.OpenAnswered("");
  auto second = s.OpenAnswered("");
  ASSERT_TRUE(first.second && second.second);
  auto third = s.OpenAnswered("");
  EXPECT_FALSE(third.second);
  const grpc::Status refused = third.first->stream->Finish();
  EXPECT_EQ(refused.error_code(), Code::RESOURCE_EXHAUSTED);
  EXPECT_THAT(refused.error_message(), ::testing::HasSubstr("2 open fits and streams"));
  // Without auth a token proves nothing: a claimed one is still the same client (its address).
  auto claimed = s.OpenAnswered("another-client-token-123");
  EXPECT_FALSE(claimed.second);
  EXPECT_EQ(claimed.first->stream->Finish().error_code(), Code::RESOURCE_EXHAUSTED);
  // Closing one frees its place.
  EXPECT_TRUE(first.first->Close().ok());
  std::this_thread::sleep_for(std::chrono::milliseconds(100));  // OnDone runs after Finish
  auto again = s.OpenAnswered("");
  EXPECT_TRUE(again.second);
  second.first->Close();
  again.first->Close();
}

TEST(StreamQuotaTest, TheQuotaIsKeyedByTheAuthenticatedIdentityNotTheClaimedToken) {
  auto policy = AuthPolicy::Parse("alpha token-of-team-a-000001\nalpha token-of-team-b-000002\n");
  ASSERT_TRUE(policy.ok()) << policy.status();
  QuotaServer s(&*policy);
  // Made-up tokens are all the same client (the address) and are refused at admission once it
  // has its two streams, not each admitted and refused only at its first message.
  std::vector<std::unique_ptr<QuotaServer::Open>> made_up;
  for (int i = 0; i < 2; ++i) made_up.push_back(s.OpenSilent("made-up-token-00000" + std::to_string(i)));
  std::this_thread::sleep_for(std::chrono::milliseconds(100));  // the server admits them
  auto refused = s.OpenSilent("made-up-token-000009");
  EXPECT_EQ(refused->Close().error_code(), Code::RESOURCE_EXHAUSTED);
  // A real token is its own client: two streams, and a third refused.
  auto a1 = s.OpenAnswered("token-of-team-a-000001");
  auto a2 = s.OpenAnswered("token-of-team-a-000001");
  EXPECT_TRUE(a1.second && a2.second);
  auto a3 = s.OpenAnswered("token-of-team-a-000001");
  EXPECT_FALSE(a3.second);
  EXPECT_EQ(a3.first->stream->Finish().error_code(), Code::RESOURCE_EXHAUSTED);
  auto b = s.OpenAnswered("token-of-team-b-000002");
  EXPECT_TRUE(b.second);
  for (auto& o : made_up) o->Close();
  a1.first->Close();
  a2.first->Close();
  b.first->Close();
}

}  // namespace
}  // namespace tif::server
