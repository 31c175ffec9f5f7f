// The trust service over loopback gRPC (in-process server on a free port): Fit, Score, Filter and
// the stream give the engine's answers; bad input gets its exact code and changes nothing;
// concurrent clients; persistence round trips.
#include <filesystem>
#include <thread>

#include "gmock/gmock.h"
#include "grpcpp/grpcpp.h"
#include "gtest/gtest.h"
#include "google/rpc/error_details.pb.h"
#include "google/rpc/status.pb.h"
#include "absl/strings/str_cat.h"
#include "common/file_io.h"
#include "google/protobuf/struct.pb.h"
#include "google/protobuf/util/json_util.h"
#include "client/trust_client.h"
#include "server/detector_store.h"
#include "prometheus/exposer.h"
#include "prometheus/registry.h"
#include "server/metrics.h"
#include "server/rest_service.h"
#include "server/grpc_service.h"
#include "server/trust_core.h"
#include "sim/baseline_recorder.h"
#include "sim/mappo_policy.h"
#include "tests/testing/status_matchers.h"
#include "tif/v1/trust_service.grpc.pb.h"
// Last: httplib.h pulls in <resolv.h>, whose _res macro breaks Eigen headers included after it.
#include "httplib.h"

namespace tif::server {
namespace {

using convert::FrameToProto;
using convert::SpecFromProto;

using ::testing::HasSubstr;

tif::v1::Frame ToProto(const Frame& f) { return FrameToProto(f); }

tif::v1::DetectorSpec SwarmSpec() {
  tif::v1::DetectorSpec spec = client::SwarmDetectorSpec();
  spec.set_kind("lof");
  spec.set_feature_configuration("comprehensive");
  return spec;
}

struct Recorded {
  sim::SwarmBaseline baseline;  // [agent][episode]
  sim::SwarmBaseline test;
};

const Recorded& Data() {
  static const Recorded* data = [] {
    auto policy = sim::MappoPolicy::LoadFile(std::string(TIF_SOURCE_DIR) +
                                             "/models/policy_3drones.tifp");
    EXPECT_TRUE(policy.ok()) << policy.status();
    sim::SwarmConfig config;
    auto* r = new Recorded;
    r->baseline = *sim::RecordBaseline(config, *policy, {}, 10, 7000);
    r->test = *sim::RecordBaseline(config, *policy, {}, 2, 8000);
    return r;
  }();
  return *data;
}

class TrustServiceTest : public ::testing::Test {
 protected:
  void SetUp() override {
    Limits limits;
    limits.max_agents = 5;
    limits.max_baseline_vectors = 50'000;
    core_ = std::make_unique<TrustCore>(limits);
    pool_ = std::make_unique<WorkPool>(2, 8);
    core_service_ = std::make_unique<ServiceCore>(core_.get(), pool_.get(), nullptr, auth_);
    service_ = std::make_unique<TrustGrpcService>(core_service_.get());
    registry_ = std::make_shared<prometheus::Registry>();
    metrics_ = std::make_unique<ServiceMetrics>(registry_);
    core_->set_observer(metrics_.get());
    grpc::ServerBuilder builder;
    int port = 0;
    builder.AddListeningPort("127.0.0.1:0", grpc::InsecureServerCredentials(), &port);
    builder.RegisterService(service_.get());
    std::vector<std::unique_ptr<grpc::experimental::ServerInterceptorFactoryInterface>> creators;
    creators.push_back(metrics_->InterceptorFactory());
    builder.experimental().SetInterceptorCreators(std::move(creators));
    server_ = builder.BuildAndStart();
    ASSERT_NE(port, 0);
    channel_ = grpc::CreateChannel("127.0.0.1:" + std::to_string(port),
                                   grpc::InsecureChannelCredentials());
    stub_ = tif::v1::TrustService::NewStub(channel_);
  }
  void TearDown() override {
    server_->Shutdown();
    server_->Wait();
  }

  grpc::Status Fit(const std::string& agent_id, int agent, const tif::v1::DetectorSpec& spec,
                   tif::v1::Detector* out, int episodes = 10) {
    grpc::ClientContext ctx;
    if (!token_.empty()) ctx.AddMetadata("authorization", "Bearer " + token_);
    auto writer = stub_->Fit(&ctx, out);
    tif::v1::FitRequest header;
    header.mutable_header()->set_swarm("alpha");
    header.mutable_header()->set_agent(agent_id);
    *header.mutable_header()->mutable_spec() = spec;
    writer->Write(header);
    for (int e = 0; e < episodes; ++e) {
      for (const Frame& f : Data().baseline[agent][e]) {
        tif::v1::FitRequest r;
        r.mutable_frame()->set_episode(e);
        *r.mutable_frame()->mutable_frame() = ToProto(f);
        if (!writer->Write(r)) break;
      }
    }
    writer->WritesDone();
    return writer->Finish();
  }

  grpc::Status Filter(const std::string& agent, const Frame& f, tif::v1::FilterResponse* out) {
    grpc::ClientContext ctx;
    if (!token_.empty()) ctx.AddMetadata("authorization", "Bearer " + token_);
    tif::v1::FilterRequest r;
    r.set_swarm("alpha");
    r.set_agent(agent);
    *r.mutable_frame() = ToProto(f);
    return stub_->Filter(&ctx, r, out);
  }

