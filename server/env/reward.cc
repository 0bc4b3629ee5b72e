#include "server/env/reward.h"

#include <cmath>

#include "server/core/det_math.h"

namespace atcsim {

RewardTerms ComputeReward(const RewardConfig& c, const Simulator& sim,
                          const DriftCache& drift_cache, const StepEvents& e) {
  RewardTerms t;
  t.intrusion = c.intrusion * e.intrusions;
  t.turn_size = c.turn_size * e.turn_size_sum;
  t.priority = c.priority * e.positive_priorities;
  t.action_cost = c.action_cost * e.executed_turns;
  if (c.drift != 0.0 || c.badea) {
    double drift_sum = 0, badea_sum = 0;
    for (int i : sim.present_list()) {
      const double drift = drift_cache.abs_deg[i];
      drift_sum += drift;
      if (c.badea) {
        badea_sum += c.re_intrusion * (sim.in_intrusion(i) ? 1.0 : 0.0) +
                     c.re_drift * (c.re_drift_offset - drift * detmath::kDegToRad);
      }
    }
    t.drift = c.drift * drift_sum / 180.0;
    t.badea = badea_sum;
  }
  return t;
}

RewardTerms ComputeAgentReward(const RewardConfig& c, const Simulator& sim,
                               const DriftCache& drift_cache, const AgentEvents& e, int slot) {
  RewardTerms t;
  t.intrusion = c.intrusion * e.intrusion_substeps;
  t.turn_size = c.turn_size * e.turn_size;
  t.priority = c.priority * (e.positive_priority ? 1.0 : 0.0);
  t.action_cost = c.action_cost * (e.executed_turn ? 1.0 : 0.0);
  if (sim.present(slot)) {
    const double drift = drift_cache.abs_deg[slot];
    t.drift = c.drift * drift / 180.0;
    if (c.badea) {
      t.badea = c.re_intrusion * (sim.in_intrusion(slot) ? 1.0 : 0.0) +
                c.re_drift * (c.re_drift_offset - drift * detmath::kDegToRad);
    }
  }
  return t;
}

}  // namespace atcsim
