# Channel credentials and token resolution for every shipped gRPC client (tif-health too).
add_library(tif_channel_security channel_security.cc)
target_include_directories(tif_channel_security PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(tif_channel_security PUBLIC gRPC::grpc++ absl::statusor PRIVATE tif_common
  absl::strings)

add_library(tif_client
  baseline_filters.cc
  detection_metrics.cc
  evaluation.cc
  grid.cc
  metrics_export.cc
  plots.cc
  report.cc
  results_io.cc
  run.cc
  trust_client.cc
)
target_link_libraries(tif_client PUBLIC tif_sim tif_models tif_proto tif_proto_convert tif_channel_security
  prometheus-cpp::core prometheus-cpp::pull prometheus-cpp::push)
target_link_libraries(tif_client PRIVATE tif_common absl::str_format nlohmann_json::nlohmann_json)

add_executable(tif-client tif_client_main.cc)
target_link_libraries(tif-client PRIVATE tif_client tif_embedded_server tif_common absl::flags absl::flags_parse
  absl::flags_usage absl::str_format)
