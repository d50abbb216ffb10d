# protoc generates the wire-format code at build time into build/gen/api/.
set(EXO_GEN_DIR ${CMAKE_BINARY_DIR}/gen)
set(EXO_PROTO_SRC ${EXO_GEN_DIR}/api/exosense.pb.cc)
set(EXO_PROTO_HDR ${EXO_GEN_DIR}/api/exosense.pb.h)
add_custom_command(
  OUTPUT ${EXO_PROTO_SRC} ${EXO_PROTO_HDR}
  COMMAND ${CMAKE_COMMAND} -E make_directory ${EXO_GEN_DIR}
  COMMAND protobuf::protoc --cpp_out=${EXO_GEN_DIR} -I ${PROJECT_SOURCE_DIR}
          ${CMAKE_CURRENT_SOURCE_DIR}/exosense.proto
  DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/exosense.proto protobuf::protoc
  COMMENT "protoc api/exosense.proto"
  VERBATIM)

add_library(exo_api_proto STATIC ${EXO_PROTO_SRC})
target_include_directories(exo_api_proto SYSTEM PUBLIC ${EXO_GEN_DIR})
target_link_libraries(exo_api_proto PUBLIC protobuf::libprotobuf)

exo_library(exo_api
  SOURCES conversions.cc http_status.cc internal/parse_footprint.cc session_conversions.cc
  PUBLIC_DEPS exo_core exo_api_proto)

exo_test(api_test
  SOURCES conversions_test.cc http_status_test.cc
  DEPS exo_api)
