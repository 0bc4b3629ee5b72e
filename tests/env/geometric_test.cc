#include "server/env/geometric.h"

#include <catch2/catch.hpp>
#include <cmath>
#include <vector>

#include "tests/env/env_test_util.h"

namespace atcsim {
namespace {

using testing::Crafted;
using testing::MakeEnv;

// Runs the episode from the env's state under the resolver (or no action).
EpisodeMetrics Run(Env* env, bool resolve, int* max_turns_in_a_step = nullptr) {
  if (!resolve) return testing::RunUnder(env, nullptr, max_turns_in_a_step);
  return testing::RunUnder(
      env,
      [](const Env& e, float* actions) { GeometricJointAction(e, GeometricConfig{}, actions); },
      max_turns_in_a_step);
}

TEST_CASE("The geometric resolver separates a head-on pair in every env") {
  const Scenario head_on = Crafted({{50, 100, 200, 100, 450}, {150, 100, 0, 100, 450}});
  for (const std::string& name : EnvNames()) {
    INFO(name);
    std::unique_ptr<Env> env = MakeEnv(name, 2);
    OwnedBuffers b(env->spec());
    REQUIRE(env->ResetToScenario(head_on, b.view()).ok());
    CHECK(Run(env.get(), false).intrusions > 0);  // the case needs resolving
    REQUIRE(env->ResetToScenario(head_on, b.view()).ok());
    int most = 0;
    const EpisodeMetrics m = Run(env.get(), true, &most);
    CHECK(m.intrusions == 0);
    CHECK(m.aircraft_exited == 2);
    CHECK(m.actions > 0);
    CHECK(m.distance_overhead < 0.1);    // it turns back toward the exits afterwards
    if (name == "SA") CHECK(most == 1);  // one instruction a step through the filter
  }
}

TEST_CASE("The geometric resolver gives the smallest turn that clears the conflict") {
  // Opposite tracks 3 NM apart, 40 NM from each other: a closest approach of 3 NM in 160 s.
  // A quarter of the allowed turn, away from the other track, clears it in one step.
  std::unique_ptr<Env> env = MakeEnv("PA", 2);
  OwnedBuffers b(env->spec());
  REQUIRE(
      env->ResetToScenario(Crafted({{80, 100, 200, 100, 450}, {120, 103, 0, 103, 450}}), b.view())
          .ok());
  std::vector<float> actions(2);
  GeometricJointAction(*env, GeometricConfig{}, actions.data());
  const double half = env->config().max_turn_deg / 2;
  // Heading east, the first turns right (south, away from the other); heading west, the other
  // turns right too (north). Half the allowed turn is the smallest of the candidates.
  REQUIRE(env->spec().action_dim == 1);
  CHECK(actions[0] * env->config().max_turn_deg == Approx(half));
  CHECK(actions[1] * env->config().max_turn_deg == Approx(half));
}

TEST_CASE("The geometric resolver leaves alone a pair that never meets") {
  for (const Scenario& s : {Crafted({{50, 20, 50, 200, 450}, {90, 20, 90, 200, 450}}),
                            Crafted({{20, 100, 200, 100, 450}, {150, 10, 150, 200, 400}})}) {
    for (const std::string& name : EnvNames()) {
      INFO(name);
      std::unique_ptr<Env> env = MakeEnv(name, 2);
      OwnedBuffers b(env->spec());
      REQUIRE(env->ResetToScenario(s, b.view()).ok());
      std::vector<float> actions(env->spec().num_agents * env->spec().action_dim, 7.0f);
      GeometricJointAction(*env, GeometricConfig{}, actions.data());
      CHECK(actions == NoActionJoint(env->spec()));
      const EpisodeMetrics m = Run(env.get(), true);
      CHECK(m.actions == 0);
      CHECK(m.intrusions == 0);
    }
  }
}

TEST_CASE("The geometric resolver gives only its fixed turns, and acts less than it could") {
  std::unique_ptr<Env> env = MakeEnv("SA", 15);
  OwnedBuffers b(env->spec());
  int64_t intrusions_none = 0, intrusions = 0;
  for (uint64_t k = 0; k < 5; ++k) {
    uint64_t seed;
    REQUIRE(ScenarioSeed(ScenarioSet::kTest, 15, k, &seed).ok());
    REQUIRE(env->Reset(seed, b.view()).ok());
    intrusions_none += Run(env.get(), false).intrusions;
    REQUIRE(env->Reset(seed, b.view()).ok());
    std::vector<float> actions(30);
    while (!env->episode_over()) {
      GeometricJointAction(*env, GeometricConfig{}, actions.data());
      for (int i = 0; i < 15; ++i) {
        if (!env->sim().present(i)) CHECK(actions[2 * i] == -1.0f);
        CHECK(actions[2 * i] <= 1.0f);
        CHECK(std::fabs(actions[2 * i + 1]) <= 1.0f);
        if (actions[2 * i] >= 0.5f) {  // a resolution: one of the four turns
          const float size = std::fabs(actions[2 * i + 1]);
          CHECK((size == 0.5f || size == 1.0f));
        }
      }
      env->Step(actions.data(), b.view());
    }
    intrusions += env->metrics().intrusions;
  }
  CHECK(intrusions_none > 0);
  CHECK(intrusions < intrusions_none / 10);
}

}  // namespace
}  // namespace atcsim
