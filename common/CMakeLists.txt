add_library(tif_common file_io.cc)
target_include_directories(tif_common PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(tif_common PUBLIC absl::status absl::statusor absl::strings)
