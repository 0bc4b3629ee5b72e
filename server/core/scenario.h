// Traffic scenarios: generation as a pure function of (config, seed), the named scenario sets,
// and JSON export/import so that any result can be replayed.
#ifndef ATCSIM_SERVER_CORE_SCENARIO_H_
#define ATCSIM_SERVER_CORE_SCENARIO_H_

#include <cstdint>
#include <string>
#include <vector>

#include "server/core/status.h"

namespace atcsim {

// What the scenario generator draws from (paper §2.1.1, DESIGN §1).
struct ScenarioConfig {
  int num_aircraft = 15;                  // M: aircraft in the scenario
  double sector_size_nm = 120.0;          // side of the square sector, corners (0,0)-(side,side)
  double start_margin_nm = 20.0;          // start points at least this far inside the border
  double min_start_separation_nm = 10.0;  // every pair at least this far apart at the start
  double speed_min_kt = 400.0;            // speeds uniform in [speed_min_kt, speed_max_kt]
  double speed_max_kt = 500.0;
  int max_tries_per_aircraft = 1000;  // rejection-sampling budget before the density is refused
};

// Checks every field; the error names the field and its value.
Status ValidateScenarioConfig(const ScenarioConfig& config);

// One aircraft's initial condition. Positions in NM (x east, y north), speed in knots.
struct AircraftStart {
  double x = 0, y = 0;
  double exit_x = 0, exit_y = 0;
  double speed_kt = 0;
};

// A complete initial traffic situation; the initial heading is straight towards the exit.
struct Scenario {
  uint64_t seed = 0;              // the seed it was generated from (informational)
  double sector_size_nm = 120.0;  // for drawing and export
  std::vector<AircraftStart> aircraft;
};

// Generates the scenario for (config, seed). Fails with UNAVAILABLE when the separation cannot be
// met within the try budget, and INVALID_ARGUMENT for a bad config.
Status GenerateScenario(const ScenarioConfig& config, uint64_t seed, Scenario* out);

// The named scenario sets (DESIGN §1). Their seeds are disjoint by construction.
enum class ScenarioSet : uint8_t { kTrain = 1, kValidation = 2, kTest = 3 };

// Number of scenarios in a fixed set (validation 20, test 1000); train is unbounded (2^32).
uint64_t ScenarioSetSize(ScenarioSet set);

// Parses "train", "validation" or "test".
Status ParseScenarioSet(const std::string& name, ScenarioSet* out);

// The seed of scenario `index` of a set for a given aircraft count. A bijective mix of
// (set, aircraft count, index), so no two (set, count, index) triples share a seed.
Status ScenarioSeed(ScenarioSet set, int num_aircraft, uint64_t index, uint64_t* seed);

// Serialises a scenario to JSON; doubles round-trip exactly.
std::string ScenarioToJson(const Scenario& scenario);

// Parses JSON written by ScenarioToJson (or by hand); the error names the bad field.
Status ScenarioFromJson(const std::string& json, Scenario* out);

// Checks an imported scenario: at least 2 aircraft, finite values, positive speeds, start not
// already within exit_radius_nm of its exit.
Status ValidateScenario(const Scenario& scenario, double exit_radius_nm);

}  // namespace atcsim

#endif  // ATCSIM_SERVER_CORE_SCENARIO_H_
