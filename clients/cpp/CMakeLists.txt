# Isochron C++ client: isochron::Client, local trajectory evaluation, isochron-cpp-plan.
# Stubs are generated from ../../proto at build time with Debian's protoc and grpc_cpp_plugin;
# the google/rpc protos (status, error details) come from ISOCHRON_GOOGLEAPIS_PROTOS, a folder
# holding google/rpc/*.proto (the Makefile passes the pinned googleapis-common-protos).
cmake_minimum_required(VERSION 3.16)
project(isochron_cpp LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release)
endif()

find_package(Protobuf REQUIRED)
find_package(gRPC CONFIG REQUIRED)
find_package(Threads REQUIRED)
find_program(GRPC_CPP_PLUGIN grpc_cpp_plugin REQUIRED)

set(ISOCHRON_PROTO_ROOT "${CMAKE_CURRENT_SOURCE_DIR}/../../proto" CACHE PATH "proto/ folder")
set(ISOCHRON_GOOGLEAPIS_PROTOS "" CACHE PATH "folder holding google/rpc/status.proto")
if(NOT EXISTS "${ISOCHRON_GOOGLEAPIS_PROTOS}/google/rpc/status.proto")
  message(FATAL_ERROR "ISOCHRON_GOOGLEAPIS_PROTOS=${ISOCHRON_GOOGLEAPIS_PROTOS} has no "
    "google/rpc/status.proto (pass -DISOCHRON_GOOGLEAPIS_PROTOS=<site-packages of "
    "googleapis-common-protos>, as `make cpp` does)")
endif()

# Copy only the two google/rpc protos: that folder may also hold other google/protobuf copies,
# and the well-known types must come from libprotobuf-dev, the version the library is.
set(GOOGLEAPIS_DIR "${CMAKE_CURRENT_BINARY_DIR}/googleapis")
foreach(name status error_details)
  configure_file("${ISOCHRON_GOOGLEAPIS_PROTOS}/google/rpc/${name}.proto"
                 "${GOOGLEAPIS_DIR}/google/rpc/${name}.proto" COPYONLY)
endforeach()

set(GEN_DIR "${CMAKE_CURRENT_BINARY_DIR}/gen")
file(MAKE_DIRECTORY "${GEN_DIR}")
set(ISOCHRON_PROTO "${ISOCHRON_PROTO_ROOT}/isochron/v1/isochron.proto")
set(GEN_SRCS
  "${GEN_DIR}/isochron/v1/isochron.pb.cc" "${GEN_DIR}/isochron/v1/isochron.grpc.pb.cc"
  "${GEN_DIR}/google/rpc/status.pb.cc" "${GEN_DIR}/google/rpc/error_details.pb.cc")
set(GEN_HDRS
  "${GEN_DIR}/isochron/v1/isochron.pb.h" "${GEN_DIR}/isochron/v1/isochron.grpc.pb.h"
  "${GEN_DIR}/google/rpc/status.pb.h" "${GEN_DIR}/google/rpc/error_details.pb.h")
add_custom_command(
  OUTPUT ${GEN_SRCS} ${GEN_HDRS}
  COMMAND protobuf::protoc
    -I "${ISOCHRON_PROTO_ROOT}" -I "${GOOGLEAPIS_DIR}" -I "${Protobuf_INCLUDE_DIRS}"
    --cpp_out "${GEN_DIR}" --grpc_out "${GEN_DIR}" --plugin=protoc-gen-grpc=${GRPC_CPP_PLUGIN}
    "${ISOCHRON_PROTO}"
  COMMAND protobuf::protoc
    -I "${GOOGLEAPIS_DIR}" -I "${Protobuf_INCLUDE_DIRS}" --cpp_out "${GEN_DIR}"
    "${GOOGLEAPIS_DIR}/google/rpc/status.proto" "${GOOGLEAPIS_DIR}/google/rpc/error_details.proto"
  DEPENDS "${ISOCHRON_PROTO}" "${GOOGLEAPIS_DIR}/google/rpc/status.proto"
          "${GOOGLEAPIS_DIR}/google/rpc/error_details.proto"
  COMMENT "protoc: isochron/v1 and google/rpc stubs")

# The generated stubs, compiled once (without the warnings asked of the code below).
add_library(isochron_proto STATIC ${GEN_SRCS})
target_include_directories(isochron_proto PUBLIC "${GEN_DIR}")
target_link_libraries(isochron_proto PUBLIC gRPC::grpc++ protobuf::libprotobuf)

set(ISOCHRON_WARNINGS -Wall -Wextra -Wpedantic)
add_library(isochron_client src/client.cc src/error.cc src/request.cc src/trajectory.cc)
add_library(isochron::client ALIAS isochron_client)
target_include_directories(isochron_client PUBLIC "${CMAKE_CURRENT_SOURCE_DIR}/include")
target_link_libraries(isochron_client PUBLIC isochron_proto Threads::Threads)
target_compile_options(isochron_client PRIVATE ${ISOCHRON_WARNINGS})

add_executable(isochron-cpp-plan examples/isochron_cpp_plan.cc)
target_link_libraries(isochron-cpp-plan PRIVATE isochron_client)
target_compile_options(isochron-cpp-plan PRIVATE ${ISOCHRON_WARNINGS})

option(ISOCHRON_BUILD_TESTS "Build the GoogleTest suites" ON)
if(ISOCHRON_BUILD_TESTS)
  find_package(GTest REQUIRED)
  enable_testing()
  get_filename_component(REPO_ROOT "${CMAKE_CURRENT_SOURCE_DIR}/../.." ABSOLUTE)
  # In-process: the evaluator against calculus, the client against fake servers.
  add_executable(isochron_cpp_unit_tests tests/trajectory_test.cc tests/client_fake_server_test.cc)
  target_link_libraries(isochron_cpp_unit_tests PRIVATE isochron_client GTest::gtest_main)
  target_compile_options(isochron_cpp_unit_tests PRIVATE ${ISOCHRON_WARNINGS})
  # Against the real server (python -m service.server on a free port, one per program).
  add_executable(isochron_cpp_server_tests
    tests/test_server.cc tests/client_real_server_test.cc tests/example_program_test.cc)
  target_link_libraries(isochron_cpp_server_tests PRIVATE isochron_client GTest::gtest_main)
  target_compile_options(isochron_cpp_server_tests PRIVATE ${ISOCHRON_WARNINGS})
  target_compile_definitions(isochron_cpp_server_tests PRIVATE
    ISOCHRON_REPO_ROOT="${REPO_ROOT}" ISOCHRON_PLAN_EXE="$<TARGET_FILE:isochron-cpp-plan>")
  add_test(NAME unit COMMAND isochron_cpp_unit_tests)
  add_test(NAME server COMMAND isochron_cpp_server_tests)
  set_tests_properties(unit PROPERTIES TIMEOUT 120)
  set_tests_properties(server PROPERTIES TIMEOUT 600)
endif()
