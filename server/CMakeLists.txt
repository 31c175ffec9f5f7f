find_package(PkgConfig REQUIRED)
find_package(OpenSSL REQUIRED)
pkg_check_modules(HTTPLIB REQUIRED IMPORTED_TARGET GLOBAL cpp-httplib)
pkg_check_modules(LIBEVENT REQUIRED IMPORTED_TARGET GLOBAL libevent libevent_pthreads libevent_openssl)


add_library(tif_server
  auth.cc
  tls.cc
  metrics.cc
  http_server.cc
  rest_service.cc
  trust_core.cc
  grpc_service.cc
  work_pool.cc
  detector_store.cc
)
target_link_libraries(tif_server PUBLIC tif_models tif_proto tif_common absl::synchronization
  absl::status absl::statusor absl::strings prometheus-cpp::core prometheus-cpp::pull
  PRIVATE PkgConfig::LIBEVENT OpenSSL::SSL)

add_executable(tif-server main.cc)
target_link_libraries(tif-server PRIVATE tif_server gRPC::grpc++_reflection absl::flags
  absl::flags_parse absl::flags_usage absl::synchronization absl::time)

add_executable(tif-health health_main.cc)
target_link_libraries(tif-health PRIVATE tif_health_proto tif_channel_security absl::flags
  absl::flags_parse)
