#include "server/env/mvp.h"

#include <algorithm>
#include <cmath>

#include "server/core/det_math.h"
#include "server/env/resolver_actions.h"

namespace atcsim {
namespace {

// The conflicts aircraft i would have flying velocity (vx, vy) kt while the others keep theirs.
// Returns whether there is any; with dv set, adds MVP's resolution vector of each (kt) to it and
// lowers *earliest_h to the soonest closest approach (h, 0 for a loss of separation).
bool Conflicts(const Simulator& sim, int i, double vx, double vy, double zone_nm,
               double lookahead_h, double min_time_h, double* dvx, double* dvy,
               double* earliest_h) {
  bool any = false;
  for (int j : sim.present_list()) {
    if (j == i) continue;
    const double rx = sim.x(j) - sim.x(i), ry = sim.y(j) - sim.y(i);
    const double ux = sim.vx_kt(j) - vx, uy = sim.vy_kt(j) - vy;
    const double dist = std::sqrt(rx * rx + ry * ry);
    const double u2 = ux * ux + uy * uy;
    const double tcpa = u2 > 0 ? -(rx * ux + ry * uy) / u2 : 0.0;
    double cx = rx + ux * tcpa, cy = ry + uy * tcpa;
    double dcpa = std::sqrt(cx * cx + cy * cy);
    const bool inside = dist < zone_nm;
    if (!inside && !(tcpa > 0 && tcpa < lookahead_h && dcpa < zone_nm)) continue;
    any = true;
    if (dvx == nullptr) continue;
    *earliest_h = std::min(*earliest_h, inside ? 0.0 : tcpa);
    // Head-on: no side to push toward, so take the one at right angles to the line of sight.
    constexpr double kMinMissNm = 0.01;
    if (dcpa <= kMinMissNm) {
      dcpa = kMinMissNm;
      cx = ry / dist * dcpa;
      cy = -rx / dist * dcpa;
    }
    // Outside the zone, aim for its tangent rather than its edge at closest approach (BlueSky's
    // erratum factor: cos(asin(zone/dist) - asin(dcpa/dist)), written with square roots).
    double push_nm = zone_nm - dcpa;
    if (zone_nm < dist && dcpa < dist) {
      const double a = zone_nm / dist, b = dcpa / dist;
      const double erratum = std::sqrt(1 - a * a) * std::sqrt(1 - b * b) + a * b;
      push_nm = zone_nm / erratum - dcpa;
    }
    const double t = std::max(std::fabs(tcpa), min_time_h);
    *dvx -= push_nm * cx / (t * dcpa);
    *dvy -= push_nm * cy / (t * dcpa);
  }
  return any;
}

}  // namespace

void MvpJointAction(const Env& env, const MvpConfig& config, float* actions) {
  const EnvConfig& c = env.config();
  const Simulator& sim = env.sim();
  const double zone_nm = c.sim.separation_nm * config.margin;
  const double lookahead_h = config.lookahead_s / 3600.0, step_h = c.step_s / 3600.0;
  WriteNoActions(env.spec(), actions);
  for (int i : sim.present_list()) {
    const double vx = sim.vx_kt(i), vy = sim.vy_kt(i);
    double dvx = 0, dvy = 0, earliest_h = lookahead_h;
    double turn = 0, priority = -1;
    if (Conflicts(sim, i, vx, vy, zone_nm, lookahead_h, step_h, &dvx, &dvy, &earliest_h)) {
      const double wanted = detmath::BearingDeg(vx + dvx, vy + dvy);
      turn = std::clamp(detmath::WrapDeg180(wanted - sim.heading_deg(i)), -c.max_turn_deg,
                        c.max_turn_deg);
      priority = 0.5 + 0.5 * (1 - earliest_h / lookahead_h);
    } else {
      // Back toward the exit, as far as one turn goes, once the direct course is clear: a
      // partial turn that is clear may still lead back into the conflict just resolved.
      const double drift = sim.DriftDeg(i);
      double s, co;
      detmath::SinCosDeg(sim.heading_deg(i) + drift, &s, &co);
      const double speed = sim.speed_kt(i);
      if (!Conflicts(sim, i, speed * s, speed * co, zone_nm, lookahead_h, step_h, nullptr, nullptr,
                     nullptr)) {
        turn = std::clamp(drift, -c.max_turn_deg, c.max_turn_deg);
        priority = 0.25 * std::fabs(turn) / c.max_turn_deg;
      }
    }
    WriteInstruction(env, i, turn, priority, config.min_turn_deg, actions);
  }
}

}  // namespace atcsim
