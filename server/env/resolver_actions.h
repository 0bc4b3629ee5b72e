// The joint-action layout the server-side resolvers (MVP, geometric) and the tools write: shared
// so that all fill and instruct the same way.
#ifndef ATCSIM_SERVER_ENV_RESOLVER_ACTIONS_H_
#define ATCSIM_SERVER_ENV_RESOLVER_ACTIONS_H_

#include <algorithm>
#include <cmath>

#include "server/env/env.h"

namespace atcsim {

// Writes the no-action values for every agent into `actions` [num_agents x action_dim]:
// priority -1 (below the filter's 0) and turn 0, or turn 0 alone without a priority.
inline void WriteNoActions(const EnvSpec& spec, float* actions) {
  const int dim = spec.action_dim;
  for (int i = 0; i < spec.num_agents; ++i) {
    actions[i * dim] = dim == 2 ? -1.0f : 0.0f;
    if (dim == 2) actions[i * dim + 1] = 0.0f;
  }
}

// Writes agent i's instruction of `turn_deg` with `priority` (used where the action has one),
// the turn clipped to the env's limit; a turn under `min_turn_deg` (or the env's minimum) is not
// worth an instruction and leaves the agent's no-action values.
inline void WriteInstruction(const Env& env, int i, double turn_deg, double priority,
                             double min_turn_deg, float* actions) {
  const EnvConfig& c = env.config();
  if (std::fabs(turn_deg) < std::max(c.min_turn_deg, min_turn_deg)) return;
  const int dim = env.spec().action_dim;
  const float action = static_cast<float>(std::clamp(turn_deg / c.max_turn_deg, -1.0, 1.0));
  if (dim == 2) {
    actions[i * dim] = static_cast<float>(priority);
    actions[i * dim + 1] = action;
  } else {
    actions[i * dim] = action;
  }
}

}  // namespace atcsim

#endif  // ATCSIM_SERVER_ENV_RESOLVER_ACTIONS_H_
