// REST JSON parsing and routing: each input is one HTTP request (a method byte, a path, a body)
// sent to the real REST adapter on loopback in this process, so routing, path parameters,
// strict JSON parsing and the core's validation all run on fuzzed text. The server must answer
// every request (no crash, no hang) with a status it documents.
#include <cstddef>
#include <cstdint>

#include "google/protobuf/stubs/logging.h"
#include <cstdlib>
#include <string>

#include "fuzz/fuzz_common.h"
#include "google/protobuf/struct.pb.h"
#include "google/protobuf/util/json_util.h"
#include "server/service_core.h"
#include "server/rest_service.h"
#include "server/trust_core.h"
#include "server/work_pool.h"
// Last: httplib.h pulls in <resolv.h>, whose _res macro breaks Eigen headers included after it.
#include "httplib.h"

namespace {

struct Service {
  tif::server::TrustCore core;
  tif::server::WorkPool pool{1, 4};
  tif::server::ServiceCore service{&core, &pool};
  tif::server::RestServer rest{&service, [] {
                                 tif::server::RestOptions o;
                                 o.max_body_bytes = 1 << 16;
                                 return o;
                               }()};
  std::unique_ptr<httplib::Client> client;
};

Service& GetService() {
  static Service* s = [] {
    auto* service = new Service;
    auto model = tif::FilterModel::Fit(tif::fuzz::StraightFlights(6, 40), tif::fuzz::SmallSpec());
    if (!model.ok() || !service->core.Install("s", "a", *model, 0).ok()) abort();
    auto port = service->rest.Start("127.0.0.1", 0);
    if (!port.ok()) abort();
    service->rest.set_serving(true);
    service->client = std::make_unique<httplib::Client>("127.0.0.1", *port);
    service->client->set_keep_alive(true);
    service->client->set_tcp_nodelay(true);
    return service;
  }();
  return *s;
}

bool Documented(int status) {
  switch (status) {
    case 200: case 400: case 401: case 403: case 404: case 405: case 409: case 413: case 414:
    case 415: case 417: case 429: case 431: case 499: case 500: case 501: case 503: case 504:
    case 505:
      return true;
    default:
      return false;
  }
}

}  // namespace

// Protobuf logs every string field with invalid UTF-8 it refuses; at fuzzing rates that is most
// of the time spent. The refusal itself is what is tested.
extern "C" int LLVMFuzzerInitialize(int*, char***) {
  google::protobuf::SetLogHandler(nullptr);
  return 0;
}

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  if (size < 1) return 0;
  Service& s = GetService();
  const std::string text(reinterpret_cast<const char*>(data + 1), size - 1);
  const size_t newline = text.find('\n');
  std::string path = "/v1/" + text.substr(0, newline);
  const std::string body = newline == std::string::npos ? "" : text.substr(newline + 1);
  // A request line cannot carry these; the client would refuse to send them.
  for (char& c : path) {
    if (c == ' ' || c == '\r' || c == '\n' || c == '\0' || c == '#' || c == '?') c = '_';
  }
  auto send = [&]() -> httplib::Result {
    switch (data[0] % 4) {
      case 0: return s.client->Post(path, body, "application/json");
      case 1: return s.client->Get(path);
      case 2: return s.client->Delete(path);
      default: return s.client->Put(path, body, "application/json");
    }
  };
  const httplib::Result res = send();
  if (!res) return 0;  // e.g. the server closed a connection on a malformed request: no crash
  if (!Documented(res->status)) abort();
  // Every answer of the adapter is JSON (errors too, whatever bytes the request quoted). httplib
  // answers some transport errors (414, 431, ...) itself, in plain text.
  const bool from_adapter = res->get_header_value("Content-Type") == "application/json";
  google::protobuf::Value parsed;
  if (from_adapter && !google::protobuf::util::JsonStringToMessage(res->body, &parsed).ok()) abort();
  return 0;
}
