// atcsim-echo: a ROUTER that sends every message straight back. The client benchmark measures
// the raw ZeroMQ round trip against it to see what the protocol and the simulation add.
#include <cstdio>
#include <string>
#include <zmq.hpp>

int main(int argc, char** argv) {
  std::string endpoint = argc > 1 ? argv[1] : "tcp://127.0.0.1:*";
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
    router.send(identity, zmq::send_flags::sndmore);
    router.send(payload, zmq::send_flags::none);
  }
}
