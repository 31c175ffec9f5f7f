# The numeric core: Eigen and Abseil only (docs/design.md, "Conventions": layering).
add_library(tif_models
  agent_filter.cc
  autoencoder.cc
  byte_io.cc
  stored_format.cc
  detector.cc
  dynamics_model.cc
  features.cc
  filter_engines.cc
  formation_frame.cc
  isolation_forest.cc
  knn_index.cc
  lof.cc
  message_schema.cc
  mlp.cc
  order_statistics.cc
  periodic_fields.cc
  placement.cc
  recovery.cc
  residual_window.cc
  standard_scaler.cc
  trust_model.cc
  running_normalizer.cc
)
target_include_directories(tif_models PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(tif_models PUBLIC Eigen3::Eigen absl::status absl::statusor absl::strings)
find_package(Threads REQUIRED)
target_link_libraries(tif_models PRIVATE Threads::Threads)

# The engine from the command line (the binary does the file I/O, the library none).
add_executable(tif-detect cli/tif_detect_main.cc)
target_link_libraries(tif-detect PRIVATE tif_models tif_common absl::flags absl::flags_parse
  absl::flags_usage absl::str_format)
