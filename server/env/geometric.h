// A geometric conflict resolver: straight-line closest-approach prediction, and for an aircraft
// in conflict the smallest of a few fixed turns that clears it. Through SA's filter it gives one
// instruction a step to the most urgent conflict. It needs fewer instructions than MVP, whose
// small resolution vectors need correcting: a second yardstick, and a demonstrator.
#ifndef ATCSIM_SERVER_ENV_GEOMETRIC_H_
#define ATCSIM_SERVER_ENV_GEOMETRIC_H_

#include "server/env/env.h"

namespace atcsim {

// The resolver's parameters.
struct GeometricConfig {
  double lookahead_s = 180.0;  // conflicts are predicted this far ahead
  double margin = 1.0;         // the protected zone is the separation minimum times this
  double min_turn_deg = 10.0;  // smaller heading changes are not instructed
};

// Writes the resolver's joint action for the env's current state into `actions`
// [num_agents x action_dim]. A present aircraft whose predicted closest approach to another
// (both flying straight, within the look-ahead) is inside the protected zone turns by the
// smallest of ±max_turn_deg/2 and ±max_turn_deg that clears all its conflicts, or else by the
// one that keeps the largest distance, or not at all where none keeps more than its heading;
// one without conflicts turns back toward its exit, as far as one turn goes, once both that
// heading and the direct course are clear. Turns under min_turn_deg are not instructed.
// With the priority filter (SA) the priority is the conflict's urgency (0.5 to 1, the sooner the
// higher), a turn back gets at most 0.25, and an aircraft with nothing to do -1. Absent aircraft
// get the no-action values.
void GeometricJointAction(const Env& env, const GeometricConfig& config, float* actions);

}  // namespace atcsim

#endif  // ATCSIM_SERVER_ENV_GEOMETRIC_H_
