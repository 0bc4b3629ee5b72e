// The Modified Voltage Potential conflict resolver (Hoekstra et al. 2002, as BlueSky's MVP
// implements it, heading changes only) as a policy for every env: the classical yardstick the
// learned policies are compared with.
#ifndef ATCSIM_SERVER_ENV_MVP_H_
#define ATCSIM_SERVER_ENV_MVP_H_

#include "server/env/env.h"

namespace atcsim {

// The resolver's parameters.
struct MvpConfig {
  double lookahead_s = 120.0;  // conflicts are predicted this far ahead
  double margin = 1.2;         // the protected zone is the separation minimum times this
  double min_turn_deg = 10.0;  // smaller heading changes are not instructed
};

// Writes the resolver's joint action for the env's current state into `actions`
// [num_agents x action_dim]. Each present aircraft in a predicted conflict (closest approach
// inside the protected zone within the look-ahead, or already inside it) steers toward the
// heading of its velocity plus MVP's summed resolution vectors; one without conflicts turns back
// toward its exit once the direct course is conflict-free. Turns are clipped to the env's
// max_turn_deg, and turns under min_turn_deg are not instructed.
// With the priority filter (SA) the priority is the conflict's urgency (0.5 to 1, the sooner the
// higher), a turn back toward the exit gets at most 0.25, and an aircraft with nothing to do -1,
// so the filter executes the most urgent instruction. Absent aircraft get the no-action values.
void MvpJointAction(const Env& env, const MvpConfig& config, float* actions);

}  // namespace atcsim

#endif  // ATCSIM_SERVER_ENV_MVP_H_
