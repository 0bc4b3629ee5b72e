#include "server/service/server.h"

#include <algorithm>
#include <atomic>
#include <cstdlib>
#include <cstring>
#include <future>
#include <iterator>
#include <memory>
#include <new>
#include <string>
#include <unordered_map>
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

// Every reply frame is a message of our own whose bytes count against its client until ZeroMQ
// frees it: once its I/O thread has handed them all to the kernel, or dropped them with the peer.
// The hint carries the counter and the size.
struct Counted {
  std::atomic<int64_t>* unsent;
  size_t size;
};

void FreeCounted(void* data, void* hint) {
  const Counted counted = *static_cast<Counted*>(hint);
  delete static_cast<Counted*>(hint);
  FreeReplyBlob(data);
  // The callback's last touch of the counter: the serve loop erases a counter it sees at zero.
  counted.unsent->fetch_sub(static_cast<int64_t>(counted.size), std::memory_order_release);
}

// Sends `block` (one the service handed over with TakeReplyBlob, or malloc's) without a copy; the
// message owns it from here, even if this throws.
zmq::message_t CountedMessage(void* block, size_t size, std::atomic<int64_t>* unsent) {
  Counted* counted = new (std::nothrow) Counted{unsent, size};
  if (counted == nullptr) {
    FreeReplyBlob(block);
    throw std::bad_alloc();
  }
  unsent->fetch_add(static_cast<int64_t>(size), std::memory_order_relaxed);
  try {
    return zmq::message_t(block, size, &FreeCounted, counted);
  } catch (...) {
    FreeCounted(block, counted);
    throw;
  }
}

// A new counted message of `size` bytes for the caller to fill.
zmq::message_t CountedMessage(size_t size, std::atomic<int64_t>* unsent) {
  void* block = std::malloc(size > 0 ? size : 1);
  if (block == nullptr) throw std::bad_alloc();
  return CountedMessage(block, size, unsent);
}

}  // namespace

struct Server::Sockets {
  // One client's replies that ZeroMQ still holds.
  struct Replies {
    std::atomic<int64_t> unsent{0};  // bytes; the free callbacks count them down
    bool over_cap = false;           // logged as over --max-unsent-reply-bytes
  };
  // Per client. Declared before the context, whose end frees the messages still queued, so the
  // counters outlive them.
  std::unordered_map<std::string, std::unique_ptr<Replies>> replies;
  zmq::context_t context{1};
  zmq::socket_t router;

  Sockets() : router(context, zmq::socket_type::router) {}

  // The client's entry, made on first use.
  Replies* For(const std::string& identity) {
    std::unique_ptr<Replies>& entry = replies[identity];
    if (!entry) entry = std::make_unique<Replies>();
    return entry.get();
  }
  // Bytes of the client's replies still held (0 for a client without an entry). Logs the client
  // once each time it goes over `cap`, since the refusals themselves are only replies.
  uint64_t UnsentBytes(const std::string& identity, uint64_t cap) {
    auto it = replies.find(identity);
    if (it == replies.end()) return 0;
    Replies& entry = *it->second;
    const uint64_t unsent =
        static_cast<uint64_t>(std::max<int64_t>(0, entry.unsent.load(std::memory_order_acquire)));
    if ((unsent > cap) != entry.over_cap) {
      entry.over_cap = unsent > cap;
      if (entry.over_cap) {
        LogF(
            "atcsim-server: client %s has %llu bytes of replies unsent, over "
            "--max-unsent-reply-bytes=%llu: its steps and resets are refused until it reads them",
            Hex(identity).c_str(), static_cast<unsigned long long>(unsent),
            static_cast<unsigned long long>(cap));
      }
    }
    return unsent;
  }
  // Drops the entries at zero: no message of theirs is left for a callback to touch.
  void ForgetSent() {
    for (auto it = replies.begin(); it != replies.end();) {
      it = it->second->unsent.load(std::memory_order_acquire) == 0 ? replies.erase(it)
                                                                   : std::next(it);
    }
  }
};

