# atcsim_proto: C++ code generated from atcsim/v1/*.proto into ${PROJECT_BINARY_DIR}/gen.
# Defined here so that generated paths are relative to proto/ (atcsim/v1/atcsim.pb.h).
add_library(atcsim_proto atcsim/v1/atcsim.proto)
protobuf_generate(TARGET atcsim_proto LANGUAGE cpp PROTOC_OUT_DIR ${PROJECT_BINARY_DIR}/gen)
target_include_directories(atcsim_proto PUBLIC ${PROJECT_BINARY_DIR}/gen)
target_link_libraries(atcsim_proto PUBLIC protobuf::libprotobuf)
# Generated code is not ours to keep warning-free.
target_compile_options(atcsim_proto PRIVATE -Wno-error -w)
