// The ZeroMQ front end: one ROUTER socket, one request at a time handed to the Service, idle
// pools reclaimed between requests, and a clean stop on request (SIGINT/SIGTERM in main.cc).
#ifndef ATCSIM_SERVER_SERVICE_SERVER_H_
#define ATCSIM_SERVER_SERVICE_SERVER_H_

#include <atomic>
#include <memory>
#include <set>
#include <string>
#include <thread>

#include "server/service/curve.h"
#include "server/service/service.h"

namespace atcsim {

// Owns the socket and the service.
class Server {
 public:
  // Prepares a server; nothing is bound yet.
  explicit Server(const ServiceOptions& options);
  ~Server();

  // Turns CURVE on, before Bind: the socket serves with `keys`' secret key, and a ZAP handler
  // admits only clients whose public key is in `authorized` (32 bytes each); any other is
  // refused at the handshake, before it can send a request, and logged.
  Status EnableCurve(const CurveKeys& keys, std::set<std::string> authorized);

  // Binds the ROUTER socket. "tcp://host:0" asks for an ephemeral port, as does "tcp://host:*".
  // On success `bound` holds the endpoint actually bound.
  Status Bind(const std::string& endpoint, std::string* bound);

  // Serves until `stop` becomes true (checked at least every poll_ms milliseconds), then answers
  // the requests still arriving until none has come for 100 ms (at most a second), and gives
  // their replies a second to leave.
  void Run(const std::atomic<bool>& stop, int poll_ms = 100);

 private:
  struct Sockets;
  std::unique_ptr<Sockets> sockets_;
  Service service_;
  const uint64_t max_unsent_reply_bytes_;
  std::thread zap_thread_;  // the ZAP handler, with CURVE on
  std::atomic<bool> zap_stop_{false};
};

}  // namespace atcsim

#endif  // ATCSIM_SERVER_SERVICE_SERVER_H_