Server::Server(const ServiceOptions& options)
    : sockets_(std::make_unique<Sockets>()),
      service_(options),
      max_unsent_reply_bytes_(options.max_unsent_reply_bytes) {
  // A hard guard far above the reply-with-an-error limit: zmq drops such peers before the
  // message is buffered whole.
  const int64_t hard_limit = static_cast<int64_t>(options.max_request_bytes) * 2 + (1 << 20);
  sockets_->router.set(zmq::sockopt::maxmsgsize, hard_limit);
  sockets_->router.set(zmq::sockopt::linger, 0);
  // Replies to a client that vanished are dropped instead of blocking the loop.
  sockets_->router.set(zmq::sockopt::router_mandatory, 0);
  sockets_->router.set(zmq::sockopt::sndhwm, 10000);
  // Requests are handled one at a time, so a short queue keeps the loop busy; an unbounded one
  // (ZeroMQ's default is 1 000 messages a peer, each up to the hard limit above) let one client
  // park gigabytes of requests in the server.
  sockets_->router.set(zmq::sockopt::rcvhwm, options.max_queued_requests);
}

Server::~Server() {
  zap_stop_.store(true);
  if (zap_thread_.joinable()) zap_thread_.join();  // before the context it uses ends
}

namespace {

// Answers ZAP requests (RFC 27) until `stop`: CURVE clients whose public key is authorised get
// 200, all others 400. The socket is bound before `bound` is set, so no handshake can come first.
void ServeZap(zmq::context_t& context, const std::set<std::string>& authorized,
              const std::atomic<bool>& stop, std::promise<void>& bound) {
  zmq::socket_t zap(context, zmq::socket_type::rep);
  zap.set(zmq::sockopt::linger, 0);
  zap.set(zmq::sockopt::rcvtimeo, 100);
  zap.bind("inproc://zeromq.zap.01");
  bound.set_value();
  while (!stop.load()) {
    std::vector<zmq::message_t> frames;
    try {
      zmq::message_t frame;
      if (!zap.recv(frame, zmq::recv_flags::none)) continue;
      frames.push_back(std::move(frame));
      while (frames.back().more()) {
        zmq::message_t more;
        (void)zap.recv(more, zmq::recv_flags::none);
        frames.push_back(std::move(more));
      }
    } catch (const zmq::error_t&) {
      continue;  // EINTR: the loop condition decides
    }
    // version, request id, domain, address, routing id, mechanism, credentials...
    const bool well_formed = frames.size() >= 6;
    const std::string mechanism = well_formed ? frames[5].to_string() : "";
    const std::string key = frames.size() >= 7 ? frames[6].to_string() : "";
    const bool admitted = mechanism == "CURVE" && authorized.count(key) > 0;
    if (!admitted) {
      LogF("atcsim-server: refused a %s client from %s: %s",
           mechanism.empty() ? "malformed" : mechanism.c_str(),
           well_formed ? frames[3].to_string().c_str() : "?",
           mechanism == "CURVE" ? ("unknown key " + CurveKeyText(key)).c_str()
                                : "not a CURVE client");
    }
    const std::string request_id = frames.size() >= 2 ? frames[1].to_string() : "";
    const std::string user = admitted ? CurveKeyText(key) : "";
    const std::string reply[] = {
        "1.0", request_id, admitted ? "200" : "400", admitted ? "OK" : "unknown client key",
        user,  ""};
    try {
      for (size_t i = 0; i < 6; ++i) {
        zap.send(zmq::buffer(reply[i]), i < 5 ? zmq::send_flags::sndmore : zmq::send_flags::none);
      }
    } catch (const zmq::error_t&) {
    }
  }
}

}  // namespace

Status Server::EnableCurve(const CurveKeys& keys, std::set<std::string> authorized) {
  if (keys.secret_key.size() != 32) {
    return Status(StatusCode::kInvalidArgument, "CURVE needs the server's secret key");
  }
  auto bound = std::make_shared<std::promise<void>>();
  std::future<void> ready = bound->get_future();
  zap_thread_ = std::thread([this, authorized = std::move(authorized), bound] {
    ServeZap(sockets_->context, authorized, zap_stop_, *bound);
  });
  ready.wait();
  sockets_->router.set(zmq::sockopt::curve_server, true);
  sockets_->router.set(zmq::sockopt::curve_secretkey, keys.secret_key);
  // The ZAP domain is what libzmq hands the handler; with CURVE it consults a handler anyway.
  sockets_->router.set(zmq::sockopt::zap_domain, "atcsim");
  return Status::Ok();
}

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

