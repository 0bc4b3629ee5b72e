// The shared per-step reward (reconstructed Table 2).
#ifndef ATCSIM_SERVER_ENV_REWARD_H_
#define ATCSIM_SERVER_ENV_REWARD_H_

#include "server/core/simulator.h"
#include "server/env/env_config.h"
#include "server/env/observation.h"

namespace atcsim {

// What happened in one env step, as the reward needs it.
struct StepEvents {
  int intrusions = 0;           // summed over the step's sub-steps
  int executed_turns = 0;       // actions that reached the simulator
  double turn_size_sum = 0;     // sum of |turn| / max_turn_deg over executed turns
  int positive_priorities = 0;  // active agents whose priority was > 0 (SA)
};

// One step's shared reward, computed on the state after the step. Each term is reported apart so
// tests can check them one by one.
struct RewardTerms {
  double intrusion = 0, drift = 0, turn_size = 0, priority = 0, action_cost = 0, badea = 0;
  // The sum of all terms.
  double total() const { return intrusion + drift + turn_size + priority + action_cost + badea; }
};

// Evaluates every term of the config against the events and the post-step state; `drift` must be
// up to date for the present aircraft.
RewardTerms ComputeReward(const RewardConfig& config, const Simulator& sim, const DriftCache& drift,
                          const StepEvents& events);

}  // namespace atcsim

#endif  // ATCSIM_SERVER_ENV_REWARD_H_
