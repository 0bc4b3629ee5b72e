#include "server/pool/pool.h"

#include <algorithm>
#include <cstring>
#include <sstream>
#include <utility>

#include "server/core/rng.h"
#include "server/env/geometric.h"
#include "server/env/mvp.h"

namespace atcsim {
namespace {

// Advances an env's seed sequence; a fixed odd constant keeps it away from the set seeds' words.
uint64_t NextInSequence(uint64_t seed) { return Mix64(seed ^ 0xA7C5'1A11'5EED'0001ULL); }

// Snapshot bytes: this tag, the format version, the env's name, agents and every config
// parameter, the seed of its next automatic episode, the env's own state, and last a checksum
// of everything before it.
constexpr std::string_view kStateTag = "atcsim.env_state";
constexpr uint32_t kStateVersion = 1;

// Envs per thread below which a batch is stepped on fewer threads (thread hand-off costs more
// than a few env steps).
constexpr int kMinEnvsPerThread = 4;

}  // namespace

Pool::Pool(std::vector<std::unique_ptr<Env>> envs, std::vector<uint64_t> next_seeds,
           bool with_state)
    : envs_(std::move(envs)), next_seeds_(std::move(next_seeds)), with_state_(with_state) {}

Status Pool::Create(const EnvConfig& config, int num_envs, const std::vector<uint64_t>& seeds,
                    uint64_t base_seed, bool with_state, std::unique_ptr<Pool>* out) {
  if (num_envs < 1) return InvalidField("num_envs", num_envs, "must be at least 1");
  if (!seeds.empty() && seeds.size() != static_cast<size_t>(num_envs)) {
    return InvalidField("seeds.size", seeds.size(),
                        "must be 0 or num_envs=" + std::to_string(num_envs));
  }
  ATCSIM_RETURN_IF_ERROR(ValidateEnvConfig(config));
  std::vector<uint64_t> first(num_envs);
  for (int i = 0; i < num_envs; ++i) {
    first[i] = seeds.empty() ? Mix64(base_seed + 0x9E3779B97F4A7C15ULL * (i + 1)) : seeds[i];
  }
  Scenario probe;  // refuse densities the generator cannot meet now, not at the first reset
  ATCSIM_RETURN_IF_ERROR(GenerateScenario(config.scenario, first[0], &probe));
  std::vector<std::unique_ptr<Env>> envs;
  ATCSIM_RETURN_IF_ERROR(Env::CreateMany(config, num_envs, &envs));
  out->reset(new Pool(std::move(envs), std::move(first), with_state));
  return Status::Ok();
}

Status Pool::ResolveIds(const std::vector<uint32_t>& env_ids, std::vector<uint32_t>* ids) const {
  ids->clear();
  if (env_ids.empty()) {
    for (int i = 0; i < num_envs(); ++i) ids->push_back(i);
    return Status::Ok();
  }
  std::vector<uint8_t> seen(num_envs(), 0);
  for (size_t b = 0; b < env_ids.size(); ++b) {
    const uint32_t id = env_ids[b];
    if (id >= static_cast<uint32_t>(num_envs())) {
      return FieldError(StatusCode::kNotFound, "env_ids[" + std::to_string(b) + "]", id,
                        "the pool has envs 0.." + std::to_string(num_envs() - 1));
    }
    if (seen[id]) {
      return InvalidField("env_ids[" + std::to_string(b) + "]", id, "appears twice");
    }
    seen[id] = 1;
    ids->push_back(id);
  }
  return Status::Ok();
}

Status Pool::CheckEnvIds(const std::vector<uint32_t>& env_ids) const {
  std::vector<uint32_t> ids;
  return ResolveIds(env_ids, &ids);
}

BatchView Pool::Prepare(size_t b, BatchResult* out) const {
  const size_t a = spec().num_agents;
  out->obs.resize(b * a * spec().obs_dim);
  out->reward.resize(b * a);
  out->terminated.resize(b * a);
  out->truncated.resize(b * a);
  out->active.resize(b * a);
  out->present.resize(b * a);
  out->autoreset.resize(b);
  out->state.resize(with_state_ ? b * a * 4 : 0);
  out->episodes.clear();
  return BatchView{out->obs.data(),        out->reward.data(),
                   out->terminated.data(), out->truncated.data(),
                   out->active.data(),     out->present.data(),
                   out->autoreset.data(),  with_state_ ? out->state.data() : nullptr};
}

StepBuffers Pool::ViewFor(size_t b, const BatchView& out) const {
  const size_t a = spec().num_agents, d = spec().obs_dim;
  return StepBuffers{out.obs + b * a * d, out.reward + b * a, out.terminated + b * a,
                     out.truncated + b * a, out.active + b * a};
}

void Pool::WriteState(size_t b, const Env& env, const BatchView& out) const {
  const int a = spec().num_agents;
  const Simulator& sim = env.sim();
  uint8_t* present = out.present + b * a;
  double* s = with_state_ ? out.state + b * a * 4 : nullptr;
  if (!env.started()) {  // restored from a snapshot of an env never reset: no aircraft yet
    std::fill_n(present, a, 0);
    if (s != nullptr) std::fill_n(s, a * 4, 0.0);
    return;
  }
  for (int i = 0; i < a; ++i) present[i] = sim.present(i) ? 1 : 0;
  if (!with_state_) return;
  for (int i = 0; i < a; ++i, s += 4) {
    s[0] = sim.x(i);
    s[1] = sim.y(i);
    s[2] = sim.heading_deg(i);
    s[3] = sim.present(i) ? 1.0 : 0.0;
  }
}

uint64_t Pool::TakeNextSeed(int env_id) {
  const uint64_t seed = next_seeds_[env_id];
  next_seeds_[env_id] = NextInSequence(seed);
  return seed;
}

Status Pool::Reset(const std::vector<uint32_t>& env_ids, const ResetSpec& spec, ThreadPool* threads,
                   BatchResult* out) {
  BatchResult& next = spare_;
  const BatchView view = Prepare(BatchSize(env_ids), &next);
  ATCSIM_RETURN_IF_ERROR(Reset(env_ids, spec, threads, view));
  ATCSIM_RETURN_IF_ERROR(ResolveIds(env_ids, &next.env_ids));
  std::swap(next, *out);  // only now: a refused call leaves *out as it was
  return Status::Ok();
}

Status Pool::Step(const std::vector<uint32_t>& env_ids, const float* actions, size_t num_actions,
                  ThreadPool* threads, BatchResult* out) {
  BatchResult& next = spare_;
  const BatchView view = Prepare(BatchSize(env_ids), &next);
  ATCSIM_RETURN_IF_ERROR(Step(env_ids, actions, num_actions, threads, view, &next.episodes));
  ATCSIM_RETURN_IF_ERROR(ResolveIds(env_ids, &next.env_ids));
  std::swap(next, *out);
  return Status::Ok();
}

Status Pool::Reset(const std::vector<uint32_t>& env_ids, const ResetSpec& rs, ThreadPool* threads,
                   const BatchView& out) {
  std::vector<uint32_t> ids;
  ATCSIM_RETURN_IF_ERROR(ResolveIds(env_ids, &ids));
  const size_t n = ids.size();
  if (!rs.seeds.empty() && rs.use_scenario_set) {
    // The set's indices choose the seeds, so the seeds are the field to drop.
    return Status(StatusCode::kInvalidArgument, "seeds: give seeds or a scenario_set, not both",
                  "seeds");
  }
  if (!rs.seeds.empty() && rs.seeds.size() != n) {
    return InvalidField("seeds.size", rs.seeds.size(),
                        "must equal the number of env ids " + std::to_string(n));
  }
  if (rs.use_scenario_set && rs.scenario_indices.size() != n) {
    return InvalidField("scenario_indices.size", rs.scenario_indices.size(),
                        "must equal the number of env ids " + std::to_string(n));
  }
  std::vector<uint64_t> seeds(n);
  for (size_t b = 0; b < n; ++b) {
    if (!rs.seeds.empty()) {
      seeds[b] = rs.seeds[b];
    } else if (rs.use_scenario_set) {
      Status s =
          ScenarioSeed(rs.scenario_set, spec().num_agents, rs.scenario_indices[b], &seeds[b]);
      if (!s.ok()) {
        const std::string field = "scenario_indices[" + std::to_string(b) + "]";
        return s.WithMessage(field + ": " + s.message()).WithField(field);
      }
    } else {
      seeds[b] = next_seeds_[ids[b]];
    }
  }
  // Generate every scenario before touching any env, so a failure changes nothing.
  scenarios_.resize(n);
  statuses_.assign(n, Status::Ok());
  const ScenarioConfig& sc = config().scenario;
  threads->ParallelFor(static_cast<int>(n), kMinEnvsPerThread, [&](int begin, int end) {
    for (int b = begin; b < end; ++b) statuses_[b] = GenerateScenario(sc, seeds[b], &scenarios_[b]);
  });
  for (size_t b = 0; b < n; ++b) {
    if (!statuses_[b].ok()) {
      return Status(statuses_[b].code(),
                    "env " + std::to_string(ids[b]) + ": " + statuses_[b].message());
    }
  }
  std::fill_n(out.autoreset, n, 0);
  threads->ParallelFor(static_cast<int>(n), kMinEnvsPerThread, [&](int begin, int end) {
    for (int b = begin; b < end; ++b) {
      const StepBuffers view = ViewFor(b, out);
      envs_[ids[b]]->ResetToScenario(scenarios_[b], view);  // validated scenario: cannot fail
      WriteState(b, *envs_[ids[b]], out);
    }
  });
  for (size_t b = 0; b < n; ++b) next_seeds_[ids[b]] = NextInSequence(seeds[b]);
  return Status::Ok();
}

Status Pool::Step(const std::vector<uint32_t>& env_ids, const float* actions, size_t num_actions,
                  ThreadPool* threads, const BatchView& out,
                  std::vector<FinishedEpisode>* episodes) {
  std::vector<uint32_t>& ids = ids_;
  ATCSIM_RETURN_IF_ERROR(ResolveIds(env_ids, &ids));
  const size_t n = ids.size(), a = spec().num_agents;
  const size_t per_env = a * spec().action_dim;
  if (num_actions != n * per_env) {
    return InvalidField("actions.size", num_actions,
                        "must be " + std::to_string(n) + " envs x " + std::to_string(a) +
                            " agents x " + std::to_string(spec().action_dim) + " = " +
                            std::to_string(n * per_env));
  }
  for (size_t b = 0; b < n; ++b) {
    const Env& env = *envs_[ids[b]];
    if (!env.started()) {
      // Named by its place in env_ids where the request listed them; a step of the whole pool
      // names no field, since the request has none that holds the env.
      return Status(StatusCode::kFailedPrecondition,
                    "env " + std::to_string(ids[b]) + " has not been reset",
                    env_ids.empty() ? "" : "env_ids[" + std::to_string(b) + "]");
    }
    Status s = env.ValidateActions(actions + b * per_env, static_cast<int>(b));
    if (!s.ok()) return s.WithMessage(s.message() + " (env " + std::to_string(ids[b]) + ")");
  }
  // Autoreset scenarios are generated up front too: a generator failure must not leave the
  // batch half stepped.
  std::vector<size_t>& resetting = resetting_;
  resetting.clear();
  for (size_t b = 0; b < n; ++b) {
    if (envs_[ids[b]]->episode_over()) resetting.push_back(b);
  }
  scenarios_.resize(n);
  for (size_t r : resetting) {
    Status s = GenerateScenario(config().scenario, next_seeds_[ids[r]], &scenarios_[r]);
    if (!s.ok())
      return s.WithMessage("autoreset of env " + std::to_string(ids[r]) + ": " + s.message());
  }
  for (size_t r : resetting) TakeNextSeed(ids[r]);

  episodes->clear();
  std::vector<uint8_t>& finished = finished_;
  finished.assign(n, 0);
  std::vector<EpisodeMetrics>& closed = closed_;  // the episode an autoreset closes
  if (closed.size() < n) closed.resize(n);
  threads->ParallelFor(static_cast<int>(n), kMinEnvsPerThread, [&](int begin, int end) {
    for (int b = begin; b < end; ++b) {
      Env& env = *envs_[ids[b]];
      const StepBuffers view = ViewFor(b, out);
      if (env.episode_over()) {
        closed[b] = env.metrics();
        env.ResetToScenario(scenarios_[b], view);
        out.autoreset[b] = 1;
      } else {
        env.StepValidated(actions + b * per_env, view);  // validated above: cannot fail
        out.autoreset[b] = 0;
        finished[b] = env.episode_over();
      }
      WriteState(b, env, out);
    }
  });
  for (size_t b = 0; b < n; ++b) {
    if (out.autoreset[b]) episodes->push_back({ids[b], true, closed[b]});
    if (finished[b]) episodes->push_back({ids[b], false, envs_[ids[b]]->metrics()});
  }
  return Status::Ok();
}

// FNV-1a, 64-bit: catches damaged bytes (a snapshot is not secured against forgery; the values
// are checked one by one anyway).
uint64_t SnapshotChecksum(std::string_view bytes) {
  uint64_t h = 0xcbf29ce484222325ULL;
  for (unsigned char c : bytes) h = (h ^ c) * 0x100000001b3ULL;
  return h;
}

Status Pool::GetState(const std::vector<uint32_t>& env_ids, std::vector<std::string>* out) const {
  std::vector<uint32_t> ids;
  ATCSIM_RETURN_IF_ERROR(ResolveIds(env_ids, &ids));
  const std::vector<std::pair<std::string, double>> params = ListConfigParams(config());
  out->clear();
  for (uint32_t id : ids) {
    StateWriter w;
    w.PutString(kStateTag);
    w.Put(kStateVersion);
    w.PutString(spec().env_name);
    w.Put<int32_t>(spec().num_agents);
    w.Put<uint8_t>(config().termination == TerminationMode::kGlobal);
    w.Put<uint64_t>(params.size());
    for (const auto& [name, value] : params) {
      w.PutString(name);
      w.Put(value);
    }
    w.Put(next_seeds_[id]);
    envs_[id]->SaveState(&w);
    w.Put(SnapshotChecksum(w.bytes()));
    out->push_back(std::move(w.bytes()));
  }
  return Status::Ok();
}

namespace {

// Reads a snapshot's tag and format version.
Status ReadStateTag(StateReader* in) {
  const std::string_view tag = kStateTag;
  std::string name;
  if (!in->GetString(tag.size(), &name) || name != tag) {
    return Status(StatusCode::kInvalidArgument,
                  "not an atcsim env snapshot (Pool.get_state's bytes)");
  }
  const uint32_t version = in->Get<uint32_t>();
  if (version != kStateVersion) {
    return Status(StatusCode::kInvalidArgument,
                  "a snapshot of format version " + std::to_string(version) +
                      "; this server reads version " + std::to_string(kStateVersion));
  }
  return Status::Ok();
}

// Reads the rest of a snapshot's header, checking it is one of `env` with `params` (the config
// of the pool it goes into); the message names what differs.
Status ReadStateConfig(StateReader* in, const Env& env,
                       const std::vector<std::pair<std::string, double>>& params,
                       uint64_t* next_seed) {
  const auto bad = [](const std::string& what) {
    return Status(StatusCode::kInvalidArgument, what);
  };
  std::string name;
  in->GetString(16, &name);
  const int32_t agents = in->Get<int32_t>();
  if (!in->ok()) return bad("damaged: it ends in its header");
  const std::string pool_env =
      env.spec().env_name + " with " + std::to_string(env.spec().num_agents) + " aircraft";
  if (name != env.spec().env_name || agents != env.spec().num_agents) {
    return bad("a snapshot of " + name + " with " + std::to_string(agents) +
               " aircraft; this pool is " + pool_env);
  }
  const bool global = env.config().termination == TerminationMode::kGlobal;
  const auto mode = [](bool is_global) { return is_global ? "global" : "individual"; };
  const uint8_t snapshot_global = in->Get<uint8_t>();
  if (snapshot_global != global) {
    return bad(std::string("a snapshot of another config: termination is ") +
               (snapshot_global > 1 ? "unknown" : mode(snapshot_global)) + " there and " +
               mode(global) + " in this pool");
  }
  if (in->Get<uint64_t>() != params.size()) return bad("a snapshot of another config version");
  for (const auto& [param, value] : params) {
    std::string got;
    const bool read = in->GetString(64, &got);
    const double got_value = in->Get<double>();
    if (!read || got != param) return bad("a snapshot of another config version");
    // Compared as bits: the config must be the same, not close.
    if (std::memcmp(&got_value, &value, sizeof value) != 0) {
      std::ostringstream what;
      what << "a snapshot of another config: " << param << " is " << got_value << " there and "
           << value << " in this pool";
      return bad(what.str());
    }
  }
  *next_seed = in->Get<uint64_t>();
  if (!in->ok()) return bad("damaged: it ends in its header");
  return Status::Ok();
}

}  // namespace

Status Pool::SetState(const std::vector<uint32_t>& env_ids,
                      const std::vector<std::string_view>& states, ThreadPool* threads,
                      const BatchView& out) {
  std::vector<uint32_t> ids;
  ATCSIM_RETURN_IF_ERROR(ResolveIds(env_ids, &ids));
  const size_t n = ids.size();
  if (states.size() != n) {
    return InvalidField("states.size", states.size(),
                        "must equal the number of env ids " + std::to_string(n));
  }
  const std::vector<std::pair<std::string, double>> params = ListConfigParams(config());
  // Every snapshot read and checked before any env changes.
  std::vector<EnvState> read;
  std::vector<uint64_t> next_seeds(n);
  read.reserve(n);
  for (size_t b = 0; b < n; ++b) {
    const std::string field = "states[" + std::to_string(b) + "]";
    const std::string_view bytes = states[b];
    Status s = Status::Ok();
    read.emplace_back(config().sim);
    if (bytes.size() < sizeof(uint64_t)) {
      s = Status(StatusCode::kInvalidArgument,
                 "not an atcsim env snapshot (Pool.get_state's bytes)");
    } else {
      const std::string_view body = bytes.substr(0, bytes.size() - sizeof(uint64_t));
      uint64_t checksum;
      std::memcpy(&checksum, bytes.data() + body.size(), sizeof checksum);
      StateReader in(body);
      // What the bytes are first, then whether they are damaged, then whose they are.
      s = ReadStateTag(&in);
      if (s.ok() && SnapshotChecksum(body) != checksum) {
        s = Status(StatusCode::kInvalidArgument, "damaged: its checksum does not match");
      }
      if (s.ok()) s = ReadStateConfig(&in, *envs_[ids[b]], params, &next_seeds[b]);
      if (s.ok()) s = envs_[ids[b]]->ReadState(&in, &read.back());
    }
    if (!s.ok()) {
      return Status(StatusCode::kInvalidArgument,
                    field + " (env " + std::to_string(ids[b]) + "): " + s.message(), field);
    }
  }
  std::fill_n(out.autoreset, n, 0);
  threads->ParallelFor(static_cast<int>(n), kMinEnvsPerThread, [&](int begin, int end) {
    for (int b = begin; b < end; ++b) {
      envs_[ids[b]]->PutState(std::move(read[b]), ViewFor(b, out));
      WriteState(b, *envs_[ids[b]], out);
    }
  });
  for (size_t b = 0; b < n; ++b) next_seeds_[ids[b]] = next_seeds[b];
  return Status::Ok();
}

Status Pool::SetState(const std::vector<uint32_t>& env_ids,
                      const std::vector<std::string_view>& states, ThreadPool* threads,
                      BatchResult* out) {
  BatchResult& next = spare_;
  const BatchView view = Prepare(BatchSize(env_ids), &next);
  ATCSIM_RETURN_IF_ERROR(SetState(env_ids, states, threads, view));
  ATCSIM_RETURN_IF_ERROR(ResolveIds(env_ids, &next.env_ids));
  std::swap(next, *out);
  return Status::Ok();
}

const std::vector<std::string>& PolicyNames() {
  static const std::vector<std::string> kNames = {"mvp", "geometric"};
  return kNames;
}

Status Pool::PolicyActions(const std::vector<uint32_t>& env_ids, const std::string& policy,
                           std::vector<float>* out) const {
  const std::vector<std::string>& names = PolicyNames();
  if (std::find(names.begin(), names.end(), policy) == names.end()) {
    std::string known;
    for (const std::string& name : names) known += (known.empty() ? "" : ", ") + name;
    return FieldError(StatusCode::kNotFound, "policy", policy, "unknown policy; known: " + known);
  }
  std::vector<uint32_t> ids;
  ATCSIM_RETURN_IF_ERROR(ResolveIds(env_ids, &ids));
  for (size_t b = 0; b < ids.size(); ++b) {
    const Env& env = *envs_[ids[b]];
    if (!env.started() || env.episode_over()) {
      return Status(StatusCode::kFailedPrecondition,
                    "env " + std::to_string(ids[b]) +
                        (env.started() ? "'s episode has ended" : " has not been reset"),
                    env_ids.empty() ? "" : "env_ids[" + std::to_string(b) + "]");
    }
  }
  const size_t per_env = static_cast<size_t>(spec().num_agents) * spec().action_dim;
  out->resize(ids.size() * per_env);
  for (size_t b = 0; b < ids.size(); ++b) {
    float* actions = out->data() + b * per_env;
    if (policy == "mvp") {
      MvpJointAction(*envs_[ids[b]], MvpConfig{}, actions);
    } else {
      GeometricJointAction(*envs_[ids[b]], GeometricConfig{}, actions);
    }
  }
  return Status::Ok();
}

}  // namespace atcsim
