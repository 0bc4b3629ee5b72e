# atcsim_proto: C++ code generated from atcsim/v2/*.proto into ${PROJECT_BINARY_DIR}/gen.
# Defined here so that generated paths are relative to proto/ (atcsim/v2/atcsim.pb.h).
add_library(atcsim_proto atcsim/v2/atcsim.proto)
# protoc writes into the directory but does not create it; Ninja makes output directories,
# Makefile generators do not.
file(MAKE_DIRECTORY ${PROJECT_BINARY_DIR}/gen)
protobuf_generate(TARGET atcsim_proto LANGUAGE cpp PROTOC_OUT_DIR ${PROJECT_BINARY_DIR}/gen)
target_include_directories(atcsim_proto PUBLIC ${PROJECT_BINARY_DIR}/gen)
target_link_libraries(atcsim_proto PUBLIC protobuf::libprotobuf)
# Generated code is not ours to keep warning-free.
target_compile_options(atcsim_proto PRIVATE -Wno-error -w)

# The Python client's copy, with the protoc version beside it, so the package always matches this
# proto file and the compiler that generated it: written into client_py/atcsim/_proto for the
# source tree, or, in a package build (scikit-build-core sets SKBUILD), into the build directory,
# whence it is installed into the wheel.
if(SKBUILD)
  set(ATCSIM_PY_PROTO_DIR ${PROJECT_BINARY_DIR}/py_proto)
else()
  set(ATCSIM_PY_PROTO_DIR ${PROJECT_SOURCE_DIR}/client_py/atcsim/_proto)
endif()
set(ATCSIM_PY_PROTO_DIR ${ATCSIM_PY_PROTO_DIR} PARENT_SCOPE)
add_custom_command(
  OUTPUT ${ATCSIM_PY_PROTO_DIR}/atcsim_pb2.py ${ATCSIM_PY_PROTO_DIR}/PROTOC_VERSION
  COMMAND ${CMAKE_COMMAND} -E make_directory ${PROJECT_BINARY_DIR}/gen_py ${ATCSIM_PY_PROTO_DIR}
  COMMAND protobuf::protoc -I ${CMAKE_CURRENT_SOURCE_DIR}
          --python_out=${PROJECT_BINARY_DIR}/gen_py atcsim/v2/atcsim.proto
  COMMAND ${CMAKE_COMMAND} -E copy ${PROJECT_BINARY_DIR}/gen_py/atcsim/v2/atcsim_pb2.py
          ${ATCSIM_PY_PROTO_DIR}/atcsim_pb2.py
  COMMAND protobuf::protoc --version > ${ATCSIM_PY_PROTO_DIR}/PROTOC_VERSION
  DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/atcsim/v2/atcsim.proto
  COMMENT "Generating the Python protocol module")
add_custom_target(atcsim_proto_py ALL
  DEPENDS ${ATCSIM_PY_PROTO_DIR}/atcsim_pb2.py ${ATCSIM_PY_PROTO_DIR}/PROTOC_VERSION)
