# The service contract; generated code is its own target (DESIGN.md).

add_library(tif_proto tif/v1/trust_service.proto)
target_link_libraries(tif_proto PUBLIC protobuf::libprotobuf gRPC::grpc++)
target_include_directories(tif_proto PUBLIC ${CMAKE_CURRENT_BINARY_DIR})
protobuf_generate(TARGET tif_proto LANGUAGE cpp IMPORT_DIRS ${CMAKE_CURRENT_SOURCE_DIR})
protobuf_generate(TARGET tif_proto LANGUAGE grpc GENERATE_EXTENSIONS .grpc.pb.h .grpc.pb.cc
  PLUGIN "protoc-gen-grpc=$<TARGET_FILE:gRPC::grpc_cpp_plugin>"
  IMPORT_DIRS ${CMAKE_CURRENT_SOURCE_DIR})

# The standard gRPC health protocol (Debian's grpc-proto package), for the health-check binary
# and the tests; the server itself uses gRPC's built-in implementation.
set(TIF_HEALTH_DIR /usr/share/grpc-proto)
set(TIF_HEALTH_OUT ${CMAKE_CURRENT_BINARY_DIR}/grpc/health/v1)
add_custom_command(
  OUTPUT ${TIF_HEALTH_OUT}/health.pb.cc ${TIF_HEALTH_OUT}/health.pb.h
         ${TIF_HEALTH_OUT}/health.grpc.pb.cc ${TIF_HEALTH_OUT}/health.grpc.pb.h
  COMMAND protobuf::protoc -I ${TIF_HEALTH_DIR} --cpp_out=${CMAKE_CURRENT_BINARY_DIR}
          --grpc_out=${CMAKE_CURRENT_BINARY_DIR}
          --plugin=protoc-gen-grpc=$<TARGET_FILE:gRPC::grpc_cpp_plugin>
          ${TIF_HEALTH_DIR}/grpc/health/v1/health.proto
  DEPENDS ${TIF_HEALTH_DIR}/grpc/health/v1/health.proto
  COMMENT "Generating the gRPC health protocol")
add_library(tif_health_proto ${TIF_HEALTH_OUT}/health.pb.cc ${TIF_HEALTH_OUT}/health.grpc.pb.cc)
target_link_libraries(tif_health_proto PUBLIC protobuf::libprotobuf gRPC::grpc++)
target_include_directories(tif_health_proto PUBLIC ${CMAKE_CURRENT_BINARY_DIR})

# Python stubs for external clients (client/python), with Debian's protoc and
# grpc_python_plugin (python3-grpc-tools is too old for protobuf 3.21; DESIGN.md).
set(TIF_PYTHON_OUT ${CMAKE_BINARY_DIR}/python)
find_program(TIF_GRPC_PYTHON_PLUGIN grpc_python_plugin REQUIRED)
add_custom_command(
  OUTPUT ${TIF_PYTHON_OUT}/tif/v1/trust_service_pb2.py
         ${TIF_PYTHON_OUT}/tif/v1/trust_service_pb2_grpc.py
  COMMAND ${CMAKE_COMMAND} -E make_directory ${TIF_PYTHON_OUT}
  COMMAND protobuf::protoc -I ${CMAKE_CURRENT_SOURCE_DIR} --python_out=${TIF_PYTHON_OUT}
          --grpc_out=${TIF_PYTHON_OUT} --plugin=protoc-gen-grpc=${TIF_GRPC_PYTHON_PLUGIN}
          ${CMAKE_CURRENT_SOURCE_DIR}/tif/v1/trust_service.proto
  DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/tif/v1/trust_service.proto
  COMMENT "Generating the Python stubs of the trust service")
add_custom_target(tif_python_stubs ALL
  DEPENDS ${TIF_PYTHON_OUT}/tif/v1/trust_service_pb2.py
          ${TIF_PYTHON_OUT}/tif/v1/trust_service_pb2_grpc.py)

# Conversions between the contract and the engine's types (proto/convert.h): what a client
# needs to speak the contract, without the server.
add_library(tif_proto_convert convert.cc)
target_include_directories(tif_proto_convert PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(tif_proto_convert PUBLIC tif_proto tif_models absl::statusor
  PRIVATE absl::strings)
