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

// Sends one request frame on a DEALER and waits for the reply.
v1::Response RoundTrip(zmq::socket_t& dealer, const std::string& payload) {
  dealer.send(zmq::buffer(payload), zmq::send_flags::none);
  zmq::message_t reply;
  REQUIRE(dealer.recv(reply).has_value());
  v1::Response response;
  REQUIRE(response.ParseFromArray(reply.data(), static_cast<int>(reply.size())));
  return response;
}

// Makes a pool with `make`, resets it and returns every frame of the reset's reply.
std::vector<zmq::message_t> MakeAndReset(zmq::socket_t& dealer, const v1::Request& make) {
  v1::Response made = RoundTrip(dealer, make.SerializeAsString());
  REQUIRE(made.status().code() == v1::OK);
  v1::Request reset = NewRequest(4);
  reset.mutable_reset()->set_pool_id(made.make().pool_id());
  dealer.send(zmq::buffer(reset.SerializeAsString()), zmq::send_flags::none);
  std::vector<zmq::message_t> parts;
  do {
    parts.emplace_back();
    REQUIRE(dealer.recv(parts.back()).has_value());
  } while (parts.back().more());
  return parts;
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
    v1::Request r = NewRequest(3);
    r.mutable_hello();
    v1::Response resp = RoundTrip(dealer, r.SerializeAsString());
    CHECK(resp.request_id() == 3);
    CHECK(resp.hello().protocol_version() == kProtocolVersion);
  }
  SECTION("garbage, then a good request") {
    CHECK(RoundTrip(dealer, "\x08\xff\xff\xff garbage").status().code() == v1::PROTOCOL);
    CHECK(RoundTrip(dealer, MakeRequest("SA", 5, 1).SerializeAsString()).status().code() == v1::OK);
  }
  SECTION("two frames in one message") {
    dealer.send(zmq::str_buffer("a"), zmq::send_flags::sndmore);
    dealer.send(zmq::str_buffer("b"), zmq::send_flags::none);
    zmq::message_t reply;
    REQUIRE(dealer.recv(reply).has_value());
    v1::Response resp;
    REQUIRE(resp.ParseFromArray(reply.data(), static_cast<int>(reply.size())));
    CHECK(resp.status().code() == v1::PROTOCOL);
  }
  SECTION("a tensor_frames pool's batch arrives as a multipart message") {
    v1::Request make = MakeRequest("SA", 20, 16);
    make.mutable_make()->set_tensor_frames(true);
    const std::vector<zmq::message_t> parts = MakeAndReset(dealer, make);
    REQUIRE(parts.size() == 2);
    v1::Response resp;
    REQUIRE(resp.ParseFromArray(parts[0].data(), static_cast<int>(parts[0].size())));
    CHECK(resp.status().code() == v1::OK);
    CHECK(resp.reset().obs().frame() == 1);
    CHECK(parts[1].size() == size_t{16} * 20 * 36 * sizeof(float));
  }
  SECTION("a packed_tensors pool's big batch arrives as one message and one zero-padded frame") {
    v1::Request make = MakeRequest("SA", 20, 16);
    make.mutable_make()->set_packed_tensors(true);
    const std::vector<zmq::message_t> parts = MakeAndReset(dealer, make);
    REQUIRE(parts.size() == 2);
    v1::Response resp;
    REQUIRE(resp.ParseFromArray(parts[0].data(), static_cast<int>(parts[0].size())));
    REQUIRE(resp.status().code() == v1::OK);
    const v1::Batch& b = resp.reset();
    CHECK(b.packed().empty());
    // obs 16x20x36 floats at 0, reward 16x20 floats at 46080, four 16x20 flag tensors at 47360,
    // 47680, 48000, 48320, autoreset 16 bytes at 48640: 48656 bytes in all.
    CHECK(b.obs().frame() == 1);
    CHECK(b.obs().offset() == 0);
    CHECK(b.reward().offset() == 46080);
    CHECK(b.terminated().offset() == 47360);
    CHECK(b.present().offset() == 48320);
    CHECK(b.autoreset().offset() == 48640);
    CHECK(parts[1].size() == 48656);
  }
  SECTION("a packed_tensors pool's small batch arrives as one message holding the blob") {
    v1::Request make = MakeRequest("SA", 5, 3);
    make.mutable_make()->set_packed_tensors(true);
    const std::vector<zmq::message_t> parts = MakeAndReset(dealer, make);
    REQUIRE(parts.size() == 1);  // no blob after the message
    v1::Response resp;
    REQUIRE(resp.ParseFromArray(parts[0].data(), static_cast<int>(parts[0].size())));
    REQUIRE(resp.status().code() == v1::OK);
    const v1::Batch& b = resp.reset();
    // obs 3x5x36 floats at 0, reward 3x5 floats at 2160 (to 2220), flags from 2224, autoreset 3
    // bytes at 2288: 2291 bytes.
    CHECK(b.obs().frame() == 0);
    CHECK(b.reward().offset() == 2160);
    CHECK(b.terminated().offset() == 2224);
    CHECK(b.autoreset().offset() == 2288);
    REQUIRE(b.packed().size() == 2291);
    for (size_t k = 2220; k < 2224; ++k) CHECK(b.packed()[k] == 0);  // the gap after reward
  }
  SECTION("stats count the time spent sending replies") {
    v1::Request stats = NewRequest(8);
    stats.mutable_stats();
    const v1::StatsResponse before = RoundTrip(dealer, stats.SerializeAsString()).stats();
    CHECK(before.send_s() == 0);  // the first reply is still being sent when stats are read
    const v1::StatsResponse after = RoundTrip(dealer, stats.SerializeAsString()).stats();
    CHECK(after.send_s() > 0);
    CHECK(after.handle_s() > 0);
    CHECK(after.send_s() + after.handle_s() <= after.uptime_s());
  }
  SECTION("pipelined requests come back with their ids") {
    for (uint64_t id = 10; id < 20; ++id) {
      v1::Request r = NewRequest(id);
      r.mutable_stats();
      dealer.send(zmq::buffer(r.SerializeAsString()), zmq::send_flags::none);
    }
    for (uint64_t id = 10; id < 20; ++id) {
      zmq::message_t reply;
      REQUIRE(dealer.recv(reply).has_value());
      v1::Response resp;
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
