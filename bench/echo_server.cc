// atcsim-echo: a ROUTER that sends every message straight back. The client benchmark measures
// the raw ZeroMQ round trip against it to see what the protocol and the simulation add.
// Usage: atcsim-echo [ENDPOINT [BUSY_US]]; BUSY_US > 0 spins that long before each echo, a server
// that works as long as a step does but sends nothing more than the echo.
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <string>
#include <zmq.hpp>

int main(int argc, char** argv) {
  std::string endpoint = argc > 1 ? argv[1] : "tcp://127.0.0.1:*";
  const auto busy = std::chrono::nanoseconds(
      static_cast<long long>((argc > 2 ? std::atof(argv[2]) : 0.0) * 1000));
  zmq::context_t context(1);
  zmq::socket_t router(context, zmq::socket_type::router);
  router.set(zmq::sockopt::linger, 0);
  router.bind(endpoint);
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
