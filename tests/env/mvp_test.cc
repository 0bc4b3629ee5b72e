#include "server/env/mvp.h"

#include <catch2/catch.hpp>
#include <cmath>
#include <vector>

#include "tests/env/env_test_util.h"

namespace atcsim {
namespace {

using testing::Crafted;
using testing::MakeEnv;

// Runs the episode from the env's state under the resolver (or no action).
EpisodeMetrics Run(Env* env, bool mvp, int* max_turns_in_a_step = nullptr) {
  if (!mvp) return testing::RunUnder(env, nullptr, max_turns_in_a_step);
  return testing::RunUnder(
      env, [](const Env& e, float* actions) { MvpJointAction(e, MvpConfig{}, actions); },
      max_turns_in_a_step);
}

// A head-on pair on one line, 100 NM apart, each exiting behind the other.
const Scenario kHeadOn = Crafted({{50, 100, 200, 100, 450}, {150, 100, 0, 100, 450}});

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
  for (const Scenario& s : {Crafted({{50, 20, 50, 200, 450}, {90, 20, 90, 200, 450}}),
                            Crafted({{20, 100, 200, 100, 450}, {150, 10, 150, 200, 400}})}) {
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

// From the definition: whether aircraft i flying (vx, vy) kt would lose `zone_nm` of separation
// with a present aircraft within `lookahead_s`, or has already.
bool ConflictReference(const Simulator& sim, int i, double vx, double vy, double zone_nm,
                       double lookahead_s) {
  for (int j : sim.present_list()) {
    if (j == i) continue;
    const double rx = sim.x(j) - sim.x(i), ry = sim.y(j) - sim.y(i);
    const double ux = sim.vx_kt(j) - vx, uy = sim.vy_kt(j) - vy;
    if (std::hypot(rx, ry) < zone_nm) return true;
    const double u2 = ux * ux + uy * uy;
    if (u2 == 0) continue;
    const double t_h = -(rx * ux + ry * uy) / u2;
    if (t_h > 0 && t_h * 3600 < lookahead_s && std::hypot(rx + ux * t_h, ry + uy * t_h) < zone_nm) {
      return true;
    }
  }
  return false;
}

TEST_CASE("MVP turns back toward the exit only on a clear course, and resolutions come first") {
  const MvpConfig mvp;
  const double zone = 5.0 * mvp.margin;
  for (const std::string& name : {std::string("PA"), std::string("SA")}) {
    INFO(name);
    std::unique_ptr<Env> env = MakeEnv(name, 15);
    const int dim = env->spec().action_dim;
    OwnedBuffers b(env->spec());
    int turned_back = 0, held_back = 0, resolving_steps = 0;
    for (uint64_t k = 0; k < 6; ++k) {
      uint64_t seed;
      REQUIRE(ScenarioSeed(ScenarioSet::kTest, 15, k, &seed).ok());
      REQUIRE(env->Reset(seed, b.view()).ok());
      std::vector<float> actions(15 * dim);
      while (!env->episode_over()) {
        const Simulator& sim = env->sim();
        MvpJointAction(*env, mvp, actions.data());
        int best = -1;
        bool any_resolution = false;
        for (int i : sim.present_list()) {
          const float turn = actions[i * dim + dim - 1];
          const bool conflict = ConflictReference(sim, i, sim.vx_kt(i), sim.vy_kt(i),
                                                  zone * (1 - 1e-9), mvp.lookahead_s);
          any_resolution |= conflict && turn != 0;
          if (dim == 2 && actions[i * dim] >= 0 &&
              (best < 0 || actions[i * dim] > actions[best * dim])) {
            best = i;
          }
          const double dx = sim.exit_x(i) - sim.x(i), dy = sim.exit_y(i) - sim.y(i);
          const double h = std::atan2(dx, dy), v = sim.speed_kt(i);
          const bool direct_clear = !ConflictReference(sim, i, v * std::sin(h), v * std::cos(h),
                                                       zone * (1 + 1e-9), mvp.lookahead_s);
          if (!ConflictReference(sim, i, sim.vx_kt(i), sim.vy_kt(i), zone * (1 + 1e-9),
                                 mvp.lookahead_s) &&
              std::fabs(sim.DriftDeg(i)) > mvp.min_turn_deg + 1e-6) {
            if (turn != 0) {
              CHECK(direct_clear);
              ++turned_back;
            } else if (!direct_clear) {
              ++held_back;
            }
          }
        }
        if (dim == 2 && any_resolution) {
          ++resolving_steps;
          REQUIRE(best >= 0);  // the filter's choice is an aircraft in conflict
          CHECK(ConflictReference(sim, best, sim.vx_kt(best), sim.vy_kt(best), zone * (1 + 1e-9),
                                  mvp.lookahead_s));
        }
        env->Step(actions.data(), b.view());
      }
    }
    CHECK(turned_back > 0);  // both branches were seen
    CHECK(held_back > 0);
    if (name == "SA") CHECK(resolving_steps > 0);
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
