add_library(tif_client
  adaptive_attack.cc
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

# The Python package (client/python) as the test suite uses it: its sources with freshly
# generated stubs in build/python (client/python/generate_stubs.py, which the package build also runs).
set(TIF_PYTHON_OUT ${CMAKE_BINARY_DIR}/python)
file(GLOB TIF_PYTHON_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/python/tif_trust/*)
add_custom_command(
  OUTPUT ${TIF_PYTHON_OUT}/tif_trust/_proto/tif/v1/trust_service_pb2.py
  COMMAND ${CMAKE_COMMAND} -E rm -rf ${TIF_PYTHON_OUT}/tif_trust
  COMMAND ${CMAKE_COMMAND} -E copy_directory ${CMAKE_CURRENT_SOURCE_DIR}/python/tif_trust
          ${TIF_PYTHON_OUT}/tif_trust
  COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/python/generate_stubs.py
          --out ${TIF_PYTHON_OUT}/tif_trust --proto_dir ${PROJECT_SOURCE_DIR}/proto
          --googleapis_dir ${TIF_GOOGLEAPIS_DIR}
  DEPENDS ${PROJECT_SOURCE_DIR}/proto/tif/v1/trust_service.proto ${TIF_PYTHON_SOURCES}
          ${CMAKE_CURRENT_SOURCE_DIR}/python/generate_stubs.py
  COMMENT "Assembling the Python package tif_trust in build/python")
add_custom_target(tif_python_package ALL
  DEPENDS ${TIF_PYTHON_OUT}/tif_trust/_proto/tif/v1/trust_service_pb2.py)

add_executable(tif-flight flight_export_main.cc)
target_link_libraries(tif-flight PRIVATE tif_client tif_embedded_server tif_common absl::flags
  absl::flags_parse absl::flags_usage nlohmann_json::nlohmann_json)
