// The intrusions no policy can avoid, bounded pair by pair: the floor that a resolver's
// intrusion count is read against.
#ifndef ATCSIM_SERVER_ENV_FLOOR_H_
#define ATCSIM_SERVER_ENV_FLOOR_H_

#include <cstdint>

#include "server/core/scenario.h"
#include "server/core/status.h"
#include "server/env/env_config.h"

namespace atcsim {

// Per scenario: the pairs that lose separation when nobody acts, and how many of them no tried
// manoeuvre keeps apart.
struct FloorCounts {
  int conflicting_pairs = 0;           // pairs that lose separation with no action
  int64_t conflicting_intrusions = 0;  // their intrusions (pair x sub-step) with no action
  int unresolved_pairs = 0;            // conflicting pairs that no tried manoeuvre keeps apart
  int64_t unresolved_intrusions = 0;   // their intrusions with no action
};

// Flies `scenario` with no action to find the conflicting pairs, then flies each such pair alone
// through the env's simulator under manoeuvres that one instruction per step can give: one
// aircraft, or the two taking turns, turning max_turn_deg the same way at each of its first k
// instructions (k = 1 to 16, each direction). A pair that one of them keeps apart for the whole
// episode can be separated, so unresolved_pairs bounds from above the pairs whose loss of
// separation is unavoidable. The bound is pair-wise: it leaves out that one instruction per step
// is shared by all pairs, and that resolving one pair may create another.
Status CountUnavoidablePairs(const EnvConfig& config, const Scenario& scenario, FloorCounts* out);

}  // namespace atcsim

#endif  // ATCSIM_SERVER_ENV_FLOOR_H_
