// The request handler: decodes one request, checks it against the caps, runs it on the pools and
// encodes the response. No sockets here (server.h owns them), so tests drive it directly.
#ifndef ATCSIM_SERVER_SERVICE_SERVICE_H_
#define ATCSIM_SERVER_SERVICE_SERVICE_H_

#include <google/protobuf/arena.h>

#include <cstdint>
#include <map>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "atcsim/v2/atcsim.pb.h"
#include "server/pool/pool.h"
#include "server/pool/thread_pool.h"
#include "server/service/codec.h"
#include "server/service/shared_memory.h"

namespace atcsim {

// The most reply slots one pool may have.
inline constexpr uint32_t kMaxSharedMemorySlots = 64;

// The wire protocol version this build speaks.
inline constexpr uint32_t kProtocolVersion = 2;
// The server's version string.
inline constexpr const char* kServerVersion = "atcsim 0.2.0";

// Limits and resources of a service; every cap is a flag of atcsim-server.
struct ServiceOptions {
  int threads = 1;  // worker threads stepping a batch
  uint32_t max_envs_per_pool = 4096;
  uint64_t max_total_envs = 65536;          // over all pools of all clients
  uint32_t max_aircraft = 1000;             // per env
  uint64_t max_total_aircraft = 4'000'000;  // envs x aircraft over all pools
  uint32_t max_pools_per_client = 256;
  uint64_t max_request_bytes = 64ull << 20;
  double idle_timeout_s = 600;  // a pool untouched this long is reclaimed
  // Bytes of one client's replies that the server may still hold unsent (the client is not
  // reading them) before its step and reset requests are refused.
  uint64_t max_unsent_reply_bytes = 512ull << 20;
  // Requests of one client that the socket queues in the server; while that many wait, ZeroMQ
  // stops reading the client's connection, so the rest wait in the client (none are lost).
  int max_queued_requests = 16;
  // Bytes of shared-memory reply slots over all pools (MakeRequest.shared_memory_slots).
  uint64_t max_shared_memory_bytes = 1ull << 30;
  // How the names of those objects start (a '/' then no other '/').
  std::string shared_memory_prefix = "/atcsim";
};

// The bytes of one ZeroMQ frame of a request.
struct FrameBytes {
  const void* data = nullptr;
  size_t size = 0;
};

// Frees a reply's second frame, as Service::TakeReplyBlob hands it over.
void FreeReplyBlob(void* blob);

// Serves requests from many clients, each identified by an opaque id (the ROUTER identity).
class Service {
 public:
  // Starts the worker threads.
  explicit Service(const ServiceOptions& options);
  ~Service();

  // Handles one request from `client` at time `now_s` (seconds, any monotonic origin): its
  // first frame and, where it had one, its second (`payload`, null for none; a step's actions).
  // Returns the serialised Response, valid until the next call; TakeReplyBlob then gives the
  // reply's second frame, if it has one. Never throws; bad input yields an error status and
  // leaves every pool as it was. `unsent_reply_bytes`: how much of this client's earlier
  // replies the caller still holds; over the option's cap, steps and resets (whose replies are
  // the big ones) are refused with RESOURCE_EXHAUSTED.
  const std::string& Handle(const std::string& client, FrameBytes header, const FrameBytes* payload,
                            double now_s, uint64_t unsent_reply_bytes = 0);

  // Builds the serialised error response for a request that could not be read at all; valid
  // until the next call. The reply has no second frame.
  const std::string& ErrorResponse(uint64_t request_id, const Status& status);

  // The last reply's second frame (a batch's blob, a policy's actions), or null where it has
  // none (an error, a blob in shared memory, a reply without arrays). The caller owns the block
  // from here, frees it with FreeReplyBlob, and gets its length in *bytes.
  void* TakeReplyBlob(size_t* bytes);

  // Adds time the caller spent sending a reply to the stats' send_s.
  void AddSendSeconds(double seconds) { send_s_ += seconds; }

  // Closes pools not used for longer than the idle timeout; returns how many.
  int ReclaimIdle(double now_s);

