# The service contract; generated code is its own target (DESIGN.md).

add_library(tif_proto tif/v1/trust_service.proto)
target_link_libraries(tif_proto PUBLIC protobuf::libprotobuf gRPC::grpc++)
target_include_directories(tif_proto PUBLIC ${CMAKE_CURRENT_BINARY_DIR})
protobuf_generate(TARGET tif_proto LANGUAGE cpp IMPORT_DIRS ${CMAKE_CURRENT_SOURCE_DIR})
protobuf_generate(TARGET tif_proto LANGUAGE grpc GENERATE_EXTENSIONS .grpc.pb.h .grpc.pb.cc
  PLUGIN "protoc-gen-grpc=$<TARGET_FILE:gRPC::grpc_cpp_plugin>"
  IMPORT_DIRS ${CMAKE_CURRENT_SOURCE_DIR})
