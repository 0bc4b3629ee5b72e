// Shared helpers for the service tests: building requests and parsing responses.
#ifndef ATCSIM_TESTS_SERVICE_SERVICE_TEST_UTIL_H_
#define ATCSIM_TESTS_SERVICE_SERVICE_TEST_UTIL_H_

#include <catch2/catch.hpp>
#include <string>
#include <vector>

#include "atcsim/v1/atcsim.pb.h"
#include "server/service/service.h"

namespace atcsim {
namespace testing {

// A request envelope of the current protocol version.
inline v1::Request NewRequest(uint64_t id = 1) {
  v1::Request r;
  r.set_protocol_version(kProtocolVersion);
  r.set_request_id(id);
  return r;
}

// Sends a request through Service::Handle and parses the reply.
inline v1::Response Call(Service* service, const v1::Request& request,
                         const std::string& client = "client-a", double now = 0) {
  const std::string bytes = request.SerializeAsString();
  v1::Response response;
  REQUIRE(response.ParseFromString(service->Handle(client, bytes.data(), bytes.size(), now)));
  return response;
}

// A make request for `num_envs` envs of `env` with M aircraft.
inline v1::Request MakeRequest(const std::string& env, int num_aircraft, int num_envs) {
  v1::Request r = NewRequest();
  r.mutable_make()->mutable_config()->set_env(env);
  r.mutable_make()->mutable_config()->set_num_aircraft(num_aircraft);
  r.mutable_make()->set_num_envs(num_envs);
  r.mutable_make()->set_base_seed(5);
  return r;
}

// A float32 actions tensor of the given shape filled with `value`.
inline void SetActions(v1::Tensor* t, int envs, int agents, int dim, float value) {
  t->set_dtype(v1::FLOAT32);
  t->clear_shape();
  t->add_shape(envs);
  t->add_shape(agents);
  t->add_shape(dim);
  std::vector<float> v(static_cast<size_t>(envs) * agents * dim, value);
  t->set_data(v.data(), v.size() * sizeof(float));
}

// Protobuf's encoding written by hand, for the encodings protobuf's serializer never writes.
inline void PutVarint(uint64_t v, std::string* out) {
  while (v >= 0x80) {
    out->push_back(static_cast<char>(v | 0x80));
    v >>= 7;
  }
  out->push_back(static_cast<char>(v));
}
inline void PutTag(uint32_t field, uint32_t wire_type, std::string* out) {
  PutVarint(uint64_t{field} << 3 | wire_type, out);
}
inline void PutVarintField(uint32_t field, uint64_t v, std::string* out) {
  PutTag(field, 0, out);
  PutVarint(v, out);
}
inline void PutBytesField(uint32_t field, const std::string& bytes, std::string* out) {
  PutTag(field, 2, out);
  PutVarint(bytes.size(), out);
  *out += bytes;
}

// `request`, a step, in an encoding protobuf parses but never writes: every field in reverse
// order, the shape and env ids unpacked (one field per entry).
inline std::string ReencodeStep(const v1::Request& request) {
  const v1::StepRequest& step = request.step();
  const v1::Tensor& t = step.actions();
  std::string tensor;
  PutBytesField(3, t.data(), &tensor);
  for (int64_t d : t.shape()) PutVarintField(2, static_cast<uint64_t>(d), &tensor);
  PutVarintField(1, static_cast<uint64_t>(t.dtype()), &tensor);
  std::string body;
  PutBytesField(3, tensor, &body);
  for (uint32_t id : step.env_ids()) PutVarintField(2, id, &body);
  PutVarintField(1, step.pool_id(), &body);
  std::string out;
  PutBytesField(13, body, &out);
  if (request.has_reply_slot()) PutVarintField(3, request.reply_slot(), &out);
  PutVarintField(2, request.request_id(), &out);
  PutVarintField(1, request.protocol_version(), &out);
  return out;
}

}  // namespace testing
}  // namespace atcsim

#endif  // ATCSIM_TESTS_SERVICE_SERVICE_TEST_UTIL_H_
