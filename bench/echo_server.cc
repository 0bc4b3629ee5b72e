// atcsim-echo: a ROUTER that sends every message straight back. The client benchmark measures
// the raw ZeroMQ round trip against it to see what the protocol and the simulation add.
// Usage: atcsim-echo [ENDPOINT [BUSY_US]]; BUSY_US > 0 spins that long before each echo, a server
// that works as long as a step does but sends nothing more than the echo. A bad argument exits 2
// and an endpoint that cannot be bound 1 (as atcsim-server does), with a line naming it.
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <string>
#include <zmq.hpp>

namespace {

constexpr char kUsage[] =
    "atcsim-echo: a ZeroMQ ROUTER that sends every message straight back (the client bench's\n"
    "baseline).\n"
    "Usage: atcsim-echo [ENDPOINT [BUSY_US]]\n"
    "  ENDPOINT  where to bind (default tcp://127.0.0.1:*); prints 'atcsim-echo ready\n"
    "            endpoint=...' once bound\n"
    "  BUSY_US   microseconds to spin before each echo (default 0)\n";

}  // namespace

int main(int argc, char** argv) {
  if (argc > 1 && (!std::strcmp(argv[1], "--help") || !std::strcmp(argv[1], "-h"))) {
    std::printf("%s", kUsage);
    return 0;
  }
  if (argc > 3 || (argc > 1 && argv[1][0] == '-')) {
    std::fprintf(stderr, "atcsim-echo: unexpected argument '%s' (see --help)\n",
                 argc > 3 ? argv[3] : argv[1]);
    return 2;
  }
  const std::string endpoint = argc > 1 ? argv[1] : "tcp://127.0.0.1:*";
  double busy_us = 0;
  if (argc > 2) {
    char* end = nullptr;
    busy_us = std::strtod(argv[2], &end);
    if (*argv[2] == '\0' || *end != '\0' || !std::isfinite(busy_us) || busy_us < 0 ||
        busy_us > 1e6) {
      std::fprintf(stderr,
                   "atcsim-echo: BUSY_US=%s: must be a number of microseconds in [0, 1e6]\n",
                   argv[2]);
      return 2;
    }
  }
  const auto busy = std::chrono::nanoseconds(static_cast<long long>(busy_us * 1000));
  zmq::context_t context(1);
  zmq::socket_t router(context, zmq::socket_type::router);
  router.set(zmq::sockopt::linger, 0);
  try {
    router.bind(endpoint);
  } catch (const zmq::error_t& e) {
    std::fprintf(stderr, "atcsim-echo: ENDPOINT=%s: cannot bind: %s\n", endpoint.c_str(), e.what());
    return 1;
  }
  std::printf("atcsim-echo ready endpoint=%s\n", router.get(zmq::sockopt::last_endpoint).c_str());
  std::fflush(stdout);
  for (;;) {
    zmq::message_t identity, payload;
    if (!router.recv(identity)) continue;
    if (!identity.more()) continue;
    if (!router.recv(payload)) continue;
    while (payload.more()) {  // only single-payload messages are echoed
      zmq::message_t extra;
      (void)router.recv(extra);
      payload = std::move(extra);
    }
    if (busy.count() > 0) {
      const auto until = std::chrono::steady_clock::now() + busy;
      while (std::chrono::steady_clock::now() < until) {
      }
    }
    router.send(identity, zmq::send_flags::sndmore);
    router.send(payload, zmq::send_flags::none);
  }
}