void Server::Run(const std::atomic<bool>& stop, int poll_ms) {
  zmq::socket_t& router = sockets_->router;
  // A blocking receive with a timeout instead of zmq_poll: one wake-up less per request, which
  // is a measurable share of a loopback round trip.
  router.set(zmq::sockopt::rcvtimeo, poll_ms);
  double last_reclaim = NowSeconds();
  std::vector<zmq::message_t> frames;
  // Once stopped, requests still arrive and are answered until none has come for a short quiet
  // spell (a request already sent may still be in transit), for at most kDrainSeconds; then
  // the replies get as long again to leave when the socket closes.
  constexpr double kDrainSeconds = 1.0;
  constexpr int kQuietMs = 100;
  double drain_until = 0;
  while (true) {
    if (drain_until == 0 && stop.load()) {
      drain_until = NowSeconds() + kDrainSeconds;
      router.set(zmq::sockopt::rcvtimeo, kQuietMs);
    }
    frames.clear();
    try {
      zmq::message_t frame;
      if (router.recv(frame, zmq::recv_flags::none)) {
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
      sockets_->ForgetSent();
      last_reclaim = now;
    }
    if (frames.empty()) {
      if (drain_until != 0) break;  // quiet: nothing left in flight
      continue;
    }
    if (drain_until != 0 && now > drain_until) break;
    const std::string identity = frames[0].to_string();
    const std::string* reply;
    if (frames.size() != 2 && frames.size() != 3) {
      // A DEALER sends a request as one or two frames; anything else is not our protocol.
      LogF("atcsim-server: client %s sent %zu frames, expected 1 or 2; refused",
           Hex(identity).c_str(), frames.size() - 1);
      reply = &service_.ErrorResponse(
          0, Status(StatusCode::kProtocol, "expected a request of one or two frames, got " +
                                               std::to_string(frames.size() - 1)));
    } else {
      const FrameBytes header{frames[1].data(), frames[1].size()};
      const FrameBytes payload =
          frames.size() == 3 ? FrameBytes{frames[2].data(), frames[2].size()} : FrameBytes{};
      reply = &service_.Handle(identity, header, frames.size() == 3 ? &payload : nullptr, now,
                               sockets_->UnsentBytes(identity, max_unsent_reply_bytes_));
    }
    const double send_start = NowSeconds();
    try {
      // The blob is handed over whole, so it is never copied; the header is small.
      size_t blob_bytes = 0;
      void* blob = service_.TakeReplyBlob(&blob_bytes);
      std::unique_ptr<void, void (*)(void*)> owned(blob, FreeReplyBlob);
      const auto more = zmq::send_flags::sndmore | zmq::send_flags::dontwait;
      std::atomic<int64_t>* unsent = &sockets_->For(identity)->unsent;
      router.send(zmq::buffer(identity), more);
      zmq::message_t head = CountedMessage(reply->size(), unsent);
      std::memcpy(head.data(), reply->data(), reply->size());
      router.send(head, blob == nullptr ? zmq::send_flags::dontwait : more);
      if (blob != nullptr) {
        zmq::message_t frame = CountedMessage(owned.release(), blob_bytes, unsent);
        router.send(frame, zmq::send_flags::dontwait);
      }
    } catch (const zmq::error_t& e) {
      LogF("atcsim-server: reply to %s dropped: %s", Hex(identity).c_str(), e.what());
    }
    service_.AddSendSeconds(NowSeconds() - send_start);
  }
  router.set(zmq::sockopt::linger, static_cast<int>(kDrainSeconds * 1000));
  ServerLog().FlushUnlimited();
}

}  // namespace atcsim
