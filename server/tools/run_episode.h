// Helpers shared by the command-line tools: owning step buffers and a no-action joint action.
#ifndef ATCSIM_SERVER_TOOLS_RUN_EPISODE_H_
#define ATCSIM_SERVER_TOOLS_RUN_EPISODE_H_

#include <cstdint>
#include <vector>

#include "server/env/env.h"
#include "server/env/resolver_actions.h"

namespace atcsim {

// Owns one env's output arrays and exposes them as StepBuffers.
struct OwnedBuffers {
  std::vector<float> obs, reward;
  std::vector<uint8_t> terminated, truncated, active;

  // Sizes the arrays for a spec.
  explicit OwnedBuffers(const EnvSpec& spec)
      : obs(static_cast<size_t>(spec.num_agents) * spec.obs_dim),
        reward(spec.num_agents),
        terminated(spec.num_agents),
        truncated(spec.num_agents),
        active(spec.num_agents) {}

  // Views for Env::Reset / Env::Step.
  StepBuffers view() {
    return StepBuffers{obs.data(), reward.data(), terminated.data(), truncated.data(),
                       active.data()};
  }
};

// The joint action that executes nothing (WriteNoActions' values).
inline std::vector<float> NoActionJoint(const EnvSpec& spec) {
  std::vector<float> a(static_cast<size_t>(spec.num_agents) * spec.action_dim);
  WriteNoActions(spec, a.data());
  return a;
}

}  // namespace atcsim

#endif  // ATCSIM_SERVER_TOOLS_RUN_EPISODE_H_
