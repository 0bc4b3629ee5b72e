#include "server/service/server.h"

#include <catch2/catch.hpp>
#include <thread>
#include <vector>
#include <zmq.hpp>

#include "tests/service/service_test_util.h"

namespace atcsim {
namespace {

using testing::MakeRequest;
using testing::NewRequest;

// A server on tcp://127.0.0.1:* in a background thread, stopped on destruction.
struct RunningServer {
  std::atomic<bool> stop{false};
  Server server{ServiceOptions{}};
  std::string endpoint;
  std::thread thread;

  RunningServer() {
    REQUIRE(server.Bind("tcp://127.0.0.1:*", &endpoint).ok());
    thread = std::thread([this] { server.Run(stop, 20); });
  }
  ~RunningServer() {
    stop = true;
    thread.join();
  }
};

// Sends one request (and `payload` as its second frame, if given) on a DEALER and returns every
// frame of the reply.
std::vector<zmq::message_t> Exchange(zmq::socket_t& dealer, const std::string& header,
                                     const std::string* payload = nullptr) {
  dealer.send(zmq::buffer(header), payload ? zmq::send_flags::sndmore : zmq::send_flags::none);
  if (payload) dealer.send(zmq::buffer(*payload), zmq::send_flags::none);
  std::vector<zmq::message_t> parts;
  do {
    parts.emplace_back();
    REQUIRE(dealer.recv(parts.back()).has_value());
  } while (parts.back().more());
  return parts;
}

v2::Response Parse(const zmq::message_t& frame) {
  v2::Response response;
  REQUIRE(response.ParseFromArray(frame.data(), static_cast<int>(frame.size())));
  return response;
}

// Sends one one-frame request and returns the reply, which must be one frame.
v2::Response RoundTrip(zmq::socket_t& dealer, const std::string& header) {
  const std::vector<zmq::message_t> parts = Exchange(dealer, header);
  REQUIRE(parts.size() == 1);
  return Parse(parts[0]);
}

TEST_CASE("The server answers over a real socket and survives bad input") {
  RunningServer rs;
  CHECK(rs.endpoint.rfind("tcp://127.0.0.1:", 0) == 0);
  zmq::context_t ctx;
  zmq::socket_t dealer(ctx, zmq::socket_type::dealer);
  dealer.set(zmq::sockopt::rcvtimeo, 5000);
  dealer.set(zmq::sockopt::linger, 0);
  dealer.connect(rs.endpoint);

  SECTION("hello") {
    v2::Request r = NewRequest(3);
    r.mutable_hello();
    v2::Response resp = RoundTrip(dealer, r.SerializeAsString());
    CHECK(resp.request_id() == 3);
    CHECK(resp.hello().protocol_version() == kProtocolVersion);
  }
  SECTION("garbage, then a good request") {
    CHECK(RoundTrip(dealer, "\x08\xff\xff\xff garbage").status().code() == v2::PROTOCOL);
    CHECK(RoundTrip(dealer, MakeRequest("SA", 5, 1).SerializeAsString()).status().code() == v2::OK);
  }
  SECTION("three frames in one message") {
    dealer.send(zmq::str_buffer("a"), zmq::send_flags::sndmore);
    dealer.send(zmq::str_buffer("b"), zmq::send_flags::sndmore);
    dealer.send(zmq::str_buffer("c"), zmq::send_flags::none);
    zmq::message_t reply;
    REQUIRE(dealer.recv(reply).has_value());
    CHECK_FALSE(reply.more());
    const v2::Response resp = Parse(reply);
    CHECK(resp.status().code() == v2::PROTOCOL);
    CHECK_THAT(resp.status().message(), Catch::Contains("one or two frames, got 3"));
  }
  SECTION("a batch arrives as the header and one frame holding the blob, the gaps zero") {
    const v2::Response made = RoundTrip(dealer, MakeRequest("SA", 5, 3).SerializeAsString());
    REQUIRE(made.status().code() == v2::OK);
    v2::Request reset = NewRequest(4);
    reset.mutable_reset()->set_pool_id(made.make().pool_id());
    std::vector<zmq::message_t> parts = Exchange(dealer, reset.SerializeAsString());
    REQUIRE(parts.size() == 2);
    REQUIRE(Parse(parts[0]).status().code() == v2::OK);
    CHECK(Parse(parts[0]).reset().num_envs() == 3);
    // obs 3x5x36 floats at 0, reward 3x5 floats at 2160 (to 2220), flags from 2224, autoreset 3
    // bytes at 2288: 2291 bytes.
    REQUIRE(parts[1].size() == 2291);
    const char* blob = static_cast<const char*>(parts[1].data());
    for (size_t k = 2220; k < 2224; ++k) CHECK(blob[k] == 0);  // the gap after reward
    v2::Request step = NewRequest(5);
    step.mutable_step()->set_pool_id(made.make().pool_id());
    step.mutable_step()->add_env_ids(1);
    const std::string actions(5 * 2 * sizeof(float), '\0');
    parts = Exchange(dealer, step.SerializeAsString(), &actions);
    REQUIRE(parts.size() == 2);
    CHECK(Parse(parts[0]).request_id() == 5);
    CHECK(Parse(parts[0]).step().num_envs() == 1);
    // obs 720 bytes at 0, reward 20 at 720, four flag arrays of 5 at 752, 768, 784, 800,
    // autoreset 1 at 816.
    CHECK(parts[1].size() == 817);
    // A step without its actions frame is one frame back, an error.
    parts = Exchange(dealer, step.SerializeAsString());
    REQUIRE(parts.size() == 1);
    CHECK(Parse(parts[0]).status().field() == "actions");
  }
  SECTION("stats count the time spent sending replies") {
    v2::Request stats = NewRequest(8);
    stats.mutable_stats();
    const v2::StatsResponse before = RoundTrip(dealer, stats.SerializeAsString()).stats();
    CHECK(before.send_s() == 0);  // the first reply is still being sent when stats are read
    const v2::StatsResponse after = RoundTrip(dealer, stats.SerializeAsString()).stats();
    CHECK(after.send_s() > 0);
    CHECK(after.handle_s() > 0);
    CHECK(after.send_s() + after.handle_s() <= after.uptime_s());
  }
  SECTION("pipelined requests come back with their ids") {
    for (uint64_t id = 10; id < 20; ++id) {
      v2::Request r = NewRequest(id);
      r.mutable_stats();
      dealer.send(zmq::buffer(r.SerializeAsString()), zmq::send_flags::none);
    }
    for (uint64_t id = 10; id < 20; ++id) {
      zmq::message_t reply;
      REQUIRE(dealer.recv(reply).has_value());
      v2::Response resp;
      REQUIRE(resp.ParseFromArray(reply.data(), static_cast<int>(reply.size())));
      CHECK(resp.request_id() == id);
    }
  }
}

TEST_CASE("Binding port 0 picks a free port and a bad endpoint is refused") {
  Server server{ServiceOptions{}};
  std::string bound;
  REQUIRE(server.Bind("tcp://127.0.0.1:0", &bound).ok());
  CHECK(bound.find(":0") == std::string::npos);
  Server other{ServiceOptions{}};
  CHECK_THAT(other.Bind("nonsense://x", &bound).message(), Catch::Contains("nonsense://x"));
}

}  // namespace
}  // namespace atcsim
