find_package(PkgConfig REQUIRED)
find_package(OpenSSL REQUIRED)
pkg_check_modules(HTTPLIB REQUIRED IMPORTED_TARGET GLOBAL cpp-httplib)
pkg_check_modules(LIBEVENT REQUIRED IMPORTED_TARGET GLOBAL libevent libevent_pthreads libevent_openssl)


# The transport-free service core: per-agent state, validation and atomic steps (TrustCore),
# auth, the stream quota, the fit pool and fit-and-persist (ServiceCore), the detector store.
add_library(tif_server_core
  auth.cc
  trust_core.cc
  service_core.cc
  work_pool.cc
  detector_store.cc
)
target_link_libraries(tif_server_core PUBLIC tif_models tif_proto tif_proto_convert tif_common
  absl::synchronization absl::status absl::statusor absl::strings)

# The thin adapters over the core; neither knows the other.
add_library(tif_grpc_adapter grpc_service.cc tls.cc call_tracker.cc)
target_link_libraries(tif_grpc_adapter PUBLIC tif_server_core gRPC::grpc++ PRIVATE tif_common)

add_library(tif_rest_adapter http_server.cc http_framing.cc http_error.cc rest_routes.cc
  rest_service.cc)
target_link_libraries(tif_rest_adapter PUBLIC tif_server_core protobuf::libprotobuf
  PRIVATE PkgConfig::LIBEVENT OpenSSL::SSL)

# Prometheus metrics of the service (core observer, gRPC interceptor, REST answers).
add_library(tif_server_metrics metrics.cc)
target_link_libraries(tif_server_metrics PUBLIC tif_server_core gRPC::grpc++
  prometheus-cpp::core PRIVATE absl::strings)

# The Prometheus scrape endpoint, on the same HTTP layer as REST (its errors in the API's shape).
add_library(tif_metrics_http metrics_http.cc)
target_link_libraries(tif_metrics_http PUBLIC tif_rest_adapter prometheus-cpp::core
  PRIVATE absl::strings)

# The service composed (core, fit pool, service core, gRPC server): what tif-server and the
# embedded server are both built from.
add_library(tif_service_host service_host.cc)
target_link_libraries(tif_service_host PUBLIC tif_grpc_adapter PRIVATE absl::strings)

# The service in-process on loopback, for the client's embedded default and for tests.
add_library(tif_embedded_server embedded_server.cc)
target_link_libraries(tif_embedded_server PUBLIC tif_service_host PRIVATE absl::strings)

# Everything of the server, for tif-server itself, tests, benchmarks and fuzzers.
add_library(tif_server INTERFACE)
target_link_libraries(tif_server INTERFACE tif_server_core tif_grpc_adapter tif_rest_adapter
  tif_server_metrics tif_metrics_http tif_service_host tif_embedded_server prometheus-cpp::pull)

add_executable(tif-server main.cc)
target_link_libraries(tif-server PRIVATE tif_server gRPC::grpc++_reflection absl::flags
  absl::flags_parse absl::flags_usage absl::synchronization absl::time)

add_executable(tif-health health_main.cc)
target_link_libraries(tif-health PRIVATE tif_health_proto tif_channel_security absl::flags
  absl::flags_parse)
