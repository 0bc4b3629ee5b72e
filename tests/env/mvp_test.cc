#include "server/env/mvp.h"

#include <catch2/catch.hpp>
#include <vector>

#include "server/tools/run_episode.h"

namespace atcsim {
namespace {

std::unique_ptr<Env> MakeEnv(const std::string& name, int aircraft) {
  EnvConfig c;
  REQUIRE(MakeEnvConfig(name, &c).ok());
  c.scenario.num_aircraft = aircraft;
  std::unique_ptr<Env> env;
  REQUIRE(Env::Create(c, &env).ok());
  return env;
}

Scenario TwoAircraft(AircraftStart a, AircraftStart b) {
  Scenario s;
  s.sector_size_nm = 200;
  s.aircraft = {a, b};
  return s;
}

// Runs the episode from the env's state under MVP (or no action) and returns its metrics.
EpisodeMetrics Run(Env* env, bool mvp, int* max_turns_in_a_step = nullptr) {
  OwnedBuffers b(env->spec());
  std::vector<float> actions = NoActionJoint(env->spec());
  int most = 0;
  while (!env->episode_over()) {
    if (mvp) MvpJointAction(*env, MvpConfig{}, actions.data());
    const int64_t before = env->metrics().actions;
    env->Step(actions.data(), b.view());
    most = std::max(most, static_cast<int>(env->metrics().actions - before));
  }
  if (max_turns_in_a_step != nullptr) *max_turns_in_a_step = most;
  return env->metrics();
}

// A head-on pair on one line, 100 NM apart, each exiting behind the other.
const Scenario kHeadOn = TwoAircraft({50, 100, 200, 100, 450}, {150, 100, 0, 100, 450});

TEST_CASE("MVP separates a head-on pair in every env") {
  for (const std::string& name : EnvNames()) {
    INFO(name);
    std::unique_ptr<Env> env = MakeEnv(name, 2);
    OwnedBuffers b(env->spec());
    REQUIRE(env->ResetToScenario(kHeadOn, b.view()).ok());
    const EpisodeMetrics none = Run(env.get(), false);
    CHECK(none.intrusions > 0);  // the case needs resolving
    REQUIRE(env->ResetToScenario(kHeadOn, b.view()).ok());
    int most = 0;
    const EpisodeMetrics mvp = Run(env.get(), true, &most);
    CHECK(mvp.intrusions == 0);
    CHECK(mvp.aircraft_exited == 2);
    CHECK(mvp.actions > 0);
    CHECK(mvp.distance_overhead < 0.1);  // it turns back toward the exits afterwards
    if (name == "SA") CHECK(most == 1);  // one instruction a step through the filter
  }
}

TEST_CASE("MVP leaves alone a pair that never meets") {
  // Parallel tracks 40 NM apart, and a pair whose tracks cross far apart in time.
  for (const Scenario& s : {TwoAircraft({50, 20, 50, 200, 450}, {90, 20, 90, 200, 450}),
                            TwoAircraft({20, 100, 200, 100, 450}, {150, 10, 150, 200, 400})}) {
    for (const std::string& name : EnvNames()) {
      INFO(name);
      std::unique_ptr<Env> env = MakeEnv(name, 2);
      OwnedBuffers b(env->spec());
      REQUIRE(env->ResetToScenario(s, b.view()).ok());
      std::vector<float> actions(env->spec().num_agents * env->spec().action_dim, 7.0f);
      MvpJointAction(*env, MvpConfig{}, actions.data());
      CHECK(actions == NoActionJoint(env->spec()));
      const EpisodeMetrics m = Run(env.get(), true);
      CHECK(m.actions == 0);
      CHECK(m.intrusions == 0);
    }
  }
}

TEST_CASE("MVP turns within the env's limit and writes the no-action values for absent aircraft") {
  std::unique_ptr<Env> env = MakeEnv("PA", 20);
  OwnedBuffers b(env->spec());
  REQUIRE(env->Reset(3, b.view()).ok());
  std::vector<float> actions(20);
  while (!env->episode_over()) {
    MvpJointAction(*env, MvpConfig{}, actions.data());
    for (int i = 0; i < 20; ++i) {
      CHECK(actions[i] >= -1.0f);
      CHECK(actions[i] <= 1.0f);
      if (!env->sim().present(i)) CHECK(actions[i] == 0.0f);
    }
    env->Step(actions.data(), b.view());
  }
}

TEST_CASE("MVP removes most of the no-action intrusions of the test scenarios") {
  for (const std::string& name : {std::string("SA"), std::string("PA")}) {
    INFO(name);
    std::unique_ptr<Env> env = MakeEnv(name, 15);
    OwnedBuffers b(env->spec());
    int64_t none = 0, mvp = 0;
    for (uint64_t k = 0; k < 20; ++k) {
      uint64_t seed;
      REQUIRE(ScenarioSeed(ScenarioSet::kTest, 15, k, &seed).ok());
      REQUIRE(env->Reset(seed, b.view()).ok());
      none += Run(env.get(), false).intrusions;
      REQUIRE(env->Reset(seed, b.view()).ok());
      const EpisodeMetrics m = Run(env.get(), true);
      mvp += m.intrusions;
      CHECK(m.aircraft_exited == 15);
    }
    CHECK(none > 200);
    CHECK(mvp * 5 < none);
  }
}

}  // namespace
}  // namespace atcsim
