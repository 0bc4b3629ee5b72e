#include "server/service/service.h"

#include <chrono>
#include <limits>
#include <utility>

#include "server/service/codec.h"

namespace atcsim {

namespace {

google::protobuf::ArenaOptions RequestArenaOptions(char* block, size_t size) {
  google::protobuf::ArenaOptions options;
  options.initial_block = block;
  options.initial_block_size = size;
  return options;
}

// Adds the seconds from its construction to its destruction to a total: every return of
// Service::Handle is timed, errors included.
class ScopedSeconds {
 public:
  explicit ScopedSeconds(double* total) : total_(total), start_(Clock::now()) {}
  ~ScopedSeconds() { *total_ += std::chrono::duration<double>(Clock::now() - start_).count(); }

 private:
  using Clock = std::chrono::steady_clock;
  double* total_;
  Clock::time_point start_;
};

// For the length of one reset or step naming a reply slot, the pool writes the observations
// straight into the slot, where the packed blob starts with them: the blob is then not copied.
class ObsInReplySlot {
 public:
  ObsInReplySlot(FloatArray* obs, char* slot, size_t bytes) : obs_(slot ? obs : nullptr) {
    if (obs_) obs_->Borrow(slot, bytes);
  }
  ~ObsInReplySlot() {
    if (obs_) obs_->EndBorrow();
  }
  ObsInReplySlot(const ObsInReplySlot&) = delete;
  ObsInReplySlot& operator=(const ObsInReplySlot&) = delete;

