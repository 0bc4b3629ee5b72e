#include "server/service/service.h"

#include <chrono>
#include <cstdlib>
#include <cstring>
#include <limits>
#include <new>
#include <utility>

namespace atcsim {

namespace {

google::protobuf::ArenaOptions ArenaOptionsFor(char* block, size_t size) {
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

const char* BodyName(v2::Request::BodyCase body) {
  switch (body) {
    case v2::Request::kHello:
      return "hello";
    case v2::Request::kMake:
      return "make";
    case v2::Request::kReset:
      return "reset";
    case v2::Request::kStep:
      return "step";
    case v2::Request::kClose:
      return "close";
    case v2::Request::kStats:
      return "stats";
    case v2::Request::kPolicy:
      return "policy";
    case v2::Request::kGetState:
      return "get_state";
    case v2::Request::kSetState:
      return "set_state";
    case v2::Request::BODY_NOT_SET:
      break;
  }
  return "body-less";
}

}  // namespace

void FreeReplyBlob(void* blob) { std::free(blob); }

Service::Service(const ServiceOptions& options)
    : options_(options),
      threads_(std::max(1, options.threads)),
      arena_block_(new char[kArenaBytes]),
      arena_(ArenaOptionsFor(arena_block_.get(), kArenaBytes)) {}

Service::~Service() = default;

char* Service::NewReplyBlob(size_t bytes) {
  // malloc's alignment (16) is the blob's; a zero-length blob still gets a block of its own.
  void* blob = std::malloc(bytes > 0 ? bytes : 1);
  if (blob == nullptr) throw std::bad_alloc();
  reply_blob_.reset(blob);
  reply_blob_bytes_ = bytes;
  return static_cast<char*>(blob);
}

void* Service::TakeReplyBlob(size_t* bytes) {
  *bytes = reply_blob_bytes_;
  return reply_blob_.release();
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

BatchView Service::BlobFor(PoolEntry& entry, std::optional<uint32_t> slot, size_t envs) {
  const BlobLayout layout = MakeBlobLayout(entry.pool->spec(), envs, entry.pool->with_state());
  char* blob =
      slot ? entry.shared->data() + size_t{*slot} * entry.slot_bytes : NewReplyBlob(layout.bytes);
  return ViewBlob(layout, blob);
}

void Service::FinishBatch(PoolEntry& entry, std::optional<uint32_t> slot, size_t envs,
                          const std::vector<FinishedEpisode>& episodes, v2::Batch* out) {
  out->set_num_envs(static_cast<uint32_t>(envs));
  EpisodesToProto(episodes, out);
  if (slot) {
    out->set_shared_slot(*slot);
    // The client maps the object before it names a slot, so the name has served its purpose:
    // without it, a server that dies leaves nothing behind in /dev/shm.
    entry.shared->Unlink();
  }
}

const std::string& Service::ErrorResponse(uint64_t request_id, const Status& status) {
  ++errors_;
  reply_blob_.reset();
  error_response_.Clear();
  error_response_.set_request_id(request_id);
  StatusToProto(status, error_response_.mutable_status());
  error_response_.SerializeToString(&serialized_);
  return serialized_;
}

const std::string& Service::Handle(const std::string& client, FrameBytes header,
                                   const FrameBytes* payload, double now_s,
                                   uint64_t unsent_reply_bytes) {
  const ScopedSeconds timer(&handle_s_);
  if (start_s_ < 0) start_s_ = now_s;
  ++requests_;
  reply_blob_.reset();
  const size_t size = header.size + (payload ? payload->size : 0);
  if (size > options_.max_request_bytes) {
    return ErrorResponse(
        0, Status(StatusCode::kResourceExhausted, "request of " + std::to_string(size) +
                                                      " bytes is over the limit of " +
                                                      std::to_string(options_.max_request_bytes)));
  }
  arena_.Reset();  // the last request's messages go; the first block stays
  auto* request = google::protobuf::Arena::CreateMessage<v2::Request>(&arena_);
  if (header.size > static_cast<size_t>(std::numeric_limits<int>::max()) ||
      !request->ParseFromArray(header.data, static_cast<int>(header.size))) {
    return ErrorResponse(
        0, Status(StatusCode::kProtocol, "the request is not a valid atcsim.v2.Request message"));
  }
  const uint64_t request_id = request->request_id();
  if (request->protocol_version() != kProtocolVersion) {
    return ErrorResponse(
        request_id,
        FieldError(StatusCode::kProtocol, "protocol_version", request->protocol_version(),
                   "this server speaks version " + std::to_string(kProtocolVersion)));
  }
  const bool step = request->has_step();
  if (step != (payload != nullptr)) {
    return ErrorResponse(
        request_id,
        step ? Status(StatusCode::kProtocol,
                      "a step request carries its actions as a second frame; it had one frame",
                      "actions")
             : Status(StatusCode::kProtocol, std::string("a ") + BodyName(request->body_case()) +
                                                 " request is one frame; it had a second"));
  }
  const bool batch = step || request->has_reset() || request->has_set_state();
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
  if (request->has_reply_slot() && !batch) {
    return ErrorResponse(request_id,
                         InvalidField("reply_slot", request->reply_slot(),
                                      "is for reset, step and set_state requests only"));
  }
  auto* response = google::protobuf::Arena::CreateMessage<v2::Response>(&arena_);
  response->set_request_id(request_id);
  const Status status = Dispatch(client, *request, payload, now_s, response);
  if (!status.ok()) return ErrorResponse(request_id, status);
  response->mutable_status();  // OK: present and empty
  response->SerializeToString(&serialized_);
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

Status Service::HandleMake(const std::string& client, const v2::MakeRequest& req, double now_s,
                           v2::MakeResponse* out) {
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
        (MakeBlobLayout(pool->spec(), req.num_envs(), req.with_state()).bytes + 63) / 64 * 64;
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
  if (shared) {
    entry.slots = req.shared_memory_slots();
    entry.slot_bytes = slot_bytes;
    total_shared_bytes_ += shared->size();
    v2::SharedMemory* wire = out->mutable_shared_memory();
    wire->set_name(shared->name());
    wire->set_slots(entry.slots);
    wire->set_slot_bytes(slot_bytes);
    entry.shared = std::move(shared);
  }
  entry.last_used_s = now_s;
  return Status::Ok();
}

Status Service::Dispatch(const std::string& client, const v2::Request& request,
                         const FrameBytes* payload, double now_s, v2::Response* response) {
  const std::optional<uint32_t> slot =
      request.has_reply_slot() ? std::optional<uint32_t>(request.reply_slot()) : std::nullopt;
  switch (request.body_case()) {
    case v2::Request::kHello: {
      v2::HelloResponse* out = response->mutable_hello();
      out->set_protocol_version(kProtocolVersion);
      out->set_server_version(kServerVersion);
      for (const char* c : {"autoreset", "scenario_sets", "state", "params", "shared_memory",
                            "policies", "snapshots"}) {
        out->add_capabilities(c);
      }
      for (const std::string& name : EnvNames()) out->add_env_names(name);
      for (const std::string& name : PolicyNames()) out->add_policies(name);
      out->set_max_envs_per_pool(options_.max_envs_per_pool);
      out->set_max_aircraft(options_.max_aircraft);
      out->set_max_request_bytes(options_.max_request_bytes);
      return Status::Ok();
    }
    case v2::Request::kMake:
      return HandleMake(client, request.make(), now_s, response->mutable_make());
    case v2::Request::kReset:
      return HandleReset(client, request.reset(), slot, now_s, response->mutable_reset());
    case v2::Request::kStep:
      return HandleStep(client, request.step(), *payload, slot, now_s, response->mutable_step());
    case v2::Request::kClose: {
      PoolEntry* entry;
      ATCSIM_RETURN_IF_ERROR(FindPool(client, request.close().pool_id(), &entry));
      ErasePool(pools_.find(request.close().pool_id()));
      response->mutable_close();
      return Status::Ok();
    }
    case v2::Request::kStats:
      FillStats(response->mutable_stats(), now_s);
      return Status::Ok();
    case v2::Request::kPolicy:
      return HandlePolicy(client, request.policy(), now_s, response->mutable_policy());
    case v2::Request::kGetState: {
      PoolEntry* entry;
      ATCSIM_RETURN_IF_ERROR(FindPool(client, request.get_state().pool_id(), &entry));
      entry->last_used_s = now_s;
      const std::vector<uint32_t> ids(request.get_state().env_ids().begin(),
                                      request.get_state().env_ids().end());
      std::vector<std::string> states;
      ATCSIM_RETURN_IF_ERROR(entry->pool->GetState(ids, &states));
      v2::GetStateResponse* out = response->mutable_get_state();
      for (std::string& state : states) *out->add_states() = std::move(state);
      return Status::Ok();
    }
    case v2::Request::kSetState:
      return HandleSetState(client, request.set_state(), slot, now_s,
                            response->mutable_set_state());
    case v2::Request::BODY_NOT_SET:
      break;
  }
  return Status(StatusCode::kProtocol,
                "the request has no body (hello, make, reset, step, "
                "close, stats, policy, get_state or set_state)");
}

Status Service::HandleReset(const std::string& client, const v2::ResetRequest& req,
                            std::optional<uint32_t> reply_slot, double now_s, v2::Batch* out) {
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
  const std::vector<uint32_t> ids(req.env_ids().begin(), req.env_ids().end());
  ATCSIM_RETURN_IF_ERROR(CheckReplySlot(reply_slot, *entry));
  // Nothing else bounds a reset's id list: checked before a blob is sized for it.
  ATCSIM_RETURN_IF_ERROR(entry->pool->CheckEnvIds(ids));
  const size_t envs = entry->pool->BatchSize(ids);
  const BatchView view = BlobFor(*entry, reply_slot, envs);
  ATCSIM_RETURN_IF_ERROR(entry->pool->Reset(ids, spec, &threads_, view));
  FinishBatch(*entry, reply_slot, envs, no_episodes_, out);
  return Status::Ok();
}

Status Service::HandleStep(const std::string& client, const v2::StepRequest& req,
                           const FrameBytes& actions, std::optional<uint32_t> reply_slot,
                           double now_s, v2::Batch* out) {
  PoolEntry* entry;
  ATCSIM_RETURN_IF_ERROR(FindPool(client, req.pool_id(), &entry));
  entry->last_used_s = now_s;
  ATCSIM_RETURN_IF_ERROR(CheckReplySlot(reply_slot, *entry));
  const std::vector<uint32_t> ids(req.env_ids().begin(), req.env_ids().end());
  const size_t envs = entry->pool->BatchSize(ids);
  // The actions frame, bounded by the request size, must match the ids' count, which so bounds
  // the blob; the pool checks the ids themselves before it writes anything.
  std::vector<float>& decoded = actions_;  // reused: no allocation per step
  ATCSIM_RETURN_IF_ERROR(
      DecodeActions(actions.data, actions.size, envs, entry->pool->spec(), &decoded));
  const BatchView view = BlobFor(*entry, reply_slot, envs);
  ATCSIM_RETURN_IF_ERROR(
      entry->pool->Step(ids, decoded.data(), decoded.size(), &threads_, view, &entry->episodes));
  env_steps_ += envs;
  const size_t slots = envs * entry->pool->spec().num_agents;
  for (size_t k = 0; k < slots; ++k) agent_steps_ += view.active[k];
  FinishBatch(*entry, reply_slot, envs, entry->episodes, out);
  return Status::Ok();
}

Status Service::HandleSetState(const std::string& client, const v2::SetStateRequest& req,
                               std::optional<uint32_t> reply_slot, double now_s, v2::Batch* out) {
  PoolEntry* entry;
  ATCSIM_RETURN_IF_ERROR(FindPool(client, req.pool_id(), &entry));
  entry->last_used_s = now_s;
  const std::vector<uint32_t> ids(req.env_ids().begin(), req.env_ids().end());
  ATCSIM_RETURN_IF_ERROR(CheckReplySlot(reply_slot, *entry));
  ATCSIM_RETURN_IF_ERROR(entry->pool->CheckEnvIds(ids));
  const size_t envs = entry->pool->BatchSize(ids);
  if (static_cast<size_t>(req.states_size()) != envs) {
    // Before a blob is sized for the ids.
    return InvalidField("states.size", req.states_size(),
                        "must equal the number of env ids " + std::to_string(envs));
  }
  const std::vector<std::string_view> states(req.states().begin(), req.states().end());
  const BatchView view = BlobFor(*entry, reply_slot, envs);
  ATCSIM_RETURN_IF_ERROR(entry->pool->SetState(ids, states, &threads_, view));
  FinishBatch(*entry, reply_slot, envs, no_episodes_, out);
  return Status::Ok();
}

Status Service::HandlePolicy(const std::string& client, const v2::PolicyRequest& req, double now_s,
                             v2::PolicyResponse* out) {
  PoolEntry* entry;
  ATCSIM_RETURN_IF_ERROR(FindPool(client, req.pool_id(), &entry));
  entry->last_used_s = now_s;
  const std::vector<uint32_t> ids(req.env_ids().begin(), req.env_ids().end());
  std::vector<float>& actions = actions_;
  ATCSIM_RETURN_IF_ERROR(entry->pool->PolicyActions(ids, req.policy(), &actions));
  const size_t bytes = actions.size() * sizeof(float);
  char* blob = NewReplyBlob(bytes);
  if (bytes) std::memcpy(blob, actions.data(), bytes);
  out->set_num_envs(static_cast<uint32_t>(entry->pool->BatchSize(ids)));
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

void Service::FillStats(v2::StatsResponse* out, double now_s) const {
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
