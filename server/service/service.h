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

#include "atcsim/v1/atcsim.pb.h"
#include "server/pool/pool.h"
#include "server/pool/thread_pool.h"
#include "server/service/codec.h"
#include "server/service/shared_memory.h"

namespace atcsim {

// The most reply slots one pool may have.
inline constexpr uint32_t kMaxSharedMemorySlots = 64;

// The wire protocol version this build speaks.
inline constexpr uint32_t kProtocolVersion = 1;
// The server's version string.
inline constexpr const char* kServerVersion = "atcsim 0.1.0";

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

// Serves requests from many clients, each identified by an opaque id (the ROUTER identity).
class Service {
 public:
  // Starts the worker threads.
  explicit Service(const ServiceOptions& options);
  ~Service();

  // Handles one request payload from `client` at time `now_s` (seconds, any monotonic origin)
  // and returns the serialised Response, valid until the next call. Never throws; bad input
  // yields an error status and leaves every pool as it was. `unsent_reply_bytes`: how much of
  // this client's earlier replies the caller still holds; over the option's cap, steps and
  // resets (whose replies are the big ones) are refused with RESOURCE_EXHAUSTED.
  const std::string& Handle(const std::string& client, const void* data, size_t size, double now_s,
                            uint64_t unsent_reply_bytes = 0);

  // Builds the serialised error response for a payload that could not be read at all; valid
  // until the next call.
  const std::string& ErrorResponse(uint64_t request_id, const Status& status);

  // The out-of-band tensor bytes of the last reply, in frame and offset order (empty unless it
  // was a batch of a tensor_frames or packed_tensors pool); valid until the next call.
  const std::vector<TensorFrame>& reply_frames() const { return reply_frames_; }

  // The block that already holds frame `frame` of the last reply whole (its pieces in
  // reply_frames() point into it), for a zero-copy send: the caller owns it from here, frees it
  // with FreeFloatBlock, and gets its length in *bytes. Null where the caller must assemble the
  // frame from the pieces.
  void* TakeFrameBlock(uint32_t frame, size_t* bytes);

  // Adds time the caller spent sending a reply to the stats' send_s.
  void AddSendSeconds(double seconds) { send_s_ += seconds; }

  // Closes pools not used for longer than the idle timeout; returns how many.
  int ReclaimIdle(double now_s);

  // Number of live pools (all clients).
  size_t num_pools() const { return pools_.size(); }
  // The options in force.
  const ServiceOptions& options() const { return options_; }

 private:
  // The wire bytes of a kPacked batch reply that do not change from one step of the same env
  // ids to the next: the Batch's fields before its episodes (env ids and the tensors' dtypes,
  // shapes and offsets up to autoreset) and after them up to the packed blob's bytes (state,
  // present and the blob's tag and length).
  struct ReplyTemplate {
    std::vector<uint32_t> env_ids;  // empty: not made yet
    std::string before_episodes, after_episodes;
  };
  struct PoolEntry {
    std::string owner;
    std::unique_ptr<Pool> pool;
    double last_used_s = 0;
    BatchResult result;                           // reused output buffers
    TensorLayout layout = TensorLayout::kInline;  // how its batches' tensors travel
    std::unique_ptr<SharedMemory> shared;         // its reply slots, if it was made with some
    uint32_t slots = 0;
    size_t slot_bytes = 0;
    // kPacked: the templates of its last two sets of env ids, the latest first (SpliceBatch).
    // Two, for a learner that steps two halves of its envs in turn.
    ReplyTemplate reply_templates[2];
  };

