# Files and text formats shared by the binaries (the numeric core does no I/O).
add_library(tif_common file_io.cc csv.cc child_process.cc)
target_include_directories(tif_common PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(tif_common PUBLIC Eigen3::Eigen absl::status absl::statusor absl::strings)

# Channel credentials and token resolution for every shipped gRPC client: tif-client, the load
# tool and the server's own tif-health, so it lives below both server/ and client/.
add_library(tif_channel_security channel_security.cc)
target_include_directories(tif_channel_security PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(tif_channel_security PUBLIC gRPC::grpc++ absl::statusor PRIVATE tif_common
  absl::strings)
