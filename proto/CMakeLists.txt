# The service contract; generated code is its own target (docs/design.md, "Conventions": build).

# Google's API protos (google.api.http annotations, google.rpc.Status and its error details),
# from Debian's golang-github-gogo-googleapis-dev (the only Debian package that ships them).
set(TIF_GOOGLEAPIS_DIR /usr/share/gocode/src/github.com/gogo/googleapis CACHE PATH
    "Directory holding google/api/*.proto and google/rpc/*.proto")
set(TIF_GOOGLEAPIS_PROTOS google/api/http.proto google/api/annotations.proto
    google/rpc/status.proto google/rpc/error_details.proto)
foreach(p ${TIF_GOOGLEAPIS_PROTOS})
  if(NOT EXISTS ${TIF_GOOGLEAPIS_DIR}/${p})
    message(FATAL_ERROR "${TIF_GOOGLEAPIS_DIR}/${p} not found: scripts/setup installs "
                        "golang-github-gogo-googleapis-dev (or set TIF_GOOGLEAPIS_DIR)")
  endif()
endforeach()
set(TIF_GOOGLEAPIS_OUT ${CMAKE_CURRENT_BINARY_DIR}/googleapis)
set(TIF_GOOGLEAPIS_SOURCES)
set(TIF_GOOGLEAPIS_INPUTS)
foreach(p ${TIF_GOOGLEAPIS_PROTOS})
  string(REGEX REPLACE "\\.proto$" "" stem ${p})
  list(APPEND TIF_GOOGLEAPIS_SOURCES ${TIF_GOOGLEAPIS_OUT}/${stem}.pb.cc)
  list(APPEND TIF_GOOGLEAPIS_HEADERS ${TIF_GOOGLEAPIS_OUT}/${stem}.pb.h)
  list(APPEND TIF_GOOGLEAPIS_INPUTS ${TIF_GOOGLEAPIS_DIR}/${p})
endforeach()
add_custom_command(
  OUTPUT ${TIF_GOOGLEAPIS_SOURCES} ${TIF_GOOGLEAPIS_HEADERS}
  COMMAND ${CMAKE_COMMAND} -E make_directory ${TIF_GOOGLEAPIS_OUT}
  COMMAND protobuf::protoc -I ${TIF_GOOGLEAPIS_DIR} --cpp_out=${TIF_GOOGLEAPIS_OUT}
          ${TIF_GOOGLEAPIS_PROTOS}
  WORKING_DIRECTORY ${TIF_GOOGLEAPIS_DIR}
  DEPENDS ${TIF_GOOGLEAPIS_INPUTS}
  COMMENT "Generating google.api and google.rpc")
add_library(tif_googleapis_proto ${TIF_GOOGLEAPIS_SOURCES})
target_link_libraries(tif_googleapis_proto PUBLIC protobuf::libprotobuf)
target_include_directories(tif_googleapis_proto PUBLIC ${TIF_GOOGLEAPIS_OUT})

add_library(tif_proto tif/v1/trust_service.proto)
target_link_libraries(tif_proto PUBLIC protobuf::libprotobuf gRPC::grpc++ tif_googleapis_proto)
target_include_directories(tif_proto PUBLIC ${CMAKE_CURRENT_BINARY_DIR})
protobuf_generate(TARGET tif_proto LANGUAGE cpp
  IMPORT_DIRS ${CMAKE_CURRENT_SOURCE_DIR} ${TIF_GOOGLEAPIS_DIR})
protobuf_generate(TARGET tif_proto LANGUAGE grpc GENERATE_EXTENSIONS .grpc.pb.h .grpc.pb.cc
  PLUGIN "protoc-gen-grpc=$<TARGET_FILE:gRPC::grpc_cpp_plugin>"
  IMPORT_DIRS ${CMAKE_CURRENT_SOURCE_DIR} ${TIF_GOOGLEAPIS_DIR})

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

# Conversions between the contract and the engine's types (proto/convert.h): what a client
# needs to speak the contract, without the server.
add_library(tif_proto_convert convert.cc rpc_status.cc)
target_include_directories(tif_proto_convert PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(tif_proto_convert PUBLIC tif_proto tif_googleapis_proto tif_models
  absl::statusor absl::time absl::cord PRIVATE absl::strings)