  grpc::Status Score(const std::string& agent, const tif::v1::Frame& f,
                     tif::v1::ScoreResponse* out) {
    grpc::ClientContext ctx;
    if (!token_.empty()) ctx.AddMetadata("authorization", "Bearer " + token_);
    tif::v1::ScoreRequest r;
    r.set_swarm("alpha");
    r.set_agent(agent);
    *r.mutable_frame() = f;
    return stub_->Score(&ctx, r, out);
  }

  AuthGate auth_;  // set by fixtures that test authentication, before SetUp
  std::shared_ptr<prometheus::Registry> registry_;
  std::unique_ptr<ServiceMetrics> metrics_;
  std::unique_ptr<TrustCore> core_;
  std::unique_ptr<WorkPool> pool_;
  std::unique_ptr<ServiceCore> core_service_;
  std::unique_ptr<TrustGrpcService> service_;
  std::unique_ptr<grpc::Server> server_;
  std::shared_ptr<grpc::Channel> channel_;
  std::unique_ptr<tif::v1::TrustService::Stub> stub_;
  std::string token_;  // sent as a bearer token when set
};

TEST_F(TrustServiceTest, FitThenFilterGivesTheEnginesDecisions) {
  tif::v1::Detector d;
  ASSERT_TRUE(Fit("drone_0", 0, SwarmSpec(), &d).ok());
  EXPECT_EQ(d.name(), "swarms/alpha/agents/drone_0");
  EXPECT_EQ(d.feature_dimension(), 14);
  EXPECT_EQ(d.senders_per_frame(), 2);
  EXPECT_EQ(d.baseline_vectors() + d.calibration_vectors(), 10 * 200 * 2);
  EXPECT_EQ(d.spec().recovery(), "historical_average");

  auto spec = SpecFromProto(SwarmSpec());
  ASSERT_TRUE(spec.ok());
  auto model = FilterModel::Fit(Data().baseline[0], *spec);
  ASSERT_TRUE(model.ok());
  EXPECT_EQ(d.threshold(), (*model)->trust_model().threshold());
  AgentFilter direct(*model);
  for (const Frame& f : Data().test[0][0]) {
    tif::v1::FilterResponse got;
    ASSERT_TRUE(Filter("drone_0", f, &got).ok());
    auto want = direct.Filter(f);
    ASSERT_TRUE(want.ok());
    ASSERT_EQ(got.verdicts_size(), 2);
    for (int k = 0; k < 2; ++k) {
      EXPECT_EQ(got.verdicts(k).score(), want->messages[k].score);
      EXPECT_EQ(got.verdicts(k).trusted(), want->messages[k].trusted);
      EXPECT_EQ(got.verdicts(k).withheld(), want->messages[k].withheld);
      ASSERT_EQ(got.verdicts(k).values_size(), want->messages[k].output.size());
      if (got.verdicts(k).values_size() > 0) {
        EXPECT_EQ(got.verdicts(k).values(0), want->messages[k].output(0));
      }
    }
  }
}

TEST_F(TrustServiceTest, OneStreamPerEpisodeForTheWholeSwarm) {
  for (int a = 0; a < 3; ++a) {
    tif::v1::Detector d;
    ASSERT_TRUE(Fit("drone_" + std::to_string(a), a, SwarmSpec(), &d).ok());
  }
  auto spec = *SpecFromProto(SwarmSpec());
  std::vector<std::unique_ptr<AgentFilter>> direct;
  for (int a = 0; a < 3; ++a) {
    direct.push_back(std::make_unique<AgentFilter>(*FilterModel::Fit(Data().baseline[a], spec)));
  }
  grpc::ClientContext ctx;
  auto stream = stub_->StreamFilter(&ctx);
  const int steps = static_cast<int>(Data().test[0][1].size());
  for (int t = 0; t < steps; ++t) {
    tif::v1::StreamFilterRequest r;
    r.set_swarm("alpha");
    r.set_reset(t == 0);
    for (int a = 0; a < 3; ++a) {
      auto* af = r.add_frames();
      af->set_agent("drone_" + std::to_string(a));
      *af->mutable_frame() = ToProto(Data().test[a][1][t]);
    }
    ASSERT_TRUE(stream->Write(r));
    tif::v1::StreamFilterResponse resp;
    ASSERT_TRUE(stream->Read(&resp));
    ASSERT_EQ(resp.results_size(), 3);
    for (int a = 0; a < 3; ++a) {
      auto want = direct[a]->Filter(Data().test[a][1][t]);
      for (int k = 0; k < 2; ++k) {
        EXPECT_EQ(resp.results(a).verdicts(k).score(), want->messages[k].score);
      }
    }
  }
  stream->WritesDone();
  EXPECT_TRUE(stream->Finish().ok());
}

// The google.rpc details of a failed call (grpc-status-details-bin), decoded.
google::rpc::Status DetailsOf(const grpc::Status& status) {
  google::rpc::Status details;
  EXPECT_TRUE(details.ParseFromString(status.error_details())) << status.error_message();
  return details;
}

std::vector<std::string> ViolatedFields(const grpc::Status& status) {
  std::vector<std::string> fields;
  const google::rpc::Status details = DetailsOf(status);
  for (const auto& any : details.details()) {
    google::rpc::BadRequest bad;
    if (any.UnpackTo(&bad)) {
      for (const auto& v : bad.field_violations()) fields.push_back(v.field());
    }
  }
  return fields;
}

TEST_F(TrustServiceTest, ErrorsCarryGoogleRpcDetails) {
  // NOT_FOUND names the resource.
  grpc::ClientContext ctx;
  tif::v1::GetDetectorRequest get;
  get.set_name("swarms/alpha/agents/nobody");
  tif::v1::Detector d;
  const grpc::Status missing = stub_->GetDetector(&ctx, get, &d);
  ASSERT_EQ(missing.error_code(), grpc::StatusCode::NOT_FOUND);
  google::rpc::ResourceInfo info;
  const google::rpc::Status missing_details = DetailsOf(missing);
  ASSERT_EQ(missing_details.details_size(), 1);
  ASSERT_TRUE(missing_details.details(0).UnpackTo(&info));
  EXPECT_EQ(info.resource_name(), "swarms/alpha/agents/nobody");
  EXPECT_EQ(info.resource_type(), "tif.v1.Detector");
  // INVALID_ARGUMENT names the field.
  tif::v1::DetectorSpec spec = client::SwarmDetectorSpec();
  spec.set_kind("nope");
  const grpc::Status bad_kind = Fit("d0", 0, spec, &d, 2);
  ASSERT_EQ(bad_kind.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_THAT(ViolatedFields(bad_kind), ::testing::ElementsAre("spec.kind"));
  grpc::ClientContext ctx2;
  get.set_name("swarms/alpha/drone_0");
  EXPECT_THAT(ViolatedFields(stub_->GetDetector(&ctx2, get, &d)), ::testing::ElementsAre("name"));
  // A server limit says which (QuotaFailure), not when to retry.
  for (int a = 0; a < 5; ++a) ASSERT_TRUE(Fit("d" + std::to_string(a), a % 3, SwarmSpec(), &d, 2).ok());
  const grpc::Status full = Fit("d5", 0, SwarmSpec(), &d, 2);
  ASSERT_EQ(full.error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED);
  google::rpc::QuotaFailure quota;
  const google::rpc::Status full_details = DetailsOf(full);
  ASSERT_EQ(full_details.details_size(), 1);
  ASSERT_TRUE(full_details.details(0).UnpackTo(&quota));
  EXPECT_EQ(quota.violations(0).subject(), "max_agents");
}

TEST_F(TrustServiceTest, DetectorsAreNamedResources) {
  tif::v1::Detector fitted;
  ASSERT_TRUE(Fit("drone_0", 0, SwarmSpec(), &fitted, 6).ok());
  EXPECT_EQ(fitted.name(), "swarms/alpha/agents/drone_0");
  // Every field is meaningful: the episodes sent are counted (no calibration frames here).
  EXPECT_EQ(fitted.baseline_episodes(), 6);
  EXPECT_EQ(fitted.calibration_episodes(), 0);
  EXPECT_GT(fitted.baseline_vectors(), 0);
  EXPECT_GT(fitted.calibration_vectors(), 0);
  // By name and by swarm and agent: the same detector; naming it both ways, they must agree.
  tif::v1::Detector by_name, by_ids;
  {
    grpc::ClientContext ctx;
    tif::v1::GetDetectorRequest r;
    r.set_name("swarms/alpha/agents/drone_0");
    ASSERT_TRUE(stub_->GetDetector(&ctx, r, &by_name).ok());
  }
  {
    grpc::ClientContext ctx;
    tif::v1::GetDetectorRequest r;
    r.set_swarm("alpha");
    r.set_agent("drone_0");
    ASSERT_TRUE(stub_->GetDetector(&ctx, r, &by_ids).ok());
  }
  EXPECT_EQ(by_name.SerializeAsString(), by_ids.SerializeAsString());
  grpc::ClientContext ctx;
  tif::v1::GetDetectorRequest both;
  both.set_name("swarms/alpha/agents/drone_0");
  both.set_agent("drone_1");
  tif::v1::Detector d;
  EXPECT_EQ(stub_->GetDetector(&ctx, both, &d).error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  grpc::ClientContext del_ctx;
  tif::v1::DeleteDetectorRequest del;
  del.set_name("swarms/alpha/agents/drone_0");
  tif::v1::DeleteDetectorResponse deleted;
  ASSERT_TRUE(stub_->DeleteDetector(&del_ctx, del, &deleted).ok());
  EXPECT_EQ(core_->num_agents(), 0);
}

TEST_F(TrustServiceTest, ListDetectorsPagesInNameOrder) {
  tif::v1::Detector d;
  for (const char* agent : {"c", "a", "e", "b", "d"}) ASSERT_TRUE(Fit(agent, 0, SwarmSpec(), &d, 2).ok());
  std::vector<std::string> seen;
  std::vector<int> sizes;
  std::string token;
  do {
    grpc::ClientContext ctx;
    tif::v1::ListDetectorsRequest r;
    r.set_parent("swarms/alpha");
    r.set_page_size(2);
    r.set_page_token(token);
    tif::v1::ListDetectorsResponse page;
    ASSERT_TRUE(stub_->ListDetectors(&ctx, r, &page).ok());
    sizes.push_back(page.detectors_size());
    for (const auto& det : page.detectors()) seen.push_back(det.agent());
    token = page.next_page_token();
    // A detector deleted between pages, before the cursor, does not shift what comes next.
    if (sizes.size() == 1) {
      grpc::ClientContext del_ctx;
      tif::v1::DeleteDetectorRequest del;
      del.set_name("swarms/alpha/agents/a");
      tif::v1::DeleteDetectorResponse out;
      ASSERT_TRUE(stub_->DeleteDetector(&del_ctx, del, &out).ok());
    }
  } while (!token.empty());
  EXPECT_THAT(sizes, ::testing::ElementsAre(2, 2, 1));
  EXPECT_THAT(seen, ::testing::ElementsAre("a", "b", "c", "d", "e"));
  // The default page takes everything up to 1000; a token is for its own parent only.
  grpc::ClientContext ctx;
  tif::v1::ListDetectorsRequest all;
  all.set_swarm("alpha");
  tif::v1::ListDetectorsResponse page;
  ASSERT_TRUE(stub_->ListDetectors(&ctx, all, &page).ok());
  EXPECT_EQ(page.detectors_size(), 4);
  EXPECT_TRUE(page.next_page_token().empty());
  for (const std::string& bad : {std::string("x"), std::string("MQphbHBoYQpiCmM")}) {
    grpc::ClientContext bad_ctx;
    tif::v1::ListDetectorsRequest r;
    r.set_parent("swarms/beta");
    r.set_page_token(bad);
    EXPECT_THAT(ViolatedFields(stub_->ListDetectors(&bad_ctx, r, &page)),
                ::testing::ElementsAre("page_token")) << bad;
  }
  grpc::ClientContext neg_ctx;
  tif::v1::ListDetectorsRequest negative;
  negative.set_page_size(-1);
  EXPECT_THAT(ViolatedFields(stub_->ListDetectors(&neg_ctx, negative, &page)),
              ::testing::ElementsAre("page_size"));
}

TEST_F(TrustServiceTest, BadInputGetsItsCodeAndChangesNothing) {
  tif::v1::Detector d;
  ASSERT_TRUE(Fit("drone_0", 0, SwarmSpec(), &d).ok());
  const Frame& f0 = Data().test[0][0][0];
  tif::v1::FilterResponse resp;
  ASSERT_TRUE(Filter("drone_0", f0, &resp).ok());
  const tif::v1::Frame control = ToProto(Data().test[0][0][1]);
  tif::v1::ScoreResponse before;
  ASSERT_TRUE(Score("drone_0", control, &before).ok());

  auto expect_code = [&](const grpc::Status& s, grpc::StatusCode code, const std::string& text) {
    EXPECT_EQ(s.error_code(), code) << s.error_message();
    EXPECT_THAT(s.error_message(), HasSubstr(text));
  };
  tif::v1::ScoreResponse out;
  expect_code(Score("nobody", control, &out), grpc::StatusCode::NOT_FOUND, "is unknown");
  expect_code(Score("../etc", control, &out), grpc::StatusCode::INVALID_ARGUMENT, "character");
  tif::v1::Frame wrong_size = control;
  wrong_size.mutable_messages(0)->add_values(1.0);
  expect_code(Score("drone_0", wrong_size, &out), grpc::StatusCode::INVALID_ARGUMENT,
              "has 5 values, schema expects 4");
  tif::v1::Frame nan = control;
  nan.mutable_messages(1)->set_values(2, std::nan(""));
  expect_code(Score("drone_0", nan, &out), grpc::StatusCode::INVALID_ARGUMENT, "finite");
  tif::v1::FilterResponse fr;
  expect_code(Filter("drone_0", f0, &fr), grpc::StatusCode::FAILED_PRECONDITION,
              "not after the last filtered step");

  tif::v1::DetectorSpec unknown = SwarmSpec();
  unknown.set_feature_configuration("everything");
  expect_code(Fit("drone_1", 1, unknown, &d), grpc::StatusCode::INVALID_ARGUMENT,
              "spec.feature_configuration");
  tif::v1::DetectorSpec bad_kind = SwarmSpec();
  bad_kind.set_kind("svm");
  expect_code(Fit("drone_1", 1, bad_kind, &d), grpc::StatusCode::INVALID_ARGUMENT, "spec.kind");
  expect_code(Fit("drone_1", 1, SwarmSpec(), &d, /*episodes=*/0), grpc::StatusCode::INVALID_ARGUMENT,
              "no baseline frames");
  {
    // 50,000 vectors is this server's limit: 13 episodes x 200 steps x 2 = 5,200 fit, so ask for a
    // tiny limit by refitting on a core with max_baseline_vectors below the upload instead.
    Limits tiny;
    tiny.max_baseline_vectors = 100;
    FitSession session(tiny);
    tif::v1::FitRequest h;
    h.mutable_header()->set_swarm("alpha");
    h.mutable_header()->set_agent("x");
    *h.mutable_header()->mutable_spec() = SwarmSpec();
    ASSERT_TRUE(session.Add(h).ok());
    absl::Status last;
    for (const Frame& f : Data().baseline[0][0]) {
      tif::v1::FitRequest r;
      *r.mutable_frame()->mutable_frame() = ToProto(f);
      last = session.Add(r);
      if (!last.ok()) break;
    }
    EXPECT_THAT(last, ::tif::testing::StatusIs(absl::StatusCode::kResourceExhausted));
  }
  // Nothing above changed drone_0's detector or state.
  tif::v1::ScoreResponse after;
  ASSERT_TRUE(Score("drone_0", control, &after).ok());
  EXPECT_EQ(after.SerializeAsString(), before.SerializeAsString());
  grpc::ClientContext ctx;
  tif::v1::ListDetectorsRequest list;
  tif::v1::ListDetectorsResponse listed;
  ASSERT_TRUE(stub_->ListDetectors(&ctx, list, &listed).ok());
  EXPECT_EQ(listed.detectors_size(), 1);
}

TEST_F(TrustServiceTest, DeletedAgentIsFailedPreconditionUntilRefitted) {
  tif::v1::Detector d;
  ASSERT_TRUE(Fit("drone_0", 0, SwarmSpec(), &d, 2).ok());
  grpc::ClientContext ctx;
  tif::v1::DeleteDetectorRequest del;
  del.set_swarm("alpha");
  del.set_agent("drone_0");
  tif::v1::DeleteDetectorResponse deleted;
  ASSERT_TRUE(stub_->DeleteDetector(&ctx, del, &deleted).ok());
  tif::v1::ScoreResponse out;
  const grpc::Status s = Score("drone_0", ToProto(Data().test[0][0][0]), &out);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::FAILED_PRECONDITION) << s.error_message();
  EXPECT_THAT(s.error_message(), HasSubstr("call Fit first"));
  ASSERT_TRUE(Fit("drone_0", 0, SwarmSpec(), &d, 2).ok());
  EXPECT_TRUE(Score("drone_0", ToProto(Data().test[0][0][0]), &out).ok());
}

TEST_F(TrustServiceTest, TooManyAgentsIsResourceExhausted) {
  tif::v1::Detector d;
  for (int a = 0; a < 5; ++a) ASSERT_TRUE(Fit(absl::StrCat("a", a), 0, SwarmSpec(), &d, 2).ok());
  const grpc::Status s = Fit("a5", 0, SwarmSpec(), &d, 2);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED) << s.error_message();
  // A refit of a hosted agent is still fine.
  EXPECT_TRUE(Fit("a0", 0, SwarmSpec(), &d, 2).ok());
}

TEST_F(TrustServiceTest, ConcurrentClientsOnTheSameAndDifferentAgents) {
  tif::v1::Detector d;
  ASSERT_TRUE(Fit("drone_0", 0, SwarmSpec(), &d).ok());
  ASSERT_TRUE(Fit("drone_1", 1, SwarmSpec(), &d).ok());
  std::atomic<int> errors{0};
  std::vector<std::thread> clients;
  for (int c = 0; c < 8; ++c) {
    clients.emplace_back([&, c] {
      const std::string agent = c % 2 == 0 ? "drone_0" : "drone_1";
      const int a = c % 2;
      for (int t = 0; t < 100; ++t) {
        tif::v1::ScoreResponse out;
        if (!Score(agent, ToProto(Data().test[a][0][t]), &out).ok()) ++errors;
      }
    });
  }
  // A refit of drone_0 while the readers run.
  clients.emplace_back([&] {
    tif::v1::Detector refit;
    if (!Fit("drone_0", 0, SwarmSpec(), &refit, 5).ok()) ++errors;
  });
  for (auto& t : clients) t.join();
  EXPECT_EQ(errors.load(), 0);
}

TEST(DetectorStoreTest, RestoreGivesBitIdenticalScoresAndSkipsCorruptFiles) {
  const std::string dir =
      (std::filesystem::temp_directory_path() / ("tif_store_test_" + std::to_string(getpid())))
          .string();
  std::filesystem::remove_all(dir);
  DetectorStore store(dir);
  auto spec = *SpecFromProto(SwarmSpec());
  auto model = *FilterModel::Fit(Data().baseline[0], spec);
  TrustCore core;
  auto d = core.Install("alpha", "drone_0", model, 0.5);
  ASSERT_TRUE(d.ok());
  TIF_ASSERT_OK(store.Save(*d, *model));
  auto d1 = core.Install("alpha", "drone_1", model, 0.5);
  TIF_ASSERT_OK(store.Save(*d1, *model));
  // Corrupt drone_1's file.
  const std::string path = store.PathFor("alpha", "drone_1");
  std::string bytes = *ReadFile(path);
  bytes[bytes.size() / 2] ^= 0x5A;
  TIF_ASSERT_OK(WriteFileAtomically(path, bytes));

  const RestoreReport report = store.LoadAll();
  ASSERT_EQ(report.detectors.size(), 1u);
  ASSERT_EQ(report.skipped.size(), 1u);
  EXPECT_THAT(report.skipped[0], HasSubstr("drone_1"));
  EXPECT_THAT(report.skipped[0], HasSubstr("DATA_LOSS"));
  AgentFilter original(model), restored(report.detectors[0].model);
  for (const Frame& f : Data().test[0][0]) {
    EXPECT_EQ(original.Filter(f)->messages[0].score, restored.Filter(f)->messages[0].score);
  }
  std::filesystem::remove_all(dir);
}

}  // namespace
}  // namespace tif::server

