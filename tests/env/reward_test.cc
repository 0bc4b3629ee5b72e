#include "server/env/reward.h"

#include <catch2/catch.hpp>
#include <cmath>

#include "tests/env/env_test_util.h"

namespace atcsim {
namespace {

using testing::Crafted;
using testing::MakeEnv;

// Two aircraft on parallel northbound tracks 4 NM apart: one intrusion per sub-step.
Scenario ParallelIntruders() { return Crafted({{30, 30, 30, 120, 450}, {34, 30, 34, 120, 450}}); }

// A two-aircraft env of the named kind, one neighbour observed, each agent with its own reward.
std::unique_ptr<Env> TwoWithOwnRewards(const std::string& name) {
  EnvConfig c;
  REQUIRE(MakeEnvConfig(name, &c).ok());
  c.scenario.num_aircraft = 2;
  c.num_neighbours = 1;
  c.reward.individual = 1;
  std::unique_ptr<Env> env;
  REQUIRE(Env::Create(c, &env).ok());
  return env;
}

TEST_CASE("Intrusion term: -1 per intrusion per sub-step") {
  auto env = MakeEnv("SA", 2, 1);
  OwnedBuffers b(env->spec());
  REQUIRE(env->ResetToScenario(ParallelIntruders(), b.view()).ok());
  const std::vector<float> none = NoActionJoint(env->spec());
  REQUIRE(env->Step(none.data(), b.view()).ok());
  CHECK(env->last_reward_terms().intrusion == -1.0);
  CHECK(env->last_reward_terms().drift == Approx(0.0).margin(1e-12));
  CHECK(env->last_reward_terms().priority == 0.0);
  CHECK(b.reward[0] == Approx(-1.0));
  CHECK(b.reward[1] == b.reward[0]);  // shared
}

TEST_CASE("Priority term: -0.01 per agent with priority > 0, executed or not") {
  auto env = MakeEnv("SA", 2, 1);
  OwnedBuffers b(env->spec());
  REQUIRE(env->ResetToScenario(Crafted({{30, 30, 30, 120, 450}, {80, 30, 80, 120, 450}}), b.view())
              .ok());
  const float joint[] = {0.5f, 0.0f, 0.2f, 0.0f};  // turn 0: nothing executes
  REQUIRE(env->Step(joint, b.view()).ok());
  CHECK(env->last_reward_terms().priority == Approx(-0.02));
  CHECK(env->last_executed().empty());
  const float zero_priority[] = {0.0f, 0.0f, -0.3f, 0.0f};
  REQUIRE(env->Step(zero_priority, b.view()).ok());
  CHECK(env->last_reward_terms().priority == 0.0);
}

TEST_CASE("Turn-size and drift terms") {
  auto env = MakeEnv("PA", 2, 1);
  OwnedBuffers b(env->spec());
  REQUIRE(env->ResetToScenario(Crafted({{30, 30, 30, 120, 450}, {80, 30, 80, 120, 450}}), b.view())
              .ok());
  const float joint[] = {0.5f, 0.0f};  // 11.25 deg right for aircraft 0
  REQUIRE(env->Step(joint, b.view()).ok());
  const RewardTerms& t = env->last_reward_terms();
  CHECK(t.turn_size == Approx(-0.1 * 0.5));
  const double drift_sum = std::fabs(env->sim().DriftDeg(0)) + std::fabs(env->sim().DriftDeg(1));
  CHECK(drift_sum == Approx(11.25).epsilon(0.05));
  CHECK(t.drift == Approx(-0.1 * drift_sum / 180.0));
  CHECK(t.action_cost == 0.0);
  CHECK(b.reward[0] == Approx(t.total()));
}

TEST_CASE("Fixed action cost and the 1 degree threshold in PL5") {
  auto env = MakeEnv("PL5", 2, 1);
  OwnedBuffers b(env->spec());
  REQUIRE(env->ResetToScenario(Crafted({{30, 30, 30, 120, 450}, {80, 30, 80, 120, 450}}), b.view())
              .ok());
  const float small = static_cast<float>(0.99 / 22.5), big = static_cast<float>(1.01 / 22.5);
  const float below[] = {small, -small};
  REQUIRE(env->Step(below, b.view()).ok());
  CHECK(env->last_executed().empty());
  CHECK(env->last_reward_terms().action_cost == 0.0);
  const float above[] = {big, -big};
  REQUIRE(env->Step(above, b.view()).ok());
  CHECK(env->last_executed() == (std::vector<int>{0, 1}));
  CHECK(env->last_reward_terms().action_cost == Approx(-0.2));
  CHECK(env->metrics().actions == 2);
}

TEST_CASE("PA and RE execute any non-zero turn") {
  const float tiny = 0.01f;  // 0.225 degrees
  for (const char* name : {"PA", "RE"}) {
    auto env = MakeEnv(name, 2, 1);
    OwnedBuffers b(env->spec());
    REQUIRE(env->ResetToScenario(ParallelIntruders(), b.view()).ok());
    const float joint[] = {tiny, 0.0f};
    REQUIRE(env->Step(joint, b.view()).ok());
    CHECK(env->last_executed() == std::vector<int>{0});
  }
}

TEST_CASE("PL5 executes a turn of exactly min_turn_deg and drops a smaller one") {
  EnvConfig c;
  REQUIRE(MakeEnvConfig("PL5", &c).ok());
  c.scenario.num_aircraft = 2;
  REQUIRE(SetConfigParam("min_turn_deg", 11.25, &c).ok());  // action 0.5 x 22.5, exactly
  std::unique_ptr<Env> env;
  REQUIRE(Env::Create(c, &env).ok());
  OwnedBuffers b(env->spec());
  REQUIRE(env->ResetToScenario(ParallelIntruders(), b.view()).ok());
  const float joint[] = {0.5f, std::nextafter(0.5f, 0.0f)};
  REQUIRE(env->Step(joint, b.view()).ok());
  CHECK(env->last_executed() == std::vector<int>{0});
}

TEST_CASE("RE reward: Badea et al.'s per-aircraft sum") {
  auto env = MakeEnv("RE", 2, 1);
  OwnedBuffers b(env->spec());
  REQUIRE(env->ResetToScenario(ParallelIntruders(), b.view()).ok());
  const float none[] = {0.0f, 0.0f};
  REQUIRE(env->Step(none, b.view()).ok());
  const RewardTerms& t = env->last_reward_terms();
  CHECK(t.intrusion == 0.0);
  CHECK(t.drift == 0.0);
  CHECK(t.badea == Approx(2 * (-10.0 + 0.2 * 0.5)).margin(1e-9));
}

TEST_CASE("RE reward with drift: each aircraft's term falls with its drift") {
  auto env = MakeEnv("RE", 2, 1);
  OwnedBuffers b(env->spec());
  REQUIRE(env->ResetToScenario(ParallelIntruders(), b.view()).ok());
  const float turns[] = {1.0f, -0.5f};  // 22.5 and -11.25 degrees off the exit bearing
  REQUIRE(env->Step(turns, b.view()).ok());
  double want = 0;
  for (int i = 0; i < 2; ++i) {
    const double drift_rad = std::fabs(env->sim().DriftDeg(i)) * M_PI / 180.0;
    CHECK(drift_rad > 0.1);
    want += -10.0 * (env->sim().in_intrusion(i) ? 1 : 0) + 0.2 * (0.5 - drift_rad);
  }
  CHECK(env->last_reward_terms().badea == Approx(want).margin(1e-9));
}

TEST_CASE("RE with the individual reward: each agent's own term falls with its own drift") {
  auto env = TwoWithOwnRewards("RE");
  OwnedBuffers b(env->spec());
  REQUIRE(env->ResetToScenario(ParallelIntruders(), b.view()).ok());
  const float turns[] = {1.0f, -0.5f};  // 22.5 and -11.25 degrees off the exit bearing
  REQUIRE(env->Step(turns, b.view()).ok());
  for (int i = 0; i < 2; ++i) {
    INFO("agent " << i);
    const double drift_rad = std::fabs(env->sim().DriftDeg(i)) * M_PI / 180.0;
    CHECK(drift_rad > 0.1);
    // RE's other terms are zero: the agent's reward is its Badea term alone.
    const double want = -10.0 * (env->sim().in_intrusion(i) ? 1 : 0) + 0.2 * (0.5 - drift_rad);
    CHECK(b.reward[i] == Approx(want).margin(1e-6));
  }
}

TEST_CASE("ComputeReward evaluates each coefficient independently") {
  Scenario s = ParallelIntruders();
  Simulator sim(SimConfig{});
  REQUIRE(sim.Reset(s).ok());
  sim.Advance();
  RewardConfig c;
  c.intrusion = -2;
  c.drift = 0;
  c.turn_size = -0.5;
  c.priority = -0.25;
  c.action_cost = -3;
  StepEvents e{3, 2, 0.75, 4};
  DriftCache drift;
  drift.Update(sim);
  RewardTerms t = ComputeReward(c, sim, drift, e);
  CHECK(t.intrusion == -6.0);
  CHECK(t.turn_size == -0.375);
  CHECK(t.priority == -1.0);
  CHECK(t.action_cost == -6.0);
  CHECK(t.drift == 0.0);
  CHECK(t.badea == 0.0);
  CHECK(t.total() == Approx(-13.375));
}

TEST_CASE("Individual reward: each agent its own terms, the shared terms unchanged") {
  EnvConfig c;
  REQUIRE(MakeEnvConfig("SA", &c).ok());
  c.scenario.num_aircraft = 3;
  c.num_neighbours = 2;
  c.reward.priority = -0.1;
  REQUIRE(SetConfigParam("reward.individual", 1, &c).ok());
  std::unique_ptr<Env> env;
  REQUIRE(Env::Create(c, &env).ok());
  OwnedBuffers b(env->spec());
  // 0 and 1 intrude; 2 is far away and turns 11.25 deg; 0 asks with a lower priority.
  REQUIRE(env->ResetToScenario(
                 Crafted({{30, 30, 30, 120, 450}, {34, 30, 34, 120, 450}, {90, 30, 90, 120, 450}}),
                 b.view())
              .ok());
  const float joint[] = {0.2f, 0.0f, -1.0f, 0.0f, 0.5f, 0.5f};
  REQUIRE(env->Step(joint, b.view()).ok());
  REQUIRE(env->last_executed() == std::vector<int>{2});
  const double drift2 = std::fabs(env->sim().DriftDeg(2));
  CHECK(drift2 == Approx(11.25).epsilon(0.05));
  CHECK(b.reward[0] == Approx(-1.0 - 0.1 - 0.1 * std::fabs(env->sim().DriftDeg(0)) / 180));
  CHECK(b.reward[1] == Approx(-1.0 - 0.1 * std::fabs(env->sim().DriftDeg(1)) / 180));
  CHECK(b.reward[2] == Approx(-0.1 - 0.1 * 0.5 - 0.1 * drift2 / 180));
  // The shared terms, and the episode return built from them, are the shared reward's.
  const RewardTerms& t = env->last_reward_terms();
  CHECK(t.intrusion == -1.0);
  CHECK(t.priority == Approx(-0.2));
  CHECK(t.turn_size == Approx(-0.05));
  CHECK(env->metrics().episode_return == Approx(t.total()));
  CHECK(SetConfigParam("reward.individual", 0.5, &c).ok());
  CHECK(ValidateEnvConfig(c).code() == StatusCode::kInvalidArgument);
}

TEST_CASE("Individual reward: an agent that left gets no drift, a departed one nothing") {
  auto env = TwoWithOwnRewards("PA");
  OwnedBuffers b(env->spec());
  // Aircraft 0 is 5.5 NM from its exit (radius 5): it leaves in the first step.
  REQUIRE(env->ResetToScenario(Crafted({{30, 30, 30, 35.5, 450}, {80, 30, 80, 120, 450}}), b.view())
              .ok());
  const float turn_first[] = {1.0f, 0.0f};
  REQUIRE(env->Step(turn_first, b.view()).ok());
  REQUIRE(!env->sim().present(0));
  CHECK(b.reward[0] == Approx(-0.1));  // its executed turn only
  CHECK(b.reward[1] == Approx(0.0).margin(1e-9));
  const float none[] = {0.0f, 0.0f};
  REQUIRE(env->Step(none, b.view()).ok());
  CHECK(b.active[0] == 0);
  CHECK(b.reward[0] == 0.0f);
}

}  // namespace
}  // namespace atcsim
