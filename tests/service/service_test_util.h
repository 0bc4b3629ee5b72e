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

}  // namespace testing
}  // namespace atcsim

#endif  // ATCSIM_TESTS_SERVICE_SERVICE_TEST_UTIL_H_