namespace tif::server {
namespace {

class RestTest : public TrustServiceTest {
 protected:
  void SetUp() override {
    TrustServiceTest::SetUp();
    RestOptions options;
    options.on_answer = [this](const std::string& route, int status, double seconds) {
      metrics_->HttpHandled(route, status, seconds);
    };
    rest_ = std::make_unique<RestServer>(core_service_.get(), options);
    auto port = rest_->Start("127.0.0.1", 0);
    ASSERT_TRUE(port.ok()) << port.status();
    rest_->set_serving(true);
    http_ = std::make_unique<httplib::Client>("127.0.0.1", *port);
  }
  void TearDown() override {
    rest_->Stop();
    TrustServiceTest::TearDown();
  }
  std::unique_ptr<RestServer> rest_;
  std::unique_ptr<httplib::Client> http_;
};

std::string Json(const google::protobuf::Message& m) {
  std::string out;
  (void)google::protobuf::util::MessageToJsonString(m, &out);
  return out;
}

TEST(RestFitTest, RestFitsRunOnTheFitPoolUnderItsQueueLimit) {
  tif::v1::FitBatch batch;
  *batch.mutable_spec() = SwarmSpec();
  for (int e = 0; e < 4; ++e) {
    for (const Frame& f : Data().baseline[0][e]) {
      auto* bf = batch.add_frames();
      bf->set_episode(e);
      *bf->mutable_frame() = ToProto(f);
    }
  }
  for (int queue : {0, 4}) {
    // A pool that queues nothing refuses every fit, whichever transport asks.
    TrustCore core;
    WorkPool pool(1, queue);
    ServiceCore service(&core, &pool);
    RestServer rest(&service);
    auto port = rest.Start("127.0.0.1", 0);
    ASSERT_TRUE(port.ok()) << port.status();
    rest.set_serving(true);
    httplib::Client http("127.0.0.1", *port);
    auto fit = http.Post("/v1/swarms/alpha/agents/drone_0:fit", Json(batch), "application/json");
    ASSERT_TRUE(fit);
    if (queue == 0) {
      EXPECT_EQ(fit->status, 429) << fit->body;
      EXPECT_THAT(fit->body, HasSubstr("queued"));
      EXPECT_EQ(core.num_agents(), 0);
    } else {
      EXPECT_EQ(fit->status, 200) << fit->body;
      EXPECT_EQ(core.num_agents(), 1);
    }
    rest.Stop();
  }
}

TEST_F(RestTest, SameAnswersAsGrpc) {
  // Fit over REST, score over both.
  tif::v1::FitBatch batch;
  *batch.mutable_spec() = SwarmSpec();
  for (int e = 0; e < 10; ++e) {
    for (const Frame& f : Data().baseline[0][e]) {
      auto* bf = batch.add_frames();
      bf->set_episode(e);
      *bf->mutable_frame() = ToProto(f);
    }
  }
  auto fit = http_->Post("/v1/swarms/alpha/agents/drone_0:fit", Json(batch), "application/json");
  ASSERT_TRUE(fit);
  ASSERT_EQ(fit->status, 200) << fit->body;
  tif::v1::Detector via_rest;
  ASSERT_TRUE(google::protobuf::util::JsonStringToMessage(fit->body, &via_rest).ok());
  EXPECT_EQ(via_rest.feature_dimension(), 14);

  tif::v1::ScoreRequest score;
  *score.mutable_frame() = ToProto(Data().test[0][0][3]);
  auto rest_score = http_->Post("/v1/swarms/alpha/agents/drone_0:score", Json(score),
                                "application/json");
  ASSERT_TRUE(rest_score);
  ASSERT_EQ(rest_score->status, 200) << rest_score->body;
  tif::v1::ScoreResponse from_rest, from_grpc;
  ASSERT_TRUE(google::protobuf::util::JsonStringToMessage(rest_score->body, &from_rest).ok());
  ASSERT_TRUE(Score("drone_0", score.frame(), &from_grpc).ok());
  EXPECT_EQ(from_rest.SerializeAsString(), from_grpc.SerializeAsString());

  auto get = http_->Get("/v1/swarms/alpha/agents/drone_0");
  ASSERT_TRUE(get);
  EXPECT_EQ(get->status, 200);
  auto list = http_->Get("/v1/detectors");
  ASSERT_TRUE(list);
  EXPECT_THAT(list->body, HasSubstr("swarms/alpha/agents/drone_0"));
  auto health = http_->Get("/healthz");
  ASSERT_TRUE(health);
  EXPECT_EQ(health->status, 200);
}

// Scrape the real exposition over HTTP and check it with promtool (from Debian's prometheus).
TEST_F(RestTest, MetricsAreExposedAndPassPromtool) {
  prometheus::Exposer exposer("127.0.0.1:0");
  exposer.RegisterCollectable(registry_);
  tif::v1::Detector d;
  ASSERT_TRUE(Fit("drone_0", 0, SwarmSpec(), &d).ok());
  for (int t = 0; t < 20; ++t) {
    tif::v1::FilterResponse out;
    ASSERT_TRUE(Filter("drone_0", Data().test[0][0][t], &out).ok());
  }
  tif::v1::ScoreResponse out;
  EXPECT_FALSE(Score("nobody", ToProto(Data().test[0][0][0]), &out).ok());
  // REST traffic is counted by route template and status.
  ASSERT_TRUE(http_->Get("/healthz"));
  ASSERT_TRUE(http_->Get("/v1/swarms/alpha/agents/nobody"));
  ASSERT_TRUE(http_->Get("/v2/nothing"));
  httplib::Client scrape("127.0.0.1", exposer.GetListeningPorts().front());
  auto res = scrape.Get("/metrics");
  ASSERT_TRUE(res);
  ASSERT_EQ(res->status, 200);
  const std::string& text = res->body;
  EXPECT_THAT(text, HasSubstr("grpc_server_started_total{grpc_method=\"Filter\""));
  EXPECT_THAT(text, HasSubstr("grpc_code=\"NotFound\""));
  EXPECT_THAT(text, HasSubstr("grpc_server_handling_seconds_bucket"));
  EXPECT_THAT(text, HasSubstr("tif_messages_scored_total{decision=\"trusted\",swarm=\"alpha\"}"));
  EXPECT_THAT(text, HasSubstr("tif_fitted_detectors 1"));
  EXPECT_THAT(text, HasSubstr("tif_fit_duration_seconds_count 1"));
  EXPECT_THAT(text, HasSubstr("tif_build_info"));
  EXPECT_THAT(text, HasSubstr(R"(tif_http_requests_total{code="200",route="GET /healthz"} 1)"));
  EXPECT_THAT(text, HasSubstr(
      R"(tif_http_requests_total{code="404",route="GET /v1/swarms/{swarm}/agents/{agent}"} 1)"));
  EXPECT_THAT(text, HasSubstr(R"(tif_http_requests_total{code="404",route="unmatched"} 1)"));
  EXPECT_THAT(text, HasSubstr("tif_http_request_duration_seconds_bucket"));
  const std::string path = ::testing::TempDir() + "/tif_metrics.txt";
  ASSERT_TRUE(WriteFileAtomically(path, text).ok());
  const std::string command = "/usr/bin/promtool check metrics < " + path + " 2>&1";
  FILE* p = popen(command.c_str(), "r");
  ASSERT_NE(p, nullptr);
  std::string output;
  char buffer[4096];
  while (size_t n = fread(buffer, 1, sizeof(buffer), p)) output.append(buffer, n);
  EXPECT_EQ(pclose(p), 0) << output;
}

TEST_F(RestTest, ErrorsCarryTheSameDetailsAsGrpcAndListsPage) {
  tif::v1::Detector d;
  for (const char* agent : {"a", "b", "c"}) ASSERT_TRUE(Fit(agent, 0, SwarmSpec(), &d, 2).ok());
  auto missing = http_->Get("/v1/swarms/alpha/agents/nobody");
  ASSERT_TRUE(missing);
  EXPECT_EQ(missing->status, 404);
  google::protobuf::Struct body;
  ASSERT_TRUE(google::protobuf::util::JsonStringToMessage(missing->body, &body).ok());
  EXPECT_EQ(body.fields().at("code").string_value(), "NOT_FOUND");
  const auto& details = body.fields().at("details").list_value();
  ASSERT_EQ(details.values_size(), 1);
  const auto& info = details.values(0).struct_value().fields();
  EXPECT_EQ(info.at("@type").string_value(), "type.googleapis.com/google.rpc.ResourceInfo");
  EXPECT_EQ(info.at("resourceName").string_value(), "swarms/alpha/agents/nobody");
  auto bad = http_->Get("/v1/swarms/alpha/agents?pageSize=two");
  ASSERT_TRUE(bad);
  EXPECT_EQ(bad->status, 400);
  EXPECT_THAT(bad->body, HasSubstr(R"("field":"page_size")"));
  auto first = http_->Get("/v1/swarms/alpha/agents?pageSize=2");
  ASSERT_TRUE(first);
  ASSERT_EQ(first->status, 200) << first->body;
  tif::v1::ListDetectorsResponse page;
  ASSERT_TRUE(google::protobuf::util::JsonStringToMessage(first->body, &page).ok());
  EXPECT_EQ(page.detectors_size(), 2);
  ASSERT_FALSE(page.next_page_token().empty());
  auto second = http_->Get("/v1/swarms/alpha/agents?pageSize=2&pageToken=" + page.next_page_token());
  ASSERT_TRUE(second);
  ASSERT_TRUE(google::protobuf::util::JsonStringToMessage(second->body, &page).ok());
  ASSERT_EQ(page.detectors_size(), 1);
  EXPECT_EQ(page.detectors(0).agent(), "c");
  EXPECT_TRUE(page.next_page_token().empty());
}

TEST_F(RestTest, BadRequestsGetMappedStatuses) {
  auto malformed = http_->Post("/v1/swarms/alpha/agents/drone_0:score", "{not json",
                               "application/json");
  ASSERT_TRUE(malformed);
  EXPECT_EQ(malformed->status, 400);
  EXPECT_THAT(malformed->body, HasSubstr("INVALID_ARGUMENT"));
  auto unknown_field = http_->Post("/v1/swarms/alpha/agents/drone_0:score",
                                   R"({"frame": {"step": 1}, "bogus": 3})", "application/json");
  ASSERT_TRUE(unknown_field);
  EXPECT_EQ(unknown_field->status, 400);
  EXPECT_THAT(unknown_field->body, HasSubstr("bogus"));
  auto wrong_type = http_->Post("/v1/swarms/alpha/agents/drone_0:score",
                                R"({"frame": {"step": "soon"}})", "application/json");
  ASSERT_TRUE(wrong_type);
  EXPECT_EQ(wrong_type->status, 400);
  auto missing = http_->Post("/v1/swarms/alpha/agents/nobody:score", R"({"frame": {"step": 1}})",
                             "application/json");
  ASSERT_TRUE(missing);
  EXPECT_EQ(missing->status, 404);
  auto mismatch = http_->Post("/v1/swarms/alpha/agents/drone_0:score",
                              R"({"swarm": "beta", "frame": {"step": 1}})", "application/json");
  ASSERT_TRUE(mismatch);
  EXPECT_EQ(mismatch->status, 400);
  auto no_route = http_->Get("/v2/nothing");
  ASSERT_TRUE(no_route);
  EXPECT_EQ(no_route->status, 404);
}

}  // namespace
}  // namespace tif::server

