// Shared helpers for the env tests: env construction on crafted scenarios.
#ifndef ATCSIM_TESTS_ENV_ENV_TEST_UTIL_H_
#define ATCSIM_TESTS_ENV_ENV_TEST_UTIL_H_

#include <algorithm>
#include <catch2/catch.hpp>
#include <functional>
#include <memory>
#include <vector>

#include "server/env/env.h"
#include "server/tools/run_episode.h"

namespace atcsim {
namespace testing {

// An env of the named kind sized for `num_aircraft`, with `num_neighbours` observed; `edit`,
// where given, changes the config further before the env is built.
inline std::unique_ptr<Env> MakeEnv(const std::string& name, int num_aircraft,
                                    int num_neighbours = 4,
                                    TerminationMode mode = TerminationMode::kIndividual,
                                    const std::function<void(EnvConfig&)>& edit = nullptr) {
  EnvConfig c;
  REQUIRE(MakeEnvConfig(name, &c).ok());
  c.scenario.num_aircraft = num_aircraft;
  c.num_neighbours = num_neighbours;
  c.termination = mode;
  if (edit) edit(c);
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

// Runs the episode from the env's state, each step's joint action written by `policy` (no action
// where it is empty), and returns its metrics; with max_turns_in_a_step, also the most turns
// one step executed.
inline EpisodeMetrics RunUnder(Env* env, const std::function<void(const Env&, float*)>& policy,
                               int* max_turns_in_a_step = nullptr) {
  OwnedBuffers b(env->spec());
  std::vector<float> actions = NoActionJoint(env->spec());
  int most = 0;
  while (!env->episode_over()) {
    if (policy) policy(*env, actions.data());
    const int64_t before = env->metrics().actions;
    env->Step(actions.data(), b.view());
    most = std::max(most, static_cast<int>(env->metrics().actions - before));
  }
  if (max_turns_in_a_step != nullptr) *max_turns_in_a_step = most;
  return env->metrics();
}

}  // namespace testing
}  // namespace atcsim

#endif  // ATCSIM_TESTS_ENV_ENV_TEST_UTIL_H_