 private:
  FloatArray* obs_;
};

}  // namespace

Service::Service(const ServiceOptions& options)
    : options_(options),
      threads_(std::max(1, options.threads)),
      request_block_(new char[kRequestArenaBytes]),
      request_arena_(RequestArenaOptions(request_block_.get(), kRequestArenaBytes)) {}

Service::~Service() { DetachBatch(); }

void Service::DetachBatch() {
  if (response_.has_step()) (void)response_.unsafe_arena_release_step();
  if (response_.has_reset()) (void)response_.unsafe_arena_release_reset();
}

std::optional<uint32_t> Service::ReplySlotOf(const v1::Request& request) {
  if (!request.has_reply_slot()) return std::nullopt;
  return request.reply_slot();
}

Status Service::CheckReplySlot(std::optional<uint32_t> slot, const PoolEntry& entry) const {
  if (!slot) return Status::Ok();
  if (entry.slots == 0) {
    return InvalidField("reply_slot", *slot, "this pool was made without shared_memory_slots");
  }
  if (*slot >= entry.slots) {
    return InvalidField("reply_slot", *slot,
                        "must be below the pool's " + std::to_string(entry.slots) + " slots");
  }
  return Status::Ok();
}

char* Service::ReplySlot(std::optional<uint32_t> slot, PoolEntry& entry) {
  if (!slot) return nullptr;
  return entry.shared->data() + size_t{*slot} * entry.slot_bytes;
}

void Service::ReplyBatch(PoolEntry& entry, bool reset, std::optional<uint32_t> reply_slot) {
  if (!reply_slot && entry.layout == TensorLayout::kPacked && SpliceBatch(entry, reset)) return;
  ClearBatchKeepingBuffers(&batch_);
  if (char* slot = ReplySlot(reply_slot, entry)) {
    BatchToProto(entry.result, entry.pool->spec(), &batch_, TensorLayout::kShared, &reply_frames_);
    // The observations are there already (ObsInReplySlot): WriteFramePieces skips them.
    WriteFramePieces(reply_frames_.data(), reply_frames_.data() + reply_frames_.size(), slot);
    reply_frames_.clear();
    batch_.set_shared_slot(*reply_slot);
    // The client maps the object before it names a slot, so the name has served its purpose:
    // without it, a server that dies leaves nothing behind in /dev/shm.
    entry.shared->Unlink();
  } else {
    BatchToProto(entry.result, entry.pool->spec(), &batch_, entry.layout, &reply_frames_);
    KeepFrameInObsBlock(&entry.result);
  }
  if (reset) {
    response_.unsafe_arena_set_allocated_reset(&batch_);
  } else {
    response_.unsafe_arena_set_allocated_step(&batch_);
  }
}

bool Service::SpliceBatch(PoolEntry& entry, bool reset) {
  const BatchResult& result = entry.result;
  const EnvSpec& spec = entry.pool->spec();
  PackedBlobPieces(result, spec, &reply_frames_);
  const size_t blob_bytes =
      reply_frames_.empty() ? 0 : reply_frames_.back().offset + reply_frames_.back().size;
  if (blob_bytes == 0 || blob_bytes >= kTensorFrameMinBytes) {  // a frame's: protobuf's path
    reply_frames_.clear();
    return false;
  }
  ReplyTemplate* templates = entry.reply_templates;
  if (templates[0].env_ids != result.env_ids) {
    std::swap(templates[0], templates[1]);
  }
  ReplyTemplate& t = templates[0];
  if (t.env_ids != result.env_ids) {
    // Made by protobuf: the bytes of a kShared batch (the tensors' offsets, no frames and no
    // blob), split around the episodes (field 8, between autoreset and state).
    v1::Batch before;
    std::vector<TensorFrame> pieces;
    BatchToProto(result, spec, &before, TensorLayout::kShared, &pieces);
    before.clear_episodes();
    v1::Batch after;
    if (before.has_state()) after.mutable_state()->Swap(before.mutable_state());
    after.mutable_present()->Swap(before.mutable_present());
    before.clear_state();
    before.clear_present();
    t.env_ids = result.env_ids;
    t.before_episodes = before.SerializeAsString();
    t.after_episodes = after.SerializeAsString();
    AppendTag(v1::Batch::kPackedFieldNumber, kWireLengthDelimited, &t.after_episodes);
    AppendVarint(blob_bytes, &t.after_episodes);
  }
  episodes_bytes_.clear();
  AppendEpisodes(result.episodes, &episode_scratch_, &episodes_bytes_);
  const size_t batch_bytes =
      t.before_episodes.size() + episodes_bytes_.size() + t.after_episodes.size() + blob_bytes;
  // The Response as protobuf writes it: request_id (omitted at 0), an OK status (a present but
  // empty message), then the batch as the reset or step body.
  std::string& out = serialized_;
  out.clear();  // keeps the capacity
  if (response_.request_id() != 0) {
    AppendTag(v1::Response::kRequestIdFieldNumber, kWireVarint, &out);
    AppendVarint(response_.request_id(), &out);
  }
  AppendTag(v1::Response::kStatusFieldNumber, kWireLengthDelimited, &out);
  AppendVarint(0, &out);
  AppendTag(reset ? v1::Response::kResetFieldNumber : v1::Response::kStepFieldNumber,
            kWireLengthDelimited, &out);
  AppendVarint(batch_bytes, &out);
  out += t.before_episodes;
  out += episodes_bytes_;
  out += t.after_episodes;
  const size_t blob_at = out.size();
  out.resize(blob_at + blob_bytes);
  WriteFramePieces(reply_frames_.data(), reply_frames_.data() + reply_frames_.size(),
                   out.data() + blob_at);
  reply_frames_.clear();
  spliced_ = true;
  return true;
}

void Service::KeepFrameInObsBlock(BatchResult* result) {
  if (reply_frames_.empty() || reply_frames_[0].data != result->obs.data() ||
      reply_frames_[0].offset != 0) {
    return;
  }
  const size_t last = LastPieceOfFrame(reply_frames_, 0);
  const size_t bytes = reply_frames_[last].offset + reply_frames_[last].size;
  if (bytes > result->obs.capacity_bytes()) return;  // no room reserved: the caller copies
  WriteFramePieces(reply_frames_.data() + 1, reply_frames_.data() + last + 1,
                   reinterpret_cast<char*>(result->obs.data()), reply_frames_[0].size);
  reply_block_frame_ = reply_frames_[0].frame;
  reply_block_bytes_ = bytes;
  reply_block_.reset(result->obs.Release());
}

void* Service::TakeFrameBlock(uint32_t frame, size_t* bytes) {
  if (!reply_block_ || frame != reply_block_frame_) return nullptr;
  *bytes = reply_block_bytes_;
  return reply_block_.release();
}

const std::string& Service::ErrorResponse(uint64_t request_id, const Status& status) {
  ++errors_;
  reply_frames_.clear();
  reply_block_.reset();
  DetachBatch();
  response_.Clear();
  response_.set_request_id(request_id);
  StatusToProto(status, response_.mutable_status());
  response_.SerializeToString(&serialized_);
  return serialized_;
}

const std::string& Service::Handle(const std::string& client, const void* data, size_t size,
                                   double now_s, uint64_t unsent_reply_bytes) {
  const ScopedSeconds timer(&handle_s_);
  if (start_s_ < 0) start_s_ = now_s;
  ++requests_;
  if (size > options_.max_request_bytes) {
    return ErrorResponse(
        0, Status(StatusCode::kResourceExhausted, "request of " + std::to_string(size) +
                                                      " bytes is over the limit of " +
                                                      std::to_string(options_.max_request_bytes)));
  }
  // A step in the encoding protobuf writes is read without protobuf (step_wire.h); any other
  // request, and a step encoded otherwise, is parsed by protobuf.
  const bool read_step = ReadStepRequest(data, size, &step_);
  v1::Request* request = nullptr;
  if (!read_step) {
    request_arena_.Reset();  // the last request's messages go; the first block stays
    request = google::protobuf::Arena::CreateMessage<v1::Request>(&request_arena_);
    if (size > static_cast<size_t>(std::numeric_limits<int>::max()) ||
        !request->ParseFromArray(data, static_cast<int>(size))) {
      return ErrorResponse(
          0, Status(StatusCode::kProtocol, "the request is not a valid atcsim.v1.Request message"));
    }
  }
  const uint32_t protocol_version =
      read_step ? step_.protocol_version : request->protocol_version();
  const uint64_t request_id = read_step ? step_.request_id : request->request_id();
  const bool batch = read_step || request->has_step() || request->has_reset();
  if (protocol_version != kProtocolVersion) {
    return ErrorResponse(
        request_id, FieldError(StatusCode::kProtocol, "protocol_version", protocol_version,
                               "this server speaks version " + std::to_string(kProtocolVersion)));
  }
  if (unsent_reply_bytes > options_.max_unsent_reply_bytes && batch) {
    // Memory, not fairness: a client that sends steps without reading the replies would
    // otherwise make the server hold every reply until it runs out of memory.
    return ErrorResponse(
        request_id,
        Status(StatusCode::kResourceExhausted,
               std::to_string(unsent_reply_bytes) +
                   " bytes of this client's earlier replies are still unsent, over the cap of " +
                   std::to_string(options_.max_unsent_reply_bytes) +
                   " (--max-unsent-reply-bytes): read them before stepping or resetting again"));
  }
  reply_frames_.clear();
  reply_block_.reset();
  DetachBatch();
  spliced_ = false;
  // Not Clear(), which frees the status and its message string only to make them again below.
  // Every field of Response is reset here: a new one must be added.
  response_.clear_body();
  response_.mutable_status()->Clear();
  response_.set_request_id(request_id);
  Status status;
  if (read_step) {
    status = Step(client, step_.pool_id, step_.env_ids, step_.actions, step_.reply_slot, now_s);
  } else if (request->has_reply_slot() && !batch) {
    status =
        InvalidField("reply_slot", request->reply_slot(), "is for reset and step requests only");
  } else {
    status = Dispatch(client, *request, now_s, &response_);
  }
  if (!status.ok()) return ErrorResponse(request_id, status);
  if (spliced_) return serialized_;
  StatusToProto(status, response_.mutable_status());
  response_.SerializeToString(&serialized_);
  DetachBatch();
  return serialized_;
}

Status Service::FindPool(const std::string& client, uint64_t pool_id, PoolEntry** entry) {
  auto it = pools_.find(pool_id);
  // Another client's pool is reported as unknown: pools are private to the client that made them.
  if (it == pools_.end() || it->second.owner != client) {
    return FieldError(StatusCode::kNotFound, "pool_id", pool_id, "no such pool");
  }
  *entry = &it->second;
  return Status::Ok();
}

Status Service::HandleMake(const std::string& client, const v1::MakeRequest& req, double now_s,
                           v1::MakeResponse* out) {
  if (!req.has_config()) {
    return Status(StatusCode::kInvalidArgument, "make.config is missing", "make.config");
  }
  EnvConfig config;
  ATCSIM_RETURN_IF_ERROR(EnvConfigFromProto(req.config(), &config));
  if (req.num_envs() < 1) return InvalidField("make.num_envs", req.num_envs(), "must be >= 1");
  if (req.num_envs() > options_.max_envs_per_pool) {
    return FieldError(
        StatusCode::kResourceExhausted, "make.num_envs", req.num_envs(),
        "over the cap of " + std::to_string(options_.max_envs_per_pool) + " envs per pool");
  }
  const uint32_t aircraft = config.scenario.num_aircraft;
  if (aircraft > options_.max_aircraft) {
    return FieldError(StatusCode::kResourceExhausted, "scenario.num_aircraft", aircraft,
                      "over the cap of " + std::to_string(options_.max_aircraft));
  }
  if (total_envs_ + req.num_envs() > options_.max_total_envs ||
      total_aircraft_ + uint64_t{req.num_envs()} * aircraft > options_.max_total_aircraft) {
    return FieldError(StatusCode::kResourceExhausted, "make.num_envs", req.num_envs(),
                      "the server is at its cap of envs or aircraft in all pools");
  }
  uint32_t owned = 0;
  for (const auto& [id, entry] : pools_) owned += entry.owner == client;
  if (owned >= options_.max_pools_per_client) {
    return Status(StatusCode::kResourceExhausted,
                  "this client already holds " + std::to_string(owned) + " pools (the cap)");
  }
  if (req.shared_memory_slots() > kMaxSharedMemorySlots) {
    return InvalidField("make.shared_memory_slots", req.shared_memory_slots(),
                        "must be at most " + std::to_string(kMaxSharedMemorySlots));
  }
  std::vector<uint64_t> seeds(req.seeds().begin(), req.seeds().end());
  std::unique_ptr<Pool> pool;
  ATCSIM_RETURN_IF_ERROR(
      Pool::Create(config, req.num_envs(), seeds, req.base_seed(), req.with_state(), &pool));
  std::unique_ptr<SharedMemory> shared;
  size_t slot_bytes = 0;
  if (req.shared_memory_slots() > 0) {
    // Whole cache lines per slot, so that the server writing one slot and the client reading
    // the next never share a line.
    slot_bytes =
        (MaxPackedBlobBytes(pool->spec(), req.num_envs(), req.with_state()) + 63) / 64 * 64;
    const uint64_t bytes = uint64_t{req.shared_memory_slots()} * slot_bytes;
    if (total_shared_bytes_ + bytes > options_.max_shared_memory_bytes) {
      return FieldError(StatusCode::kResourceExhausted, "make.shared_memory_slots",
                        req.shared_memory_slots(),
                        std::to_string(bytes) + " bytes of shared memory would pass the cap of " +
                            std::to_string(options_.max_shared_memory_bytes) +
                            " over all pools (--max-shared-memory-bytes)");
    }
    // About the slots too: a client that asked for them by default makes the pool without.
    ATCSIM_RETURN_IF_ERROR(SharedMemory::Create(options_.shared_memory_prefix, bytes, &shared)
                               .WithField("make.shared_memory_slots"));
  }
  const uint64_t id = next_pool_id_++;
  out->set_pool_id(id);
  EnvSpecToProto(pool->spec(), pool->config(), out->mutable_spec());
  total_envs_ += req.num_envs();
  total_aircraft_ += uint64_t{req.num_envs()} * aircraft;
  PoolEntry& entry = pools_[id];
  entry.owner = client;
  entry.pool = std::move(pool);
  // With reply slots, a request that names none gets the packed blob on the socket.
  entry.layout = req.packed_tensors() || shared ? TensorLayout::kPacked
                 : req.tensor_frames()          ? TensorLayout::kLargeFrames
                                                : TensorLayout::kInline;
  if (entry.layout == TensorLayout::kPacked) {
    // Room behind the observations for the rest of a packed blob of the whole pool (an upper
    // bound for any subset), so that KeepFrameInObsBlock can send the blob from their block.
    const EnvSpec& spec = entry.pool->spec();
    const size_t envs = req.num_envs();
    entry.result.obs_tail_bytes = MaxPackedBlobBytes(spec, envs, req.with_state()) -
                                  envs * spec.num_agents * spec.obs_dim * sizeof(float);
  }
  if (shared) {
    entry.slots = req.shared_memory_slots();
    entry.slot_bytes = slot_bytes;
    total_shared_bytes_ += shared->size();
    v1::SharedMemory* wire = out->mutable_shared_memory();
    wire->set_name(shared->name());
    wire->set_slots(entry.slots);
    wire->set_slot_bytes(slot_bytes);
    entry.shared = std::move(shared);
  }
  entry.last_used_s = now_s;
  return Status::Ok();
}

Status Service::Dispatch(const std::string& client, const v1::Request& request, double now_s,
                         v1::Response* response) {
  switch (request.body_case()) {
    case v1::Request::kHello: {
      v1::HelloResponse* out = response->mutable_hello();
      out->set_protocol_version(kProtocolVersion);
      out->set_server_version(kServerVersion);
      for (const char* c : {"autoreset", "scenario_sets", "state", "params", "tensor_frames",
                            "packed_tensors", "shared_memory", "policies"}) {
        out->add_capabilities(c);
      }
      for (const std::string& name : EnvNames()) out->add_env_names(name);
      for (const std::string& name : PolicyNames()) out->add_policies(name);
      out->set_max_envs_per_pool(options_.max_envs_per_pool);
      out->set_max_aircraft(options_.max_aircraft);
      out->set_max_request_bytes(options_.max_request_bytes);
      return Status::Ok();
    }
    case v1::Request::kMake:
      return HandleMake(client, request.make(), now_s, response->mutable_make());
    case v1::Request::kReset: {
      const v1::ResetRequest& req = request.reset();
      PoolEntry* entry;
      ATCSIM_RETURN_IF_ERROR(FindPool(client, req.pool_id(), &entry));
      entry->last_used_s = now_s;
      ResetSpec spec;
      spec.seeds.assign(req.seeds().begin(), req.seeds().end());
      if (!req.scenario_set().empty()) {
        spec.use_scenario_set = true;
        ATCSIM_RETURN_IF_ERROR(ParseScenarioSet(req.scenario_set(), &spec.scenario_set));
        spec.scenario_indices.assign(req.scenario_indices().begin(), req.scenario_indices().end());
      } else if (req.scenario_indices_size() > 0) {
        return Status(StatusCode::kInvalidArgument,
                      "scenario_indices: give them with a scenario_set (train, validation, test)",
                      "scenario_indices");
      }
      std::vector<uint32_t> ids(req.env_ids().begin(), req.env_ids().end());
      const std::optional<uint32_t> slot = ReplySlotOf(request);
      ATCSIM_RETURN_IF_ERROR(CheckReplySlot(slot, *entry));
      const ObsInReplySlot in_slot(&entry->result.obs, ReplySlot(slot, *entry), entry->slot_bytes);
      ATCSIM_RETURN_IF_ERROR(entry->pool->Reset(ids, spec, &threads_, &entry->result));
      ReplyBatch(*entry, /*reset=*/true, slot);
      return Status::Ok();
    }
    case v1::Request::kStep: {
      const v1::StepRequest& req = request.step();
      const std::vector<uint32_t> ids(req.env_ids().begin(), req.env_ids().end());
      return Step(client, req.pool_id(), ids, ActionsFromProto(req.actions()), ReplySlotOf(request),
                  now_s);
    }
    case v1::Request::kClose: {
      PoolEntry* entry;
      ATCSIM_RETURN_IF_ERROR(FindPool(client, request.close().pool_id(), &entry));
      ErasePool(pools_.find(request.close().pool_id()));
      response->mutable_close();
      return Status::Ok();
    }
    case v1::Request::kStats:
      FillStats(response->mutable_stats(), now_s);
      return Status::Ok();
    case v1::Request::kPolicy: {
      const v1::PolicyRequest& req = request.policy();
      PoolEntry* entry;
      ATCSIM_RETURN_IF_ERROR(FindPool(client, req.pool_id(), &entry));
      entry->last_used_s = now_s;
      const std::vector<uint32_t> ids(req.env_ids().begin(), req.env_ids().end());
      std::vector<float>& actions = actions_;
      ATCSIM_RETURN_IF_ERROR(entry->pool->PolicyActions(ids, req.policy(), &actions));
      const EnvSpec& spec = entry->pool->spec();
      v1::Tensor* tensor = response->mutable_policy()->mutable_actions();
      tensor->set_dtype(v1::FLOAT32);
      tensor->add_shape(ids.empty() ? entry->pool->num_envs() : ids.size());
      tensor->add_shape(spec.num_agents);
      tensor->add_shape(spec.action_dim);
      tensor->set_data(actions.data(), actions.size() * sizeof(float));
      return Status::Ok();
    }
    case v1::Request::BODY_NOT_SET:
      break;
  }
  return Status(StatusCode::kProtocol,
                "the request has no body (hello, make, reset, step, "
                "close, stats or policy)");
}

Status Service::Step(const std::string& client, uint64_t pool_id,
                     const std::vector<uint32_t>& env_ids, const ActionsView& actions,
                     std::optional<uint32_t> reply_slot, double now_s) {
  PoolEntry* entry;
  ATCSIM_RETURN_IF_ERROR(FindPool(client, pool_id, &entry));
  entry->last_used_s = now_s;
  ATCSIM_RETURN_IF_ERROR(CheckReplySlot(reply_slot, *entry));
  const size_t envs = env_ids.empty() ? entry->pool->num_envs() : env_ids.size();
  std::vector<float>& decoded = actions_;  // reused: no allocation per step
  ATCSIM_RETURN_IF_ERROR(DecodeActions(actions, envs, entry->pool->spec(), &decoded));
  const ObsInReplySlot in_slot(&entry->result.obs, ReplySlot(reply_slot, *entry),
                               entry->slot_bytes);
  ATCSIM_RETURN_IF_ERROR(
      entry->pool->Step(env_ids, decoded.data(), decoded.size(), &threads_, &entry->result));
  env_steps_ += envs;
  for (uint8_t a : entry->result.active) agent_steps_ += a;
  ReplyBatch(*entry, /*reset=*/false, reply_slot);
  return Status::Ok();
}

std::map<uint64_t, Service::PoolEntry>::iterator Service::ErasePool(
    std::map<uint64_t, PoolEntry>::iterator it) {
  const Pool& pool = *it->second.pool;
  total_envs_ -= pool.num_envs();
  total_aircraft_ -= uint64_t(pool.num_envs()) * pool.spec().num_agents;
  if (it->second.shared) total_shared_bytes_ -= it->second.shared->size();
  return pools_.erase(it);
}

int Service::ReclaimIdle(double now_s) {
  int reclaimed = 0;
  for (auto it = pools_.begin(); it != pools_.end();) {
    if (now_s - it->second.last_used_s > options_.idle_timeout_s) {
      it = ErasePool(it);
      ++reclaimed;
    } else {
      ++it;
    }
  }
  reclaimed_ += reclaimed;
  return reclaimed;
}

void Service::FillStats(v1::StatsResponse* out, double now_s) const {
  out->set_pools(pools_.size());
  out->set_envs(total_envs_);
  out->set_requests(requests_);
  out->set_errors(errors_);
  out->set_env_steps(env_steps_);
  out->set_agent_steps(agent_steps_);
  out->set_pools_reclaimed(reclaimed_);
  out->set_uptime_s(start_s_ < 0 ? 0 : now_s - start_s_);
  out->set_threads(threads_.num_threads());
  out->set_handle_s(handle_s_);  // up to the start of this request
  out->set_send_s(send_s_);
}

}  // namespace atcsim