namespace tif::server {
namespace {

TEST(AuthPolicyTest, CodesForMissingInvalidAndForeignTokens) {
  auto policy = AuthPolicy::Parse(
      "# swarm token\nalpha alpha-token-0123456789\nbeta beta-token-0123456789\n"
      "* operator-token-0123456789\n");
  ASSERT_TRUE(policy.ok()) << policy.status();
  using ::tif::testing::StatusIs;
  EXPECT_TRUE(policy->Authorize("alpha", "Bearer alpha-token-0123456789").ok());
  EXPECT_TRUE(policy->Authorize("alpha", "Bearer operator-token-0123456789").ok());
  EXPECT_TRUE(policy->Authorize("", "Bearer operator-token-0123456789").ok());
  EXPECT_THAT(policy->Authorize("alpha", ""), StatusIs(absl::StatusCode::kUnauthenticated));
  // The scheme is case-insensitive (RFC 7235); the token is not.
  EXPECT_TRUE(policy->Authorize("alpha", "BEARER alpha-token-0123456789").ok());
  EXPECT_TRUE(policy->Authorize("alpha", "bEaReR  alpha-token-0123456789").ok());
  EXPECT_THAT(policy->Authorize("alpha", "Bearer ALPHA-TOKEN-0123456789"),
              StatusIs(absl::StatusCode::kUnauthenticated));
  EXPECT_THAT(policy->Authorize("alpha", "Bearer"), StatusIs(absl::StatusCode::kUnauthenticated));
  EXPECT_THAT(policy->Authorize("alpha", "Bearers alpha-token-0123456789"),
              StatusIs(absl::StatusCode::kUnauthenticated));
  EXPECT_THAT(policy->Authorize("alpha", "Basic abc"), StatusIs(absl::StatusCode::kUnauthenticated));
  EXPECT_THAT(policy->Authorize("alpha", "Bearer nope-nope-nope-nope"),
              StatusIs(absl::StatusCode::kUnauthenticated));
  EXPECT_THAT(policy->Authorize("alpha", "Bearer beta-token-0123456789"),
              StatusIs(absl::StatusCode::kPermissionDenied));
  EXPECT_THAT(policy->Authorize("", "Bearer beta-token-0123456789"),
              StatusIs(absl::StatusCode::kPermissionDenied));
  // The token never appears in an error message.
  EXPECT_THAT(std::string(policy->Authorize("alpha", "Bearer beta-token-0123456789").message()),
              ::testing::Not(HasSubstr("beta-token")));
  EXPECT_THAT(AuthPolicy::Parse("alpha short"), StatusIs(absl::StatusCode::kInvalidArgument));
  EXPECT_THAT(AuthPolicy::Parse("../x long-enough-token-123"),
              StatusIs(absl::StatusCode::kInvalidArgument));
  EXPECT_THAT(AuthPolicy::Parse("# nothing\n"), StatusIs(absl::StatusCode::kInvalidArgument));
  EXPECT_TRUE(ConstantTimeEquals("abc", "abc"));
  EXPECT_FALSE(ConstantTimeEquals("abc", "abd"));
  EXPECT_FALSE(ConstantTimeEquals("abc", "abcd"));
}

class AuthTest : public RestTest {
 protected:
  void SetUp() override {
    policy_ = std::make_unique<AuthPolicy>(
        *AuthPolicy::Parse("alpha alpha-token-0123456789\nbeta beta-token-0123456789\n"));
    auth_.policy = policy_.get();
    auth_.on_failure = [this](const absl::Status& s) { metrics_->AuthFailed(s); };
    RestTest::SetUp();
  }
  std::unique_ptr<AuthPolicy> policy_;
};

TEST_F(AuthTest, NoReadOrWriteOnASwarmWithoutItsToken) {
  tif::v1::Detector d;
  token_ = "";
  EXPECT_EQ(Fit("drone_0", 0, SwarmSpec(), &d, 2).error_code(), grpc::StatusCode::UNAUTHENTICATED);
  token_ = "beta-token-0123456789";
  EXPECT_EQ(Fit("drone_0", 0, SwarmSpec(), &d, 2).error_code(),
            grpc::StatusCode::PERMISSION_DENIED);
  EXPECT_EQ(core_->num_agents(), 0);  // nothing was fitted
  token_ = "alpha-token-0123456789";
  ASSERT_TRUE(Fit("drone_0", 0, SwarmSpec(), &d, 2).ok());
  tif::v1::ScoreResponse out;
  EXPECT_TRUE(Score("drone_0", ToProto(Data().test[0][0][0]), &out).ok());
  token_ = "wrong-token-0123456789";
  EXPECT_EQ(Score("drone_0", ToProto(Data().test[0][0][0]), &out).error_code(),
            grpc::StatusCode::UNAUTHENTICATED);
  // REST: the same policy.
  auto no_token = http_->Post("/v1/swarms/alpha/agents/drone_0:score", R"({"frame": {"step": 1}})",
                              "application/json");
  ASSERT_TRUE(no_token);
  EXPECT_EQ(no_token->status, 401);
  httplib::Headers foreign = {{"Authorization", "Bearer beta-token-0123456789"}};
  auto denied = http_->Get("/v1/swarms/alpha/agents/drone_0", foreign);
  ASSERT_TRUE(denied);
  EXPECT_EQ(denied->status, 403);
  httplib::Headers own = {{"Authorization", "Bearer alpha-token-0123456789"}};
  auto allowed = http_->Get("/v1/swarms/alpha/agents/drone_0", own);
  ASSERT_TRUE(allowed);
  EXPECT_EQ(allowed->status, 200);
  // Unauthorised attempts are counted.
  prometheus::Exposer exposer("127.0.0.1:0");
  exposer.RegisterCollectable(registry_);
  httplib::Client scrape("127.0.0.1", exposer.GetListeningPorts().front());
  auto metrics = scrape.Get("/metrics");
  ASSERT_TRUE(metrics);
  EXPECT_THAT(metrics->body, HasSubstr("tif_auth_failures_total{code=\"UNAUTHENTICATED\"} 3"));
  EXPECT_THAT(metrics->body, HasSubstr("tif_auth_failures_total{code=\"PERMISSION_DENIED\"} 2"));
  EXPECT_THAT(metrics->body, ::testing::Not(HasSubstr("alpha-token")));
}

}  // namespace
}  // namespace tif::server
