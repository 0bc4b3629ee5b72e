// The per-step reward (reconstructed Table 2): shared by all agents, or each agent's own.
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

// What happened to one agent in one env step, for the individual reward.
struct AgentEvents {
  int intrusion_substeps = 0;      // sub-steps that ended with the aircraft in an intrusion
  double turn_size = 0;            // |turn| / max_turn_deg of its executed turn, else 0
  bool executed_turn = false;      // its turn reached the simulator
  bool positive_priority = false;  // its priority was > 0 (SA)
};

// One agent's own reward terms (reward.individual = 1): the shared terms restricted to aircraft
// `slot` (its intrusions count once per sub-step, whatever the number of pairs). Computed on the
// state after the step; an aircraft that left has no drift.
RewardTerms ComputeAgentReward(const RewardConfig& config, const Simulator& sim,
                               const DriftCache& drift, const AgentEvents& events, int slot);

}  // namespace atcsim

#endif  // ATCSIM_SERVER_ENV_REWARD_H_
