# The load generator is a test's tool too (tests/CMakeLists.txt): always built.
add_executable(load_tool load_tool.cc)
target_link_libraries(load_tool PRIVATE tif_client tif_server tif_sim tif_common absl::flags
  absl::flags_parse)

# The benchmarks proper: off in the sanitizer builds (scripts/sanitize), where timing means
# nothing and each costs a compile and a link.
option(TIF_BENCHMARKS "build the benchmarks under bench/" ON)
if(NOT TIF_BENCHMARKS)
  return()
endif()

find_package(benchmark REQUIRED)

add_executable(mappo_training_bench mappo_training_bench.cc)
target_link_libraries(mappo_training_bench PRIVATE tif_sim benchmark::benchmark)

add_executable(detector_bench detector_bench.cc)
target_link_libraries(detector_bench PRIVATE tif_models tif_common benchmark::benchmark)

add_executable(service_bench service_bench.cc)
target_link_libraries(service_bench PRIVATE tif_client tif_server tif_sim tif_health_proto absl::flags
  absl::flags_parse)

# The filter as the swarm grows: fit time, memory, detection, per-message cost and whole-swarm
# step latency at N = 3..64 (docs/benchmarks.md "Cost as N grows").
add_executable(swarm_scale_bench swarm_scale_bench.cc)
target_link_libraries(swarm_scale_bench PRIVATE tif_client tif_server tif_sim tif_common
  absl::flags absl::flags_parse)

# /healthz and /metrics latency while clients run REST whole-swarm steps (docs/benchmarks.md
# "The event loop under REST load").
add_executable(rest_health_bench rest_health_bench.cc)
target_include_directories(rest_health_bench PRIVATE ${PROJECT_SOURCE_DIR})
target_link_libraries(rest_health_bench PRIVATE tif_client tif_server tif_sim absl::flags
  absl::flags_parse PkgConfig::HTTPLIB)
