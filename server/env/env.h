// One environment instance: a simulator plus action decoding, the priority filter, observations,
// the shared reward, terminations and episode metrics. The config and spec are read-only once
// created; all mutable state lives in the simulator and the episode counters.
#ifndef ATCSIM_SERVER_ENV_ENV_H_
#define ATCSIM_SERVER_ENV_ENV_H_

#include <cstdint>
#include <memory>
#include <vector>

#include "server/core/scenario.h"
#include "server/core/simulator.h"
#include "server/core/status.h"
#include "server/env/env_config.h"
#include "server/env/observation.h"
#include "server/env/reward.h"

namespace atcsim {

// Caller-owned output buffers for one env: obs [agents, obs_dim], the rest [agents].
struct StepBuffers {
  float* obs = nullptr;
  float* reward = nullptr;
  uint8_t* terminated = nullptr;
  uint8_t* truncated = nullptr;
  uint8_t* active = nullptr;  // 1 where the slot holds a transition this step
};

// Per finished (or running) episode.
struct EpisodeMetrics {
  uint64_t seed = 0;  // scenario seed
  int num_aircraft = 0;
  int64_t intrusions = 0;  // pair x 5 s sub-step
  int64_t actions = 0;     // executed turns, all aircraft
  std::vector<int32_t> actions_per_aircraft;
  double distance_overhead = 0;  // Simulator::DistanceOverhead, set at episode end
  int steps = 0;                 // env steps taken
  int aircraft_exited = 0;
  double episode_return = 0;  // sum of the shared reward
  bool terminated = false;    // every aircraft exited
  bool truncated = false;     // the time limit was reached first
};

// An instructed turn that the pilot has not started yet.
struct PendingTurn {
  int64_t start_step;  // the step (metrics().steps) at whose start it begins
  int slot;
  double degrees;
};

// An env's episode as a snapshot holds it: what Env::ReadState reads and checks, and
// Env::PutState puts into an env of the same config.
struct EnvState {
  explicit EnvState(const SimConfig& config) : sim(config) {}
  bool started = false;
  bool episode_over = false;
  Scenario scenario;
  Simulator sim;
  EpisodeMetrics metrics;
  std::vector<int> last_executed;
  RewardTerms last_terms;
  std::vector<PendingTurn> pending_turns;
};

// A single environment; not thread-safe, but distinct instances may run on distinct threads.
class Env {
 public:
  // Validates the config and builds the env; fails naming the bad field.
  static Status Create(const EnvConfig& config, std::unique_ptr<Env>* out);
  // Builds `count` envs of one config that share one spec: the spec's feature names are the
  // larger part of a new env's memory, and read only at the handshake.
  static Status CreateMany(const EnvConfig& config, int count,
                           std::vector<std::unique_ptr<Env>>* out);

  // The config and the spec derived from it.
  const EnvConfig& config() const { return config_; }
  const EnvSpec& spec() const { return *spec_; }

  // Starts an episode on the scenario generated from `seed`; writes the first observation,
  // zero rewards and flags, and active = 1 for every slot.
  Status Reset(uint64_t seed, const StepBuffers& out);
  // Starts an episode on a given scenario (replay, fixed sets); its size must match the spec.
  Status ResetToScenario(const Scenario& scenario, const StepBuffers& out);

  // Checks a joint action [agents, action_dim]: finite and within the bounds. Inactive slots are
  // checked too, so a malformed batch is refused whole. The error's field is
  // "actions[agent].name", or "actions[batch_row][agent].name" for row batch_row >= 0 of a
  // batch's actions.
  Status ValidateActions(const float* actions, int batch_row = -1) const;

  // Advances one step with the joint action. FAILED_PRECONDITION before Reset or after the
  // episode ended; INVALID_ARGUMENT for a bad action (and then nothing changes).
  Status Step(const float* actions, const StepBuffers& out);
  // Step for a joint action that already passed ValidateActions (the pool checks a whole batch
  // before stepping any of it): the same, without checking the action a second time.
  Status StepValidated(const float* actions, const StepBuffers& out);

  // Whether the episode has ended (terminated or truncated).
  bool episode_over() const { return episode_over_; }
  // Whether Reset has been called.
  bool started() const { return started_; }
  // The running or just-finished episode's metrics.
  const EpisodeMetrics& metrics() const { return metrics_; }
  // The simulator, read-only.
  const Simulator& sim() const { return sim_; }
  // The scenario of the current episode.
  const Scenario& scenario() const { return scenario_; }
  // Slots whose turn executed in the last step, in execution order.
  const std::vector<int>& last_executed() const { return last_executed_; }
  // The last step's reward terms.
  const RewardTerms& last_reward_terms() const { return last_terms_; }
  // Writes the env's whole state: whether it started, its scenario, simulator, episode counters
  // and the turns its pilots have yet to start. The priority filter and the observations keep
  // no state of their own; the drift is recomputed from the simulator.
  void SaveState(StateWriter* out) const;
  // Reads what SaveState wrote into *state and checks it against this env's spec; a short read
  // or a value no env of this spec holds fails with INVALID_ARGUMENT naming it. Changes nothing.
  Status ReadState(StateReader* in, EnvState* state) const;
  // Puts a state ReadState accepted into the env, and writes what a step would have left:
  // observations of the present aircraft (zeros elsewhere), zero rewards and flags, and active
  // for the aircraft present while the episode runs.
  void PutState(EnvState&& state, const StepBuffers& out);

  // From how many present aircraft on intrusions and neighbours are found through a uniform grid
  // (the same results either way; tests and benchmarks set it to compare the two paths).
  void set_grid_min_present(int count) {
    sim_.set_grid_min_present(count);
    observer_.set_grid_min_present(count);
  }

 private:
  Env(const EnvConfig& config, std::shared_ptr<const EnvSpec> spec);
  void ExecuteTurn(int slot, float action, StepEvents* events);
  // With a pilot delay: starts the turns instructed pilot_delay_steps steps ago.
  void StartDueTurns();

  const EnvConfig config_;
  const std::shared_ptr<const EnvSpec> spec_;  // shared by the envs of one CreateMany
  Simulator sim_;
  ObservationBuilder observer_;
  DriftCache drift_;
  Scenario scenario_;
  EpisodeMetrics metrics_;
  RewardTerms last_terms_;
  std::vector<uint8_t> was_present_;
  std::vector<int> last_executed_;
  std::vector<int> chosen_;
  std::vector<AgentEvents> agent_events_;  // the last step's, with reward.individual
  // In the order instructed. A vector, not a deque: an empty deque allocates, in every env, and
  // at most a few steps' instructions wait.
  std::vector<PendingTurn> pending_turns_;
  bool started_ = false;
  bool episode_over_ = false;
};

}  // namespace atcsim

#endif  // ATCSIM_SERVER_ENV_ENV_H_
