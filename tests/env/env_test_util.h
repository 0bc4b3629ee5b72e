// Shared helpers for the env tests: env construction on crafted scenarios.
#ifndef ATCSIM_TESTS_ENV_ENV_TEST_UTIL_H_
#define ATCSIM_TESTS_ENV_ENV_TEST_UTIL_H_

#include <catch2/catch.hpp>
#include <memory>

#include "server/env/env.h"
#include "server/tools/run_episode.h"

namespace atcsim {
namespace testing {

// An env of the named kind sized for `num_aircraft`, with `num_neighbours` observed.
inline std::unique_ptr<Env> MakeEnv(const std::string& name, int num_aircraft,
                                    int num_neighbours = 4,
                                    TerminationMode mode = TerminationMode::kIndividual) {
  EnvConfig c;
  REQUIRE(MakeEnvConfig(name, &c).ok());
  c.scenario.num_aircraft = num_aircraft;
  c.num_neighbours = num_neighbours;
  c.termination = mode;
  std::unique_ptr<Env> env;
  REQUIRE(Env::Create(c, &env).ok());
  return env;
}

// A scenario from (x, y, exit_x, exit_y, speed) rows.
inline Scenario Crafted(std::vector<AircraftStart> aircraft) {
  Scenario s;
  s.aircraft = std::move(aircraft);
  return s;
}

}  // namespace testing
}  // namespace atcsim

#endif  // ATCSIM_TESTS_ENV_ENV_TEST_UTIL_H_
