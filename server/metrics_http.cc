#include "server/metrics_http.h"

#include <string>
#include <utility>

#include "absl/status/status.h"
#include "absl/strings/str_cat.h"
#include "prometheus/text_serializer.h"
#include "server/http_error.h"

namespace tif::server {
namespace {

// Enough of a path to recognise it in an error, not enough to echo a hostile one back.
constexpr size_t kEchoedPathChars = 200;

}  // namespace

std::unique_ptr<HttpServer> MetricsHttpServer(std::shared_ptr<prometheus::Registry> registry,
                                              HttpServerOptions options) {
  return std::make_unique<HttpServer>(
      std::move(options),
      [registry = std::move(registry)](const HttpRequest& req, HttpResponder respond) {
        if (req.method != "GET" || req.path != "/metrics") {
          return respond(ErrorResponse(absl::NotFoundError(
              absl::StrCat("no route for ", req.method, " ", req.path.substr(0, kEchoedPathChars),
                           ": this port serves GET /metrics only"))));
        }
        HttpResponse res;
        res.content_type = "text/plain; version=0.0.4";
        res.body = prometheus::TextSerializer().Serialize(registry->Collect());
        respond(std::move(res));
      });
}

}  // namespace tif::server
