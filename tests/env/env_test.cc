#include "server/env/env.h"

#include <catch2/catch.hpp>
#include <climits>
#include <cmath>
#include <cstring>
#include <utility>

#include "server/core/rng.h"
#include "tests/env/env_test_util.h"

namespace atcsim {
namespace {

using testing::Crafted;
using testing::MakeEnv;

// Aircraft 0 exits after one step (5.5 NM out at 450 kt), aircraft 1 after two (6.1 NM), and
// aircraft 2 needs many steps.
Scenario StaggeredExits() {
  return Crafted({{50, 50, 50, 55.5, 450}, {20, 50, 20, 43.9, 450}, {90, 90, 90, 20, 450}});
}

TEST_CASE("Individual termination: each agent's exit step is its last transition") {
  auto env = MakeEnv("SA", 3, 2, TerminationMode::kIndividual);
  OwnedBuffers b(env->spec());
  REQUIRE(env->ResetToScenario(StaggeredExits(), b.view()).ok());
  CHECK(b.active == std::vector<uint8_t>{1, 1, 1});
  const std::vector<float> none = NoActionJoint(env->spec());
  REQUIRE(env->Step(none.data(), b.view()).ok());
  CHECK(b.active == std::vector<uint8_t>{1, 1, 1});
  CHECK(b.terminated == std::vector<uint8_t>{1, 0, 0});
  CHECK(b.obs[2] == Approx(4.875));  // its final observation: distance to exit
  REQUIRE(env->Step(none.data(), b.view()).ok());
  CHECK(b.active == std::vector<uint8_t>{0, 1, 1});
  CHECK(b.terminated == std::vector<uint8_t>{0, 1, 0});
  CHECK(b.reward[0] == 0.0f);
  for (int k = 0; k < env->spec().obs_dim; ++k) REQUIRE(b.obs[k] == 0.0f);
  REQUIRE(env->Step(none.data(), b.view()).ok());
  CHECK(b.active == std::vector<uint8_t>{0, 0, 1});
  CHECK(b.terminated == std::vector<uint8_t>{0, 0, 0});
  int steps = 3;
  while (!env->episode_over()) {
    REQUIRE(env->Step(none.data(), b.view()).ok());
    ++steps;
  }
  CHECK(b.terminated == std::vector<uint8_t>{0, 0, 1});
  CHECK(b.truncated == std::vector<uint8_t>{0, 0, 0});
  CHECK(env->metrics().terminated);
  CHECK(env->metrics().steps == steps);
  CHECK(env->metrics().aircraft_exited == 3);
}

TEST_CASE("Global termination: exits are not terminal, all get it when the episode ends") {
  auto env = MakeEnv("SA", 4, 2, TerminationMode::kGlobal);
  OwnedBuffers b(env->spec());
  // StaggeredExits plus a fourth aircraft that mirrors the third, so the last two exit together.
  Scenario s = StaggeredExits();
  s.aircraft.push_back({30, 90, 30, 20, 450});
  REQUIRE(env->ResetToScenario(s, b.view()).ok());
  const std::vector<float> none = NoActionJoint(env->spec());
  REQUIRE(env->Step(none.data(), b.view()).ok());
  CHECK(b.terminated == std::vector<uint8_t>{0, 0, 0, 0});
  CHECK(b.active == std::vector<uint8_t>{1, 1, 1, 1});
  REQUIRE(env->Step(none.data(), b.view()).ok());
  CHECK(b.terminated == std::vector<uint8_t>{0, 0, 0, 0});
  CHECK(b.active == std::vector<uint8_t>{0, 1, 1, 1});
  REQUIRE(env->Step(none.data(), b.view()).ok());
  CHECK(b.terminated == std::vector<uint8_t>{0, 0, 0, 0});
  CHECK(b.active == std::vector<uint8_t>{0, 0, 1, 1});
  while (!env->episode_over()) {
    REQUIRE(env->Step(none.data(), b.view()).ok());
    if (!env->episode_over()) REQUIRE(b.terminated == std::vector<uint8_t>{0, 0, 0, 0});
  }
  CHECK(b.active == std::vector<uint8_t>{0, 0, 1, 1});
  CHECK(b.terminated == std::vector<uint8_t>{0, 0, 1, 1});
  CHECK(b.truncated == std::vector<uint8_t>{0, 0, 0, 0});
  CHECK(env->metrics().terminated);
}

TEST_CASE("The episode return is the sum of the step rewards") {
  for (const std::string& name : EnvNames()) {
    auto env = MakeEnv(name, 10, 4);
    OwnedBuffers b(env->spec());
    Rng rng(17);
    std::vector<float> a(10 * env->spec().action_dim);
    for (uint64_t seed = 0; seed < 3; ++seed) {
      REQUIRE(env->Reset(seed, b.view()).ok());
      double sum = 0;
      int nonzero = 0;
      while (!env->episode_over()) {
        for (float& v : a) v = static_cast<float>(rng.Uniform(-1, 1));
        REQUIRE(env->Step(a.data(), b.view()).ok());
        // The shared reward: every active slot gets the same value.
        float step_reward = 0.0f;
        for (int i = 0; i < 10; ++i) {
          if (b.active[i]) step_reward = b.reward[i];
        }
        for (int i = 0; i < 10; ++i) {
          if (b.active[i]) REQUIRE(b.reward[i] == step_reward);
        }
        sum += step_reward;
        nonzero += step_reward != 0.0f;
      }
      INFO(name << " seed " << seed);
      CHECK(nonzero > 1);
      CHECK(env->metrics().episode_return == sum);
    }
  }
}

TEST_CASE("Truncation marks the agents still present") {
  EnvConfig c;
  REQUIRE(MakeEnvConfig("PA", &c).ok());
  c.scenario.num_aircraft = 3;
  c.max_time_s = 10;  // two steps
  std::unique_ptr<Env> env;
  REQUIRE(Env::Create(c, &env).ok());
  OwnedBuffers b(env->spec());
  REQUIRE(env->ResetToScenario(StaggeredExits(), b.view()).ok());
  const std::vector<float> none = NoActionJoint(env->spec());
  REQUIRE(env->Step(none.data(), b.view()).ok());
  CHECK(b.truncated == std::vector<uint8_t>{0, 0, 0});
  REQUIRE(env->Step(none.data(), b.view()).ok());
  CHECK(env->episode_over());
  CHECK(b.terminated == std::vector<uint8_t>{0, 1, 0});  // aircraft 1 exited on this step
  CHECK(b.truncated == std::vector<uint8_t>{0, 0, 1});
  CHECK(env->metrics().truncated);
  CHECK_FALSE(env->metrics().terminated);
  CHECK(env->Step(none.data(), b.view()).code() == StatusCode::kFailedPrecondition);
}

TEST_CASE("An episode whose last aircraft exits at the time limit is terminated, not truncated") {
  EnvConfig c;
  REQUIRE(MakeEnvConfig("PA", &c).ok());
  c.scenario.num_aircraft = 2;
  c.max_time_s = 5;  // one step, in which both exit
  std::unique_ptr<Env> env;
  REQUIRE(Env::Create(c, &env).ok());
  OwnedBuffers b(env->spec());
  REQUIRE(
      env->ResetToScenario(Crafted({{50, 50, 50, 55.5, 450}, {90, 50, 90, 44.5, 450}}), b.view())
          .ok());
  const std::vector<float> none = NoActionJoint(env->spec());
  REQUIRE(env->Step(none.data(), b.view()).ok());
  CHECK(env->episode_over());
  CHECK(b.terminated == std::vector<uint8_t>{1, 1});
  CHECK(b.truncated == std::vector<uint8_t>{0, 0});
  CHECK(env->metrics().terminated);
  CHECK_FALSE(env->metrics().truncated);
}

TEST_CASE("A departed aircraft gets no reward, no turn and no action count") {
  auto env = MakeEnv("PA", 3, 2);
  OwnedBuffers b(env->spec());
  REQUIRE(env->ResetToScenario(StaggeredExits(), b.view()).ok());
  const std::vector<float> none = NoActionJoint(env->spec());
  REQUIRE(env->Step(none.data(), b.view()).ok());  // aircraft 0 exits
  const double heading = env->sim().heading_deg(0);
  const float turns[] = {1.0f, 0.0f, 0.5f};
  REQUIRE(env->Step(turns, b.view()).ok());
  CHECK(env->last_executed() == std::vector<int>{2});
  CHECK(env->metrics().actions == 1);
  CHECK(env->metrics().actions_per_aircraft == std::vector<int32_t>{0, 0, 1});
  CHECK(env->sim().heading_deg(0) == heading);
  CHECK(b.reward[2] < 0.0f);  // the turn's cost
  CHECK(b.reward[0] == 0.0f);
}

TEST_CASE("No-action episodes end by 350 steps, every aircraft exiting") {
  auto env = MakeEnv("SA", 20, 4);
  OwnedBuffers b(env->spec());
  const std::vector<float> none = NoActionJoint(env->spec());
  for (uint64_t seed = 0; seed < 30; ++seed) {
    REQUIRE(env->Reset(seed, b.view()).ok());
    while (!env->episode_over()) REQUIRE(env->Step(none.data(), b.view()).ok());
    CHECK(env->metrics().terminated);
    CHECK(env->metrics().steps <= 350);
    CHECK(env->metrics().actions == 0);
    CHECK(env->metrics().aircraft_exited == 20);
    CHECK(env->metrics().distance_overhead < 0.02);
  }
}

TEST_CASE("PL20 counts intrusions exactly as four 5 s sub-steps") {
  auto pl20 = MakeEnv("PL20", 15, 4);
  auto pl5 = MakeEnv("PL5", 15, 4);
  OwnedBuffers b20(pl20->spec()), b5(pl5->spec());
  const std::vector<float> none = NoActionJoint(pl5->spec());
  int64_t total = 0;
  for (uint64_t seed = 0; seed < 40; ++seed) {
    REQUIRE(pl20->Reset(seed, b20.view()).ok());
    REQUIRE(pl5->Reset(seed, b5.view()).ok());
    while (!pl20->episode_over()) {
      REQUIRE(pl20->Step(none.data(), b20.view()).ok());
      for (int k = 0; k < 4 && !pl5->episode_over(); ++k) {
        REQUIRE(pl5->Step(none.data(), b5.view()).ok());
      }
      REQUIRE(pl20->metrics().intrusions == pl5->metrics().intrusions);
    }
    CHECK(pl5->episode_over());
    CHECK(pl20->sim().time_s() == pl5->sim().time_s());
    total += pl20->metrics().intrusions;
  }
  CHECK(total > 0);  // the comparison saw intrusions at all
}

TEST_CASE("PL20 truncates after 88 steps at exactly 1750 s") {
  EnvConfig c;
  REQUIRE(MakeEnvConfig("PL20", &c).ok());
  c.scenario.num_aircraft = 2;
  std::unique_ptr<Env> env;
  REQUIRE(Env::Create(c, &env).ok());
  OwnedBuffers b(env->spec());
  // Two aircraft circling: full right turns every step never reach the exit.
  REQUIRE(
      env->ResetToScenario(Crafted({{30, 30, 30, 120, 400}, {90, 90, 90, 0, 400}}), b.view()).ok());
  const float turn[] = {1.0f, 1.0f};
  while (!env->episode_over()) REQUIRE(env->Step(turn, b.view()).ok());
  CHECK(env->metrics().steps == 88);
  CHECK(env->sim().time_s() == 1750.0);
  CHECK(env->metrics().truncated);
  CHECK(b.truncated == std::vector<uint8_t>{1, 1});
}

TEST_CASE("SA executes at most one action per step, the highest priority") {
  auto env = MakeEnv("SA", 3, 2);
  OwnedBuffers b(env->spec());
  REQUIRE(env->ResetToScenario(StaggeredExits(), b.view()).ok());
  const float joint[] = {0.3f, 0.44f, 0.5f, -0.2f, 0.9f, 0.1f};
  const double before = env->sim().heading_deg(2);
  REQUIRE(env->Step(joint, b.view()).ok());
  CHECK(env->last_executed() == std::vector<int>{2});
  CHECK(env->sim().heading_deg(2) == Approx(before + 0.1f * 22.5));
  CHECK(env->metrics().actions == 1);
  CHECK(env->metrics().actions_per_aircraft == std::vector<int32_t>{0, 0, 1});
  const float negative[] = {-0.7f, 0.5f, -0.1f, 0.5f, -0.4f, 0.5f};
  REQUIRE(env->Step(negative, b.view()).ok());
  CHECK(env->last_executed().empty());
}

TEST_CASE("SA with priority_k = 2 executes the two highest priorities") {
  auto env =
      MakeEnv("SA", 3, 2, TerminationMode::kIndividual, [](EnvConfig& c) { c.priority_k = 2; });
  OwnedBuffers b(env->spec());
  REQUIRE(env->ResetToScenario(StaggeredExits(), b.view()).ok());
  // Priorities 0.3, 0.9, 0.5 with distinct turns: aircraft 1 then 2 execute.
  const float joint[] = {0.3f, 0.44f, 0.9f, -0.2f, 0.5f, 0.1f};
  const double h1 = env->sim().heading_deg(1), h2 = env->sim().heading_deg(2);
  const double h0 = env->sim().heading_deg(0);
  REQUIRE(env->Step(joint, b.view()).ok());
  CHECK(env->last_executed() == std::vector<int>{1, 2});
  CHECK(env->sim().heading_deg(0) == h0);
  CHECK(env->sim().heading_deg(1) == Approx(std::fmod(h1 - 0.2f * 22.5 + 360.0, 360.0)));
  CHECK(env->sim().heading_deg(2) == Approx(h2 + 0.1f * 22.5));
  CHECK(env->metrics().actions == 2);
  // Aircraft 0 left in the first step: its top priority is ignored, the other two execute,
  // the higher first.
  const float departed_top[] = {0.9f, 0.5f, 0.2f, 0.5f, 0.7f, 0.5f};
  REQUIRE(env->Step(departed_top, b.view()).ok());
  CHECK(env->last_executed() == std::vector<int>{2, 1});
  const float one_negative[] = {0.9f, 0.5f, -0.1f, 0.5f, 0.7f, 0.5f};
  REQUIRE(env->Step(one_negative, b.view()).ok());
  CHECK(env->last_executed() == std::vector<int>{2});
}

TEST_CASE("Departed agents cannot win the priority filter") {
  auto env = MakeEnv("SA", 3, 2);
  OwnedBuffers b(env->spec());
  REQUIRE(env->ResetToScenario(StaggeredExits(), b.view()).ok());
  const std::vector<float> none = NoActionJoint(env->spec());
  REQUIRE(env->Step(none.data(), b.view()).ok());  // aircraft 0 exits
  const float joint[] = {1.0f, 1.0f, 0.1f, 0.2f, -1.0f, 0.0f};
  REQUIRE(env->Step(joint, b.view()).ok());
  CHECK(env->last_executed() == std::vector<int>{1});
}

TEST_CASE("Bad actions are refused and change nothing") {
  auto env = MakeEnv("SA", 3, 2);
  OwnedBuffers b(env->spec());
  std::vector<float> a = NoActionJoint(env->spec());
  CHECK(env->Step(a.data(), b.view()).code() == StatusCode::kFailedPrecondition);
  REQUIRE(env->Reset(3, b.view()).ok());
  const std::vector<float> obs_before = b.obs;
  const double x_before = env->sim().x(0);
  SECTION("NaN") {
    a[3] = NAN;
    Status s = env->Step(a.data(), b.view());
    CHECK(s.code() == StatusCode::kInvalidArgument);
    CHECK_THAT(s.message(), Catch::Contains("actions[1].turn=nan"));
    CHECK(s.field() == "actions[1].turn");
  }
  SECTION("out of bounds") {
    a[4] = 1.5f;
    CHECK_THAT(env->Step(a.data(), b.view()).message(), Catch::Contains("actions[2].priority=1.5"));
  }
  SECTION("infinite") {
    a[0] = -INFINITY;
    CHECK_THAT(env->Step(a.data(), b.view()).message(), Catch::Contains("actions[0].priority"));
  }
  CHECK(env->sim().x(0) == x_before);
  CHECK(env->metrics().steps == 0);
  CHECK(b.obs == obs_before);
}

TEST_CASE("Resetting to a scenario of the wrong size is refused") {
  auto env = MakeEnv("SA", 3, 2);
  OwnedBuffers b(env->spec());
  Status s =
      env->ResetToScenario(Crafted({{50, 50, 0, 50, 450}, {60, 60, 120, 60, 450}}), b.view());
  CHECK_THAT(s.message(), Catch::Contains("must equal the env's num_aircraft 3"));
  CHECK_FALSE(env->started());
}

TEST_CASE("Same seed and actions give the same bits, different seeds differ") {
  for (const std::string& name : EnvNames()) {
    auto e1 = MakeEnv(name, 10, 4), e2 = MakeEnv(name, 10, 4), e3 = MakeEnv(name, 10, 4);
    OwnedBuffers b1(e1->spec()), b2(e2->spec()), b3(e3->spec());
    REQUIRE(e1->Reset(77, b1.view()).ok());
    REQUIRE(e2->Reset(77, b2.view()).ok());
    REQUIRE(e3->Reset(78, b3.view()).ok());
    CHECK(b1.obs != b3.obs);
    Rng rng(5);
    std::vector<float> a(10 * e1->spec().action_dim);
    while (!e1->episode_over()) {
      for (float& v : a) v = static_cast<float>(rng.Uniform(-1, 1));
      REQUIRE(e1->Step(a.data(), b1.view()).ok());
      REQUIRE(e2->Step(a.data(), b2.view()).ok());
      REQUIRE(std::memcmp(b1.obs.data(), b2.obs.data(), b1.obs.size() * 4) == 0);
      REQUIRE(std::memcmp(b1.reward.data(), b2.reward.data(), b1.reward.size() * 4) == 0);
    }
    CHECK(e2->episode_over());
  }
}

TEST_CASE("The spatial grid gives all pairs' bits in every env") {
  // At the density of M = 20 in 120 NM, random actions to the end of each episode.
  for (const std::string& name : EnvNames()) {
    for (const int m : {40, 150}) {
      const double side = 120.0 * std::sqrt(m / 20.0);
      for (uint64_t seed = 0; seed < 8; ++seed) {
        const auto sized = [&](EnvConfig& c) { c.scenario.sector_size_nm = side; };
        auto grid = MakeEnv(name, m, 4, TerminationMode::kIndividual, sized);
        auto all_pairs = MakeEnv(name, m, 4, TerminationMode::kIndividual, sized);
        grid->set_grid_min_present(0);
        all_pairs->set_grid_min_present(INT_MAX);
        OwnedBuffers g(grid->spec()), a(all_pairs->spec());
        REQUIRE(grid->Reset(seed, g.view()).ok());
        REQUIRE(all_pairs->Reset(seed, a.view()).ok());
        Rng rng(seed + 9);
        std::vector<float> actions(static_cast<size_t>(m) * grid->spec().action_dim);
        while (!grid->episode_over()) {
          REQUIRE(std::memcmp(g.obs.data(), a.obs.data(), g.obs.size() * 4) == 0);
          for (float& v : actions) v = static_cast<float>(rng.Uniform(-1, 1));
          REQUIRE(grid->Step(actions.data(), g.view()).ok());
          REQUIRE(all_pairs->Step(actions.data(), a.view()).ok());
          REQUIRE(std::memcmp(g.reward.data(), a.reward.data(), g.reward.size() * 4) == 0);
          REQUIRE(g.terminated == a.terminated);
          REQUIRE(g.truncated == a.truncated);
          REQUIRE(g.active == a.active);
        }
        REQUIRE(std::memcmp(g.obs.data(), a.obs.data(), g.obs.size() * 4) == 0);
        REQUIRE(all_pairs->episode_over());
        REQUIRE(grid->metrics().intrusions == all_pairs->metrics().intrusions);
      }
    }
  }
}

TEST_CASE("Every observation lies in the spec's feature ranges") {
  // Full turns every step, always the same way or at random, so aircraft wander as far as the
  // horizon lets them; absent slots (zeros) are checked too.
  for (const std::string& name : EnvNames()) {
    for (int mode = 0; mode < 2; ++mode) {
      auto env = MakeEnv(name, 20, 4);
      const EnvSpec& spec = env->spec();
      OwnedBuffers b(spec);
      REQUIRE(env->Reset(3 + mode, b.view()).ok());
      Rng rng(11);
      std::vector<float> a(20 * spec.action_dim);
      int checked = 0, outside = 0;
      while (true) {
        for (size_t k = 0; k < b.obs.size(); ++k) {
          const FeatureSpec& f = spec.obs_features[k % spec.obs_dim];
          outside += !(b.obs[k] >= f.low && b.obs[k] <= f.high);
          ++checked;
        }
        if (env->episode_over()) break;
        for (float& v : a) v = mode == 0 ? 1.0f : (rng.Uniform(-1, 1) < 0 ? -1.0f : 1.0f);
        REQUIRE(env->Step(a.data(), b.view()).ok());
      }
      INFO(name << " mode " << mode);
      CHECK(checked > 0);
      CHECK(outside == 0);
    }
  }
}

TEST_CASE("CreateMany builds envs that share one spec and step like separate ones") {
  EnvConfig c;
  REQUIRE(MakeEnvConfig("PA", &c).ok());
  c.scenario.num_aircraft = 6;
  std::vector<std::unique_ptr<Env>> envs;
  REQUIRE(Env::CreateMany(c, 3, &envs).ok());
  REQUIRE(envs.size() == 3);
  CHECK(&envs[0]->spec() == &envs[2]->spec());
  std::unique_ptr<Env> alone;
  REQUIRE(Env::Create(c, &alone).ok());
  CHECK(alone->spec().obs_dim == envs[1]->spec().obs_dim);
  CHECK(alone->spec().obs_features.size() == envs[1]->spec().obs_features.size());
  OwnedBuffers shared(envs[1]->spec()), own(alone->spec());
  REQUIRE(envs[1]->Reset(9, shared.view()).ok());
  REQUIRE(alone->Reset(9, own.view()).ok());
  std::vector<float> a(6, 0.3f);
  for (int k = 0; k < 20; ++k) {
    REQUIRE(envs[1]->Step(a.data(), shared.view()).ok());
    REQUIRE(alone->Step(a.data(), own.view()).ok());
  }
  CHECK(std::memcmp(shared.obs.data(), own.obs.data(), own.obs.size() * 4) == 0);

  c.num_neighbours = -1;
  const Status bad = Env::CreateMany(c, 2, &envs);
  CHECK(bad.code() == StatusCode::kInvalidArgument);
  CHECK_THAT(bad.message(), Catch::Contains("num_neighbours"));
  CHECK(envs.size() == 3);  // a refused call leaves the output alone
}

TEST_CASE("A pilot delay starts an instruction's turn that many steps later") {
  // PA (no priority filter): every agent's action is its turn; action 1.0 = +22.5 deg. With a
  // delay of 2 steps, the turn given in step 0 starts at the start of step 2.
  auto env = MakeEnv("PA", 2, 1, TerminationMode::kIndividual,
                     [](EnvConfig& c) { c.pilot_delay_steps = 2; });
  OwnedBuffers b(env->spec());
  REQUIRE(
      env->ResetToScenario(Crafted({{0, 0, 100, 0, 360}, {0, 50, -100, 50, 360}}), b.view()).ok());
  std::vector<float> turn = {1.0f, 0.0f};
  const std::vector<float> none = NoActionJoint(env->spec());
  REQUIRE(env->Step(turn.data(), b.view()).ok());
  CHECK(env->metrics().actions == 1);  // counted when given
  CHECK(env->last_executed() == std::vector<int>{0});
  CHECK(env->sim().heading_deg(0) == 90.0);
  REQUIRE(env->Step(none.data(), b.view()).ok());
  CHECK(env->sim().heading_deg(0) == 90.0);
  CHECK(env->sim().y(0) == 0.0);  // two steps of 0.5 NM due east
  REQUIRE(env->Step(none.data(), b.view()).ok());
  CHECK(env->sim().heading_deg(0) == 112.5);
  CHECK(env->sim().x(0) == Approx(1.0 + 0.5 * std::sin(112.5 * M_PI / 180.0)));
  CHECK(env->metrics().actions == 1);
  SECTION("a reset drops the turns not started") {
    REQUIRE(env->Step(turn.data(), b.view()).ok());
    REQUIRE(env->ResetToScenario(Crafted({{0, 0, 100, 0, 360}, {0, 50, -100, 50, 360}}), b.view())
                .ok());
    for (int k = 0; k < 3; ++k) REQUIRE(env->Step(none.data(), b.view()).ok());
    CHECK(env->sim().heading_deg(0) == 90.0);
  }
}

TEST_CASE("The realism options are config params, refused out of range") {
  EnvConfig c;
  REQUIRE(MakeEnvConfig("SA", &c).ok());
  REQUIRE(SetConfigParam("pilot_delay_steps", 3, &c).ok());
  REQUIRE(SetConfigParam("sim.turn_rate_deg_s", 3, &c).ok());
  CHECK(c.pilot_delay_steps == 3);
  CHECK(c.sim.turn_rate_deg_s == 3.0);
  c.pilot_delay_steps = -1;
  CHECK_THAT(ValidateEnvConfig(c).message(), Catch::Contains("pilot_delay_steps=-1"));
}

}  // namespace
}  // namespace atcsim