  // Number of live pools (all clients).
  size_t num_pools() const { return pools_.size(); }
  // The options in force.
  const ServiceOptions& options() const { return options_; }

 private:
  struct PoolEntry {
    std::string owner;
    std::unique_ptr<Pool> pool;
    double last_used_s = 0;
    std::vector<FinishedEpisode> episodes;  // the last step's, reused
    std::unique_ptr<SharedMemory> shared;   // its reply slots, if it was made with some
    uint32_t slots = 0;
    size_t slot_bytes = 0;
  };
  struct FreeBlob {
    void operator()(void* blob) const { FreeReplyBlob(blob); }
  };

  Status Dispatch(const std::string& client, const v2::Request& request, const FrameBytes* payload,
                  double now_s, v2::Response* response);
  Status HandleMake(const std::string& client, const v2::MakeRequest& req, double now_s,
                    v2::MakeResponse* out);
  Status HandleReset(const std::string& client, const v2::ResetRequest& req,
                     std::optional<uint32_t> reply_slot, double now_s, v2::Batch* out);
  Status HandleStep(const std::string& client, const v2::StepRequest& req,
                    const FrameBytes& actions, std::optional<uint32_t> reply_slot, double now_s,
                    v2::Batch* out);
  Status HandleSetState(const std::string& client, const v2::SetStateRequest& req,
                        std::optional<uint32_t> reply_slot, double now_s, v2::Batch* out);
  Status HandlePolicy(const std::string& client, const v2::PolicyRequest& req, double now_s,
                      v2::PolicyResponse* out);
  Status FindPool(const std::string& client, uint64_t pool_id, PoolEntry** entry);
  // Removes a pool and returns its envs and aircraft to the caps; returns the next entry.
  std::map<uint64_t, PoolEntry>::iterator ErasePool(std::map<uint64_t, PoolEntry>::iterator it);
  void FillStats(v2::StatsResponse* out, double now_s) const;
  // Checks a request's reply slot (none, or one of the pool's) before the pool changes.
  Status CheckReplySlot(std::optional<uint32_t> slot, const PoolEntry& entry) const;
  // Where a batch of `envs` envs of the pool goes: its reply slot, or a new reply blob (the
  // reply's second frame); the view has the blob's gaps zeroed.
  BatchView BlobFor(PoolEntry& entry, std::optional<uint32_t> slot, size_t envs);
  // Fills the reply's batch header once the pool has written the blob.
  void FinishBatch(PoolEntry& entry, std::optional<uint32_t> slot, size_t envs,
                   const std::vector<FinishedEpisode>& episodes, v2::Batch* out);
  // A new reply blob of `bytes` bytes, owned by reply_blob_.
  char* NewReplyBlob(size_t bytes);

  const ServiceOptions options_;
  ThreadPool threads_;
  std::map<uint64_t, PoolEntry> pools_;
  uint64_t next_pool_id_ = 1;
  uint64_t total_envs_ = 0, total_aircraft_ = 0, total_shared_bytes_ = 0;
  uint64_t requests_ = 0, errors_ = 0, env_steps_ = 0, agent_steps_ = 0, reclaimed_ = 0;
  double start_s_ = -1;
  double handle_s_ = 0, send_s_ = 0;  // StatsResponse.handle_s / send_s
  // A request and its response are made in an arena reset before each request; its first block
  // is kept, so their messages take no malloc.
  static constexpr size_t kArenaBytes = 64 << 10;
  std::unique_ptr<char[]> arena_block_;
  google::protobuf::Arena arena_;
  v2::Response error_response_;  // ErrorResponse's, outside the arena
  std::string serialized_;
  std::unique_ptr<void, FreeBlob> reply_blob_;  // see TakeReplyBlob
  size_t reply_blob_bytes_ = 0;
  std::vector<float> actions_;  // the step being decoded, or the policy's actions
  std::vector<FinishedEpisode> no_episodes_;
};

}  // namespace atcsim

#endif  // ATCSIM_SERVER_SERVICE_SERVICE_H_
