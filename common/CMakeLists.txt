# Files and text formats shared by the binaries (the numeric core does no I/O).
add_library(tif_common file_io.cc csv.cc child_process.cc)
target_include_directories(tif_common PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(tif_common PUBLIC Eigen3::Eigen absl::status absl::statusor absl::strings)
