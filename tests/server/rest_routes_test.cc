// One source for the REST routes: the server serves exactly the routes the proto's
// google.api.http options declare (plus the two REST-only ones), each with a handler, and the
// check finds a route without a handler or a handler without a route.
#include "server/rest_routes.h"

#include <set>
#include <string>
#include <vector>

#include "gmock/gmock.h"
#include "google/api/annotations.pb.h"
#include "google/protobuf/descriptor.h"
#include "google/protobuf/descriptor.pb.h"
#include "gtest/gtest.h"
#include "server/rest_service.h"
#include "server/service_core.h"
#include "server/trust_core.h"
#include "server/work_pool.h"
#include "tif/v1/trust_service.pb.h"

namespace tif::server {
namespace {

using ::testing::ElementsAre;
using ::testing::HasSubstr;
using ::testing::UnorderedElementsAre;

std::vector<std::string> Names(const std::vector<RestRoute>& routes) {
  std::vector<std::string> names;
  for (const RestRoute& r : routes) names.push_back(r.name);
  return names;
}

// The handlers a real server has.
// The trust service (its messages from the real file) in a test file of its own, `name`.
google::protobuf::FileDescriptorProto ServiceInAFileOfItsOwn(const std::string& name) {
  google::protobuf::FileDescriptorProto file;
  tif::v1::ScoreRequest::descriptor()->file()->CopyTo(&file);
  file.set_name(name);
  file.set_package("tif.vtest");
  file.clear_message_type();
  file.clear_enum_type();
  file.add_dependency(tif::v1::ScoreRequest::descriptor()->file()->name());
  return file;
}

// Adds a Score-shaped method `rpc` posted at `path` to the file's service.
void AddPostMethod(google::protobuf::FileDescriptorProto& file, const std::string& rpc,
                   const std::string& path, bool client_streaming = false) {
  auto* method = file.mutable_service(0)->add_method();
  method->set_name(rpc);
  method->set_input_type(".tif.v1.ScoreRequest");
  method->set_output_type(".tif.v1.ScoreResponse");
  method->set_client_streaming(client_streaming);
  method->mutable_options()->MutableExtension(google::api::http)->set_post(path);
}

std::set<std::string> Handled() {
  TrustCore core;
  WorkPool pool(1, 1);
  ServiceCore service(&core, &pool);
  RestServer rest(&service);
  EXPECT_THAT(rest.route_problems(), ::testing::IsEmpty());
  return rest.handled();
}

TEST(RestRoutesTest, TheServedRoutesAreTheProtosWithTheirMetricsNames) {
  auto routes = TrustServiceRoutes();
  ASSERT_TRUE(routes.ok()) << routes.status();
  EXPECT_THAT(
      Names(*routes),
      UnorderedElementsAre("POST /v1/swarms/{swarm}/agents/{agent}:score",
                           "POST /v1/swarms/{swarm}/agents/{agent}:filter",
                           "POST /v1/swarms/{swarm}:streamStep",
                           "GET /v1/swarms/{swarm}/agents/{agent}", "GET /v1/swarms/{swarm}/agents",
                           "GET /v1/detectors", "DELETE /v1/swarms/{swarm}/agents/{agent}",
                           "POST /v1/swarms/{swarm}/agents/{agent}:reset",
                           "POST /v1/swarms/{swarm}/agents/{agent}:fit", "GET /healthz"));
}

TEST(RestRoutesTest, EveryProtoRouteHasAHandlerAndEveryHandlerARoute) {
  auto routes = TrustServiceRoutes();
  ASSERT_TRUE(routes.ok()) << routes.status();
  EXPECT_THAT(RouteMismatches(*routes, Handled()), ::testing::IsEmpty());
}

TEST(RestRoutesTest, AMismatchEitherWayIsNamed) {
  auto routes = *TrustServiceRoutes();
  routes.push_back(*RouteOf("Frobnicate", "POST", "/v1/swarms/{swarm}:frobnicate"));
  std::erase_if(routes, [](const RestRoute& r) { return r.rpc == "GetDetector"; });
  EXPECT_THAT(RouteMismatches(routes, Handled()),
              ElementsAre("the route POST /v1/swarms/{swarm}:frobnicate (Frobnicate) has no "
                          "handler",
                          "the handler of GetDetector has no route"));
}

// A method added to the proto with an http option is a route at once, and one without a
// handler: the check reads the proto, not a list kept beside it.
TEST(RestRoutesTest, AMethodAddedToTheProtoIsARouteThatNeedsAHandler) {
  google::protobuf::FileDescriptorProto file =
      ServiceInAFileOfItsOwn("tif/vtest/trust_service.proto");
  AddPostMethod(file, "Frobnicate", "/v1/{name=swarms/*/agents/*}:frobnicate");
  google::protobuf::DescriptorPool pool(google::protobuf::DescriptorPool::generated_pool());
  const google::protobuf::FileDescriptor* built = pool.BuildFile(file);
  ASSERT_NE(built, nullptr);
  auto routes = RoutesOf(*built->service(0));
  ASSERT_TRUE(routes.ok()) << routes.status();
  EXPECT_THAT(Names(*routes),
              ::testing::Contains("POST /v1/swarms/{swarm}/agents/{agent}:frobnicate"));
  for (RestRoute& r : RestOnlyRoutes()) routes->push_back(r);
  EXPECT_THAT(RouteMismatches(*routes, Handled()),
              ElementsAre("the route POST /v1/swarms/{swarm}/agents/{agent}:frobnicate "
                          "(Frobnicate) has no handler"));
}

// The body limit is the route's: a client-streaming method's REST form takes the stream's worth
// in one body, every other route one frame's.
TEST(RestRoutesTest, TheRoutesOfClientStreamsTakeAStreamsBody) {
  auto routes = TrustServiceRoutes();
  ASSERT_TRUE(routes.ok()) << routes.status();
  std::vector<std::string> streams;
  for (const RestRoute& r : *routes) {
    if (r.body == RestBody::kStream) streams.push_back(r.name);
  }
  EXPECT_THAT(streams, UnorderedElementsAre("POST /v1/swarms/{swarm}:streamStep",
                                            "POST /v1/swarms/{swarm}/agents/{agent}:fit"));
}

// From the method's descriptor, not its name or path: a client-streaming method added to the
// proto gets a stream's body at once.
TEST(RestRoutesTest, ABodyClassIsReadFromTheMethodsStreaming) {
  google::protobuf::FileDescriptorProto file = ServiceInAFileOfItsOwn("tif/vtest/streaming.proto");
  file.mutable_service(0)->clear_method();
  AddPostMethod(file, "Ask", "/v1/swarms/{swarm}:ask");
  AddPostMethod(file, "Upload", "/v1/swarms/{swarm}:upload", /*client_streaming=*/true);
  google::protobuf::DescriptorPool pool(google::protobuf::DescriptorPool::generated_pool());
  const google::protobuf::FileDescriptor* built = pool.BuildFile(file);
  ASSERT_NE(built, nullptr);
  auto routes = RoutesOf(*built->service(0));
  ASSERT_TRUE(routes.ok()) << routes.status();
  ASSERT_EQ(routes->size(), 2u);
  EXPECT_EQ((*routes)[0].body, RestBody::kOneFrame);
  EXPECT_EQ((*routes)[1].body, RestBody::kStream);
}

TEST(RestRoutesTest, TemplatesBecomeAnchoredPatternsWithOneGroupPerId) {
  auto route = RouteOf("GetDetector", "GET", "/v1/{name=swarms/*/agents/*}");
  ASSERT_TRUE(route.ok()) << route.status();
  EXPECT_EQ(route->name, "GET /v1/swarms/{swarm}/agents/{agent}");
  EXPECT_EQ(route->pattern, "/v1/swarms/([^/:]+)/agents/([^/:]+)");
  auto verb = RouteOf("StreamFilter", "POST", "/v1/swarms/{swarm}:streamStep");
  ASSERT_TRUE(verb.ok());
  EXPECT_EQ(verb->pattern, "/v1/swarms/([^/:]+):streamStep");
  for (const std::string bad :
       {"/v1/{name=swarms/**}", "/v1/{name", "v1/x", "/v1/*/x", "/v1/{a={b}}"}) {
    auto refused = RouteOf("X", "GET", bad);
    EXPECT_FALSE(refused.ok()) << bad;
    EXPECT_THAT(refused.status().message(), HasSubstr(bad.substr(0, 4))) << bad;
  }
}

}  // namespace
}  // namespace tif::server
