# The numeric core: Eigen and Abseil only (DESIGN.md).
add_library(tif_models
  byte_io.cc
  mlp.cc
  running_normalizer.cc
)
target_include_directories(tif_models PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(tif_models PUBLIC Eigen3::Eigen absl::status absl::statusor absl::strings)
