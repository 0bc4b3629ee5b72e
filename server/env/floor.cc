#include "server/env/floor.h"

#include <cmath>
#include <vector>

#include "server/core/simulator.h"

namespace atcsim {
namespace {

// Who turns at a pair's instructions: the first aircraft, the second, or the two alternately.
enum class Turner { kFirst, kSecond, kAlternateFirst, kAlternateSecond };

// Whether the pair `pair` (two aircraft) stays apart for the whole episode when instruction
// t < k turns aircraft `turner(t)` by its direction times max_turn_deg at the start of env step t.
bool KeepsApart(const EnvConfig& config, const Scenario& pair, Turner turner, int k,
                const double direction[2]) {
  Simulator sim(config.sim);
  if (!sim.Reset(pair).ok()) return false;
  const int64_t total = std::lround(config.max_time_s / config.sim.substep_s);
  const int per_step = config.substeps_per_step();
  for (int64_t s = 0; s < total && sim.num_present() > 0; ++s) {
    const int64_t t = s / per_step;
    if (s % per_step == 0 && t < k) {
      int who = 0;
      switch (turner) {
        case Turner::kFirst:
          who = 0;
          break;
        case Turner::kSecond:
          who = 1;
          break;
        case Turner::kAlternateFirst:
          who = static_cast<int>(t % 2);
          break;
        case Turner::kAlternateSecond:
          who = static_cast<int>(1 - t % 2);
          break;
      }
      if (sim.present(who)) sim.Turn(who, direction[who] * config.max_turn_deg);
    }
    if (sim.Advance() > 0) return false;
  }
  return true;
}

bool SomeManoeuvreSeparates(const EnvConfig& config, const Scenario& pair) {
  constexpr int kMaxInstructions = 16;
  for (Turner turner :
       {Turner::kFirst, Turner::kSecond, Turner::kAlternateFirst, Turner::kAlternateSecond}) {
    for (double d0 : {-1.0, 1.0}) {
      for (double d1 : {-1.0, 1.0}) {
        const double direction[2] = {d0, d1};
        for (int k = 1; k <= kMaxInstructions; ++k) {
          if (KeepsApart(config, pair, turner, k, direction)) return true;
        }
      }
    }
  }
  return false;
}

}  // namespace

Status CountUnavoidablePairs(const EnvConfig& config, const Scenario& scenario, FloorCounts* out) {
  *out = FloorCounts{};
  const int m = static_cast<int>(scenario.aircraft.size());
  Simulator sim(config.sim);
  ATCSIM_RETURN_IF_ERROR(sim.Reset(scenario));
  // Intrusions per pair (a < b at a * m + b) with no action, counted as the simulator does.
  std::vector<int64_t> pair_intrusions(static_cast<size_t>(m) * m, 0);
  const double s2 = config.sim.separation_nm * config.sim.separation_nm;
  const int64_t total = std::lround(config.max_time_s / config.sim.substep_s);
  for (int64_t s = 0; s < total && sim.num_present() > 0; ++s) {
    sim.Advance();
    const std::vector<int>& present = sim.present_list();
    for (size_t a = 0; a < present.size(); ++a) {
      for (size_t b = a + 1; b < present.size(); ++b) {
        const int i = present[a], j = present[b];
        const double dx = sim.x(j) - sim.x(i), dy = sim.y(j) - sim.y(i);
        if (dx * dx + dy * dy < s2) ++pair_intrusions[std::min(i, j) * m + std::max(i, j)];
      }
    }
  }
  for (int i = 0; i < m; ++i) {
    for (int j = i + 1; j < m; ++j) {
      const int64_t n = pair_intrusions[i * m + j];
      if (n == 0) continue;
      ++out->conflicting_pairs;
      out->conflicting_intrusions += n;
      Scenario pair = scenario;
      pair.aircraft = {scenario.aircraft[i], scenario.aircraft[j]};
      if (!SomeManoeuvreSeparates(config, pair)) {
        ++out->unresolved_pairs;
        out->unresolved_intrusions += n;
      }
    }
  }
  return Status::Ok();
}

}  // namespace atcsim
