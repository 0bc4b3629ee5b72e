#include "server/env/geometric.h"

#include <algorithm>
#include <cmath>

#include "server/core/det_math.h"
#include "server/env/resolver_actions.h"

namespace atcsim {
namespace {

// The smallest distance (NM) between aircraft i flying heading_deg and any other present aircraft
// keeping its velocity, over the next lookahead_h hours; *soonest_h is the time of the earliest
// closest approach inside zone_nm (unchanged where there is none).
double ClosestApproachNm(const Simulator& sim, int i, double heading_deg, double zone_nm,
                         double lookahead_h, double* soonest_h) {
  double s, c;
  detmath::SinCosDeg(heading_deg, &s, &c);
  const double vx = sim.speed_kt(i) * s, vy = sim.speed_kt(i) * c;
  double closest = INFINITY;
  for (int j : sim.present_list()) {
    if (j == i) continue;
    const double rx = sim.x(j) - sim.x(i), ry = sim.y(j) - sim.y(i);
    const double ux = sim.vx_kt(j) - vx, uy = sim.vy_kt(j) - vy;
    const double u2 = ux * ux + uy * uy;
    const double t = u2 > 0 ? std::clamp(-(rx * ux + ry * uy) / u2, 0.0, lookahead_h) : 0.0;
    const double dx = rx + ux * t, dy = ry + uy * t;
    const double d = std::sqrt(dx * dx + dy * dy);
    closest = std::min(closest, d);
    if (d < zone_nm && soonest_h != nullptr) *soonest_h = std::min(*soonest_h, t);
  }
  return closest;
}

}  // namespace

void GeometricJointAction(const Env& env, const GeometricConfig& config, float* actions) {
  const EnvConfig& c = env.config();
  const Simulator& sim = env.sim();
  const double zone_nm = c.sim.separation_nm * config.margin;
  const double lookahead_h = config.lookahead_s / 3600.0;
  WriteNoActions(env.spec(), actions);
  // By size, so that the first that clears is the smallest.
  const double turns[] = {c.max_turn_deg / 2, -c.max_turn_deg / 2, c.max_turn_deg, -c.max_turn_deg};
  for (int i : sim.present_list()) {
    const double heading = sim.heading_deg(i);
    double soonest_h = lookahead_h;
    double turn = 0, priority = -1;
    const double now_nm = ClosestApproachNm(sim, i, heading, zone_nm, lookahead_h, &soonest_h);
    if (now_nm < zone_nm) {
      // The smallest turn that clears every conflict; between two that do, or where none does,
      // the one that keeps the most distance. Keeping the heading is a candidate too: where no
      // turn does better the aircraft waits and the filter's instruction goes to the next
      // conflict, where a forced turn would swing back and forth from step to step.
      double best_nm = now_nm;
      bool best_clears = false;
      for (double t : turns) {
        if (best_clears && std::fabs(t) > std::fabs(turn)) break;
        const double nm = ClosestApproachNm(sim, i, heading + t, zone_nm, lookahead_h, nullptr);
        const bool clears = nm >= zone_nm;
        if ((clears && !best_clears) || nm > best_nm) {
          turn = t;
          best_nm = nm;
          best_clears = clears;
        }
      }
      priority = 0.5 + 0.5 * (1 - soonest_h / lookahead_h);
    } else {
      const double drift = sim.DriftDeg(i);
      const double back = std::clamp(drift, -c.max_turn_deg, c.max_turn_deg);
      if (ClosestApproachNm(sim, i, heading + drift, zone_nm, lookahead_h, nullptr) >= zone_nm &&
          ClosestApproachNm(sim, i, heading + back, zone_nm, lookahead_h, nullptr) >= zone_nm) {
        turn = back;
        priority = 0.25 * std::fabs(turn) / c.max_turn_deg;
      }
    }
    WriteInstruction(env, i, turn, priority, config.min_turn_deg, actions);
  }
}

}  // namespace atcsim