  Status Dispatch(const std::string& client, const v1::Request& request, double now_s,
                  v1::Response* response);
  Status HandleMake(const std::string& client, const v1::MakeRequest& req, double now_s,
                    v1::MakeResponse* out);
  Status FindPool(const std::string& client, uint64_t pool_id, PoolEntry** entry);
  // Removes a pool and returns its envs and aircraft to the caps; returns the next entry.
  std::map<uint64_t, PoolEntry>::iterator ErasePool(std::map<uint64_t, PoolEntry>::iterator it);
  void FillStats(v1::StatsResponse* out, double now_s) const;
  // Steps envs `env_ids` (empty: all) of the client's pool and fills the reply, from a request
  // read by ReadStepRequest or by protobuf alike.
  Status Step(const std::string& client, uint64_t pool_id, const std::vector<uint32_t>& env_ids,
              const ActionsView& actions, std::optional<uint32_t> reply_slot, double now_s);
  // The reply slot a request names, if any.
  static std::optional<uint32_t> ReplySlotOf(const v1::Request& request);
  // The reply slot `slot` in the pool's shared memory (CheckReplySlot passed); null for none.
  static char* ReplySlot(std::optional<uint32_t> slot, PoolEntry& entry);
  // Checks a request's reply slot (none, or one of the pool's) before the pool changes.
  Status CheckReplySlot(std::optional<uint32_t> slot, const PoolEntry& entry) const;
  // Fills batch_ and lends it to response_ (the response Dispatch fills) as the reset or step
  // body; with a reply slot (CheckReplySlot passed), the packed blob goes there. A packed blob
  // small enough for the message skips both: SpliceBatch writes the whole reply.
  void ReplyBatch(PoolEntry& entry, bool reset, std::optional<uint32_t> reply_slot);
  // Writes a kPacked batch reply whose blob travels in the message straight into serialized_,
  // from the pool's template and result, where protobuf would fill, walk and serialise a
  // dozen messages: the same bytes (a test checks). False where it does not apply: a blob of
  // kTensorFrameMinBytes or more, which goes in a frame.
  bool SpliceBatch(PoolEntry& entry, bool reset);
  // Where the reply's first frame starts with the observations and their block has room for
  // the rest of it, writes the rest there and moves the block to reply_block_ (the pool
  // allocates a new one at its next call): a big reply is then not copied into a frame.
  void KeepFrameInObsBlock(BatchResult* result);
  // Takes batch_ back from response_, which must never free it.
  void DetachBatch();

  const ServiceOptions options_;
  ThreadPool threads_;
  std::map<uint64_t, PoolEntry> pools_;
  uint64_t next_pool_id_ = 1;
  uint64_t total_envs_ = 0, total_aircraft_ = 0, total_shared_bytes_ = 0;
  uint64_t requests_ = 0, errors_ = 0, env_steps_ = 0, agent_steps_ = 0, reclaimed_ = 0;
  double start_s_ = -1;
  double handle_s_ = 0, send_s_ = 0;  // StatsResponse.handle_s / send_s
  // Reused across requests. Clear() frees oneof bodies and submessages, so batch replies are
  // built in batch_, which keeps its tensors' buffers: steady-state stepping does not allocate
  // (and page-fault) a fresh multi-100 KB response each time. Requests are parsed into an arena
  // reset before each one; its first block is kept, so a request's messages take no malloc.
  static constexpr size_t kRequestArenaBytes = 64 << 10;
  std::unique_ptr<char[]> request_block_;
  google::protobuf::Arena request_arena_;
  v1::Response response_;
  v1::Batch batch_;  // the body of every reset and step reply, lent to response_
  std::string serialized_;
  bool spliced_ = false;                // serialized_ holds the reply already (SpliceBatch)
  std::string episodes_bytes_;          // SpliceBatch's scratch: the reply's episodes
  v1::EpisodeMetrics episode_scratch_;  // and each of them
  std::vector<TensorFrame> reply_frames_;
  struct FreeBlock {
    void operator()(void* block) const { FreeFloatBlock(block); }
  };
  std::unique_ptr<void, FreeBlock> reply_block_;  // see TakeFrameBlock
  uint32_t reply_block_frame_ = 0;
  size_t reply_block_bytes_ = 0;
  std::vector<float> actions_;  // the step being decoded
  StepRequestView step_;        // the step ReadStepRequest read, if it read one
};

}  // namespace atcsim

#endif  // ATCSIM_SERVER_SERVICE_SERVICE_H_
