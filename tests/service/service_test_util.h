// Shared helpers for the service tests: building requests and reading replies.
#ifndef ATCSIM_TESTS_SERVICE_SERVICE_TEST_UTIL_H_
#define ATCSIM_TESTS_SERVICE_SERVICE_TEST_UTIL_H_

#include <catch2/catch.hpp>
#include <cstring>
#include <string>
#include <vector>

#include "atcsim/v2/atcsim.pb.h"
#include "server/service/service.h"

namespace atcsim {
namespace testing {

// A request envelope of the current protocol version.
inline v2::Request NewRequest(uint64_t id = 1) {
  v2::Request r;
  r.set_protocol_version(kProtocolVersion);
  r.set_request_id(id);
  return r;
}

// A reply as the socket would carry it: the Response, and its second frame if it has one.
struct Reply {
  v2::Response response;
  bool has_blob = false;
  std::string blob;
};

// Sends a request through Service::Handle, with `payload` as its second frame if given, and
// takes the reply's frames.
inline Reply Send(Service* service, const std::string& header, const std::string* payload,
                  const std::string& client = "client-a", double now = 0, uint64_t unsent = 0) {
  const FrameBytes second{payload ? payload->data() : nullptr, payload ? payload->size() : 0};
  Reply reply;
  REQUIRE(reply.response.ParseFromString(service->Handle(
      client, FrameBytes{header.data(), header.size()}, payload ? &second : nullptr, now, unsent)));
  size_t bytes = 0;
  if (void* blob = service->TakeReplyBlob(&bytes)) {
    reply.has_blob = true;
    reply.blob.assign(static_cast<const char*>(blob), bytes);
    FreeReplyBlob(blob);
  }
  return reply;
}

// Sends a request without a second frame and returns the response.
inline v2::Response Call(Service* service, const v2::Request& request,
                         const std::string& client = "client-a", double now = 0) {
  return Send(service, request.SerializeAsString(), nullptr, client, now).response;
}

// `values` as a step's actions frame.
inline std::string ActionsFrame(const std::vector<float>& values) {
  return std::string(reinterpret_cast<const char*>(values.data()), values.size() * sizeof(float));
}

// Actions of `envs` x `agents` x `dim`, each `value`, as a step's actions frame.
inline std::string ActionsFrame(int envs, int agents, int dim, float value) {
  return ActionsFrame(std::vector<float>(static_cast<size_t>(envs) * agents * dim, value));
}

// Sends a step request with its actions frame.
inline Reply Step(Service* service, const v2::Request& request, const std::string& actions,
                  const std::string& client = "client-a", double now = 0) {
  return Send(service, request.SerializeAsString(), &actions, client, now);
}

// A make request for `num_envs` envs of `env` with M aircraft.
inline v2::Request MakeRequest(const std::string& env, int num_aircraft, int num_envs) {
  v2::Request r = NewRequest();
  r.mutable_make()->mutable_config()->set_env(env);
  r.mutable_make()->mutable_config()->set_num_aircraft(num_aircraft);
  r.mutable_make()->set_num_envs(num_envs);
  r.mutable_make()->set_base_seed(5);
  return r;
}

}  // namespace testing
}  // namespace atcsim

#endif  // ATCSIM_TESTS_SERVICE_SERVICE_TEST_UTIL_H_
