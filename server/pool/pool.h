// Many env instances of one config, stepped as a batch in parallel into pre-allocated buffers,
// with autoreset. Each env owns its seed sequence, so results do not depend on the thread count
// or on how requests split the envs.
#ifndef ATCSIM_SERVER_POOL_POOL_H_
#define ATCSIM_SERVER_POOL_POOL_H_

#include <cstdint>
#include <memory>
#include <string>
#include <string_view>
#include <vector>

#include "server/env/env.h"
#include "server/pool/thread_pool.h"

namespace atcsim {

// A finished episode as reported in a batch: once in the step where it ends, and again in the
// step whose autoreset closes it (closed_by_autoreset), as the protocol promises both.
struct FinishedEpisode {
  uint32_t env_id = 0;
  bool closed_by_autoreset = false;
  EpisodeMetrics metrics;
};

// Where one batched call writes its B envs' outputs, in request order: memory the caller owns
// (a reply's blob, a shared-memory slot, or a BatchResult's arrays). The pool writes every
// element.
struct BatchView {
  float* obs = nullptr;           // [B, A, obs_dim]
  float* reward = nullptr;        // [B, A]
  uint8_t* terminated = nullptr;  // [B, A]
  uint8_t* truncated = nullptr;   // [B, A]
  uint8_t* active = nullptr;      // [B, A]
  uint8_t* present = nullptr;     // [B, A] still in the simulation after the call
  uint8_t* autoreset = nullptr;   // [B]
  double* state = nullptr;        // [B, A, 4] x, y, heading, present (pools with state only)
};

// A batched call's outputs in arrays of their own, for tests and tools.
struct BatchResult {
  std::vector<uint32_t> env_ids;
  std::vector<float> obs;
  std::vector<float> reward;
  std::vector<uint8_t> terminated;
  std::vector<uint8_t> truncated;
  std::vector<uint8_t> active;
  std::vector<uint8_t> present;
  std::vector<uint8_t> autoreset;
  std::vector<double> state;  // empty without state
  std::vector<FinishedEpisode> episodes;
};

// How a Reset picks scenarios; at most one of seeds / scenario set is given.
struct ResetSpec {
  std::vector<uint64_t> seeds;  // one per env id
  bool use_scenario_set = false;
  ScenarioSet scenario_set = ScenarioSet::kTest;
  std::vector<uint64_t> scenario_indices;  // one per env id
};

// The checksum a snapshot's last 8 bytes hold, of the bytes before them (for tools that write
// snapshots, and the fuzzer).
uint64_t SnapshotChecksum(std::string_view bytes);

// The policies the server runs itself (Pool::PolicyActions): "mvp".
const std::vector<std::string>& PolicyNames();

// A batch of identical envs.
class Pool {
 public:
  // Builds num_envs envs. seeds, if not empty, holds one first-episode seed per env; otherwise
  // they derive from base_seed. Checks the config and that its first scenario can be generated.
  static Status Create(const EnvConfig& config, int num_envs, const std::vector<uint64_t>& seeds,
                       uint64_t base_seed, bool with_state, std::unique_ptr<Pool>* out);

  // The shared spec and config.
  const EnvSpec& spec() const { return envs_[0]->spec(); }
  const EnvConfig& config() const { return envs_[0]->config(); }
  // Number of envs.
  int num_envs() const { return static_cast<int>(envs_.size()); }
  // Whether batches carry the aircraft state.
  bool with_state() const { return with_state_; }
  // The env at an id (for tests and tools).
  const Env& env(int id) const { return *envs_[id]; }

  // OK when `env_ids` names envs of this pool, each once (empty: all); else the error that
  // Reset and Step would give, naming the entry.
  Status CheckEnvIds(const std::vector<uint32_t>& env_ids) const;
  // How many envs a call naming `env_ids` covers (empty: all): B of its outputs.
  size_t BatchSize(const std::vector<uint32_t>& env_ids) const {
    return env_ids.empty() ? envs_.size() : env_ids.size();
  }

