// The Prometheus scrape endpoint: GET /metrics, the registry in the text exposition format, on
// the event-driven HTTP server (server/http_server.h) that REST uses too, so that idle scrapers
// cost no thread. Every other request gets the API's JSON error (server/http_error.h): a path or
// method other than GET /metrics is 404 NOT_FOUND, as an unmatched REST route is, and what the
// HTTP layer refuses (malformed framing, oversized heads) is refused in the same shape there.
#ifndef TIF_SERVER_METRICS_HTTP_H_
#define TIF_SERVER_METRICS_HTTP_H_

#include <memory>

#include "prometheus/registry.h"
#include "server/http_server.h"

namespace tif::server {

// Not started; Start it on the metrics port. `registry` is read at every scrape.
std::unique_ptr<HttpServer> MetricsHttpServer(std::shared_ptr<prometheus::Registry> registry,
                                              HttpServerOptions options = {});

}  // namespace tif::server

#endif  // TIF_SERVER_METRICS_HTTP_H_
