#include "server/service/server.h"

#include <sched.h>

#include <vector>
#include <zmq.hpp>

#include "server/service/log.h"

namespace atcsim {
namespace {

double NowSeconds() { return LogNowSeconds(); }

std::string Hex(const std::string& bytes) {
  static const char* kDigits = "0123456789abcdef";
  std::string out;
  for (unsigned char c : bytes) {
    out += kDigits[c >> 4];
    out += kDigits[c & 15];
  }
  return out;
}

}  // namespace

struct Server::Sockets {
  zmq::context_t context{1};
  zmq::socket_t router{context, zmq::socket_type::router};
};

Server::Server(const ServiceOptions& options)
    : sockets_(std::make_unique<Sockets>()), service_(options) {
  // A hard guard far above the reply-with-an-error limit: zmq drops such peers before the
  // message is buffered whole.
  const int64_t hard_limit = static_cast<int64_t>(options.max_request_bytes) * 2 + (1 << 20);
  sockets_->router.set(zmq::sockopt::maxmsgsize, hard_limit);
  sockets_->router.set(zmq::sockopt::linger, 0);
  // Replies to a client that vanished are dropped instead of blocking the loop.
  sockets_->router.set(zmq::sockopt::router_mandatory, 0);
  sockets_->router.set(zmq::sockopt::sndhwm, 10000);
}

Server::~Server() = default;

Status Server::Bind(const std::string& endpoint, std::string* bound) {
  std::string target = endpoint;
  if (target.rfind("tcp://", 0) == 0 && target.size() > 2 &&
      target.compare(target.size() - 2, 2, ":0") == 0) {
    target = target.substr(0, target.size() - 1) + "*";
  }
  try {
    sockets_->router.bind(target);
    *bound = sockets_->router.get(zmq::sockopt::last_endpoint);
  } catch (const zmq::error_t& e) {
    return Status(StatusCode::kInvalidArgument, "--bind=" + endpoint + ": " + e.what());
  }
  return Status::Ok();
}

void Server::Run(const std::atomic<bool>& stop, int poll_ms, int spin_us) {
  zmq::socket_t& router = sockets_->router;
  // A blocking receive with a timeout instead of zmq_poll: one wake-up less per request, which
  // is a measurable share of a loopback round trip (bench/client_bench.py).
  router.set(zmq::sockopt::rcvtimeo, poll_ms);
  double last_reclaim = NowSeconds();
  std::vector<zmq::message_t> frames;
  while (!stop.load()) {
    frames.clear();
    try {
      zmq::message_t frame;
      bool received = false;
      if (spin_us > 0) {
        const double until = NowSeconds() + spin_us * 1e-6;
        do {
          received = router.recv(frame, zmq::recv_flags::dontwait).has_value();
          // Between polls the core goes to any thread that is ready, such as the I/O thread that
          // must read the request off the socket first: a spinner that kept the core delayed it
          // (3.2x the echo with a spinning client on 2 cores; 1.6x with the yield).
          if (!received) sched_yield();
        } while (!received && NowSeconds() < until && !stop.load());
      }
      if (received || router.recv(frame, zmq::recv_flags::none)) {
        frames.push_back(std::move(frame));
        while (frames.back().more()) {
          zmq::message_t more;
          (void)router.recv(more, zmq::recv_flags::none);
          frames.push_back(std::move(more));
        }
      }
    } catch (const zmq::error_t& e) {
      if (e.num() != EINTR) {  // a signal: the loop condition decides
        LogUnlimitedF("atcsim-server: receive failed: %s", e.what());
        break;
      }
      frames.clear();
    }
    const double now = NowSeconds();
    ServerLog().Flush(now);
    if (now - last_reclaim >= 1.0) {
      const int reclaimed = service_.ReclaimIdle(now);
      if (reclaimed > 0) LogF("atcsim-server: reclaimed %d idle pool(s)", reclaimed);
      last_reclaim = now;
    }
    if (frames.empty()) continue;
    const std::string identity = frames[0].to_string();
    const std::string* reply;
    if (frames.size() != 2) {
      // A DEALER sends exactly one payload frame; anything else is not our protocol.
      LogF("atcsim-server: client %s sent %zu frames, expected 1; refused", Hex(identity).c_str(),
           frames.size() - 1);
      reply = &service_.ErrorResponse(
          0, Status(StatusCode::kProtocol,
                    "expected one frame per request, got " + std::to_string(frames.size() - 1)));
    } else {
      reply = &service_.Handle(identity, frames[1].data(), frames[1].size(), now);
    }
    const double send_start = NowSeconds();
    try {
      // The pieces point into the pool's result, which the next Handle may overwrite: each is
      // copied into its frame's message here, before anything else runs.
      const std::vector<TensorFrame>& pieces = service_.reply_frames();
      const auto more = zmq::send_flags::sndmore | zmq::send_flags::dontwait;
      router.send(zmq::buffer(identity), more);
      router.send(zmq::buffer(*reply), pieces.empty() ? zmq::send_flags::dontwait : more);
      for (size_t first = 0; first < pieces.size();) {
        size_t last = first;  // the pieces [first, last] make one frame
        while (last + 1 < pieces.size() && pieces[last + 1].frame == pieces[first].frame) ++last;
        zmq::message_t frame(pieces[last].offset + pieces[last].size);
        WriteFramePieces(&pieces[first], &pieces[last] + 1, static_cast<char*>(frame.data()));
        first = last + 1;
        router.send(frame, first < pieces.size() ? more : zmq::send_flags::dontwait);
      }
    } catch (const zmq::error_t& e) {
      LogF("atcsim-server: reply to %s dropped: %s", Hex(identity).c_str(), e.what());
    }
    service_.AddSendSeconds(NowSeconds() - send_start);
  }
  ServerLog().FlushUnlimited();
}

}  // namespace atcsim