  // Resets the given envs (empty: all) into `out`, sized for BatchSize(env_ids). All-or-nothing:
  // on error no env changes (`out` may have been written).
  Status Reset(const std::vector<uint32_t>& env_ids, const ResetSpec& spec, ThreadPool* threads,
               const BatchView& out);

  // Steps the given envs (empty: all) with actions [B, A, action_dim] into `out` and sets
  // *episodes to the episodes the call ends or closes. An env whose episode has ended is reset
  // instead (autoreset[b] = 1) and its action ignored. All-or-nothing: every id, the action
  // count and every value are checked before any env moves.
  Status Step(const std::vector<uint32_t>& env_ids, const float* actions, size_t num_actions,
              ThreadPool* threads, const BatchView& out, std::vector<FinishedEpisode>* episodes);

  // Reset and Step into a BatchResult's own arrays (resized; env_ids set). A refused call leaves
  // *out as it was.
  Status Reset(const std::vector<uint32_t>& env_ids, const ResetSpec& spec, ThreadPool* threads,
               BatchResult* out);
  Status Step(const std::vector<uint32_t>& env_ids, const float* actions, size_t num_actions,
              ThreadPool* threads, BatchResult* out);

  // Snapshots of the given envs (empty: all), one per env in order: opaque versioned bytes
  // holding the env's whole state, the seed of its next automatic episode, and the config it
  // belongs to (docs/decisions.md, Snapshots).
  Status GetState(const std::vector<uint32_t>& env_ids, std::vector<std::string>* out) const;

  // Puts snapshots, one per env id (empty: all), into the given envs of this or another pool of
  // the same config: each then steps as the env it was taken from did, bit for bit. Writes into
  // `out` what each env's last step left (Env::PutState), autoreset 0. All-or-nothing: bytes
  // that are not a snapshot, of another format version or config, or damaged are refused
  // naming their place ("states[b]"), and no env changes.
  Status SetState(const std::vector<uint32_t>& env_ids, const std::vector<std::string_view>& states,
                  ThreadPool* threads, const BatchView& out);
  // SetState into a BatchResult's own arrays; a refused call leaves *out as it was.
  Status SetState(const std::vector<uint32_t>& env_ids, const std::vector<std::string_view>& states,
                  ThreadPool* threads, BatchResult* out);

  // Writes the joint actions [B, A, action_dim] the named server-side policy (PolicyNames())
  // takes now in the given envs (empty: all). Every env must have an episode in progress.
  Status PolicyActions(const std::vector<uint32_t>& env_ids, const std::string& policy,
                       std::vector<float>* out) const;

 private:
  Pool(std::vector<std::unique_ptr<Env>> envs, std::vector<uint64_t> next_seeds, bool with_state);
  Status ResolveIds(const std::vector<uint32_t>& env_ids, std::vector<uint32_t>* ids) const;
  // Sizes a BatchResult for B envs and returns the view of its arrays.
  BatchView Prepare(size_t b, BatchResult* out) const;
  // The slice of `out` that batch position b writes.
  StepBuffers ViewFor(size_t b, const BatchView& out) const;
  // Writes the per-aircraft outputs that come from the simulator: present and (optionally) state.
  void WriteState(size_t b, const Env& env, const BatchView& out) const;
  uint64_t TakeNextSeed(int env_id);

  std::vector<std::unique_ptr<Env>> envs_;
  std::vector<uint64_t> next_seeds_;  // seed of each env's next automatic episode
  bool with_state_;
  // Scratch of Reset and Step, kept so that a steady stream of steps allocates nothing.
  std::vector<Scenario> scenarios_;     // pre-generated scenarios
  std::vector<Status> statuses_;        // per-env results
  std::vector<uint32_t> ids_;           // the env ids a step resolved
  std::vector<size_t> resetting_;       // batch positions an autoreset restarts
  std::vector<uint8_t> finished_;       // batch positions whose episode the step ended
  std::vector<EpisodeMetrics> closed_;  // the episode an autoreset closes, by position
  BatchResult spare_;                   // what a BatchResult call writes before it swaps
};

}  // namespace atcsim

#endif  // ATCSIM_SERVER_POOL_POOL_H_
