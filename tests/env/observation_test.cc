#include "server/env/observation.h"

#include <algorithm>
#include <catch2/catch.hpp>
#include <cfloat>
#include <cmath>
#include <cstring>
#include <memory>
#include <tuple>
#include <utility>
#include <vector>

#include "server/core/det_math.h"
#include "server/core/rng.h"
#include "tests/env/env_test_util.h"

namespace atcsim {
namespace {

using testing::Crafted;
using testing::MakeEnv;

// A at (50,50) flying north to (50,120); B at (60,50) flying west to (0,50); both 400 kt.
Scenario CrossingPair() { return Crafted({{50, 50, 50, 120, 400}, {60, 50, 0, 50, 400}}); }

TEST_CASE("Standard observation of a crossing pair matches hand-computed geometry") {
  auto env = MakeEnv("SA", 2, 1);
  OwnedBuffers b(env->spec());
  REQUIRE(env->ResetToScenario(CrossingPair(), b.view()).ok());
  const float* a = b.obs.data();
  CHECK(a[0] == Approx(0.0).margin(1e-7));  // sin drift
  CHECK(a[1] == Approx(1.0));               // cos drift
  CHECK(a[2] == Approx(70.0));              // distance to exit
  CHECK(a[3] == Approx(400.0));             // speed
  CHECK(a[4] == 1.0f);                      // present
  CHECK(a[5] == Approx(10.0));              // dx: B is 10 NM to the right
  CHECK(a[6] == Approx(0.0).margin(1e-6));  // dy
  CHECK(a[7] == Approx(-400.0));            // dvx
  CHECK(a[8] == Approx(-400.0));            // dvy
  CHECK(a[9] == Approx(10.0));              // distance
  CHECK(a[10] == Approx(45.0));             // time to CPA: 4000 / 320000 h
  CHECK(a[11] == Approx(std::sqrt(50.0)));  // CPA at (5, -5)

  const float* o = b.obs.data() + env->spec().obs_dim;  // B, flying west: right is north
  CHECK(o[5] == Approx(0.0).margin(1e-5));              // A is straight ahead...
  CHECK(o[6] == Approx(10.0));                          // ...10 NM
  CHECK(o[7] == Approx(400.0));                         // A moves to B's right
  CHECK(o[8] == Approx(-400.0));                        // and closes
  CHECK(o[10] == Approx(45.0));
}

TEST_CASE("Diverging neighbours have time to CPA 0 and CPA distance = distance") {
  auto env = MakeEnv("PA", 2, 1);
  OwnedBuffers b(env->spec());
  // Both fly away from each other along x.
  REQUIRE(
      env->ResetToScenario(Crafted({{50, 50, 0, 50, 450}, {60, 50, 120, 50, 450}}), b.view()).ok());
  CHECK(b.obs[10] == 0.0f);
  CHECK(b.obs[11] == Approx(10.0));
  CHECK(b.obs[9] == Approx(10.0));
}

TEST_CASE("Neighbours are nearest first, missing ones are zero with present = 0") {
  auto env = MakeEnv("SA", 3, 4);
  OwnedBuffers b(env->spec());
  // Own at (50,50) north; one at 30 NM east, one at 20 NM north.
  REQUIRE(env->ResetToScenario(
                 Crafted({{50, 50, 50, 120, 450}, {80, 50, 120, 50, 450}, {50, 70, 50, 120, 450}}),
                 b.view())
              .ok());
  const float* o = b.obs.data();
  CHECK(o[4] == 1.0f);
  CHECK(o[9] == Approx(20.0));  // nearest: aircraft 2
  CHECK(o[6] == Approx(20.0));  // straight ahead
  CHECK(o[12] == 1.0f);
  CHECK(o[17] == Approx(30.0));  // second: aircraft 1
  CHECK(o[13] == Approx(30.0));  // to the right
  for (int k = 20; k < 36; ++k) CHECK(o[k] == 0.0f);
  // The 1.0 drift of aircraft 1: its exit (120,50) is due east, heading 90: drift 0.
  const float* o1 = b.obs.data() + env->spec().obs_dim;
  CHECK(o1[0] == Approx(0.0).margin(1e-7));
  CHECK(o1[1] == Approx(1.0));
}

TEST_CASE("Drift features follow a turn") {
  auto env = MakeEnv("PA", 2, 1);
  OwnedBuffers b(env->spec());
  REQUIRE(
      env->ResetToScenario(Crafted({{50, 50, 50, 120, 450}, {20, 20, 0, 20, 450}}), b.view()).ok());
  const float turn_right[] = {1.0f, 0.0f};  // 22.5 deg right for aircraft 0
  REQUIRE(env->Step(turn_right, b.view()).ok());
  // Heading 22.5, exit almost straight north: drift ~ -22.5 deg.
  const double drift = std::atan2(b.obs[0], b.obs[1]) * 180 / M_PI;
  CHECK(drift == Approx(-22.5).epsilon(0.02));
}

TEST_CASE("Badea observation: predicted-distance order, world-frame offsets, padding") {
  auto env = MakeEnv("RE", 2, 2);
  OwnedBuffers b(env->spec());
  REQUIRE(env->ResetToScenario(CrossingPair(), b.view()).ok());
  const float* a = b.obs.data();
  CHECK(a[0] == Approx(400.0));
  CHECK(a[1] == Approx(400.0));
  CHECK(a[2] == Approx(0.0).margin(1e-7));
  CHECK(a[3] == Approx(1.0));
  CHECK(a[4] == Approx(10.0));
  const double px = 10 - 400.0 * 20 / 3600, py = -400.0 * 20 / 3600;
  CHECK(a[5] == Approx(std::sqrt(px * px + py * py)));
  CHECK(a[6] == Approx(10.0));
  CHECK(a[7] == Approx(0.0).margin(1e-6));
  CHECK(a[8] == Approx(-90.0));  // B heads 270, A heads 0
  CHECK(a[9] == 250.0f);         // padding
  CHECK(a[10] == 250.0f);
  CHECK(a[11] == 0.0f);
}

TEST_CASE("Badea neighbours are sorted by predicted, not current, distance") {
  auto env = MakeEnv("RE", 3, 2);
  OwnedBuffers b(env->spec());
  // Own (50,50) north at 450. C1 12 NM ahead, flying north at 450 (stays 12 NM away).
  // C2 14 NM to the east flying west fast at 500: in 20 s it is 14 - 2.78 = 11.2 NM away.
  REQUIRE(env->ResetToScenario(
                 Crafted({{50, 50, 50, 120, 450}, {50, 62, 50, 120, 450}, {64, 50, 0, 50, 500}}),
                 b.view())
              .ok());
  CHECK(b.obs[4] == Approx(14.0));  // first listed: aircraft 2, currently farther
  CHECK(b.obs[9] == Approx(12.0));
}

// The observation of slot i straight from the definition: every present other aircraft's key,
// a full sort by (key, slot), the features of the first N. No hints, no vector loops: the
// builder's fast paths must reproduce it bit for bit.
std::vector<float> ReferenceObservation(const Env& env, int i) {
  const Simulator& sim = env.sim();
  const EnvConfig& c = env.config();
  const bool badea = c.observation == ObservationKind::kBadea;
  const double ahead_h = c.badea_lookahead_s / 3600.0;
  std::vector<std::pair<double, int>> keyed;
  for (int j : sim.present_list()) {
    if (j == i) continue;
    double ax = sim.x(j) - sim.x(i), ay = sim.y(j) - sim.y(i);
    if (badea) {
      ax = sim.x(j) - sim.x(i) + (sim.vx_kt(j) - sim.vx_kt(i)) * ahead_h;
      ay = sim.y(j) - sim.y(i) + (sim.vy_kt(j) - sim.vy_kt(i)) * ahead_h;
    }
    keyed.push_back({ax * ax + ay * ay, j});
  }
  std::sort(keyed.begin(), keyed.end());
  double ds, dc;
  sim.DriftSinCos(i, &ds, &dc);
  std::vector<float> out;
  if (badea) {
    out = {float(sim.speed_kt(i)), float(sim.speed_kt(i)), float(ds), float(dc)};
  } else {
    out = {float(ds), float(dc), float(sim.DistanceToExit(i)), float(sim.speed_kt(i))};
  }
  const double hs = sim.heading_sin(i), hc = sim.heading_cos(i);
  const double cap_h = c.cpa_time_cap_s / 3600.0;
  for (int n = 0; n < c.num_neighbours; ++n) {
    if (n >= static_cast<int>(keyed.size())) {
      const float pad = float(c.badea_pad_distance_nm);
      if (badea) {
        out.insert(out.end(), {pad, pad, 0, 0, 0});
      } else {
        out.insert(out.end(), 8, 0.0f);
      }
      continue;
    }
    const int j = keyed[n].second;
    const double rx = sim.x(j) - sim.x(i), ry = sim.y(j) - sim.y(i);
    if (badea) {
      out.push_back(float(std::sqrt(rx * rx + ry * ry)));
      out.push_back(float(std::sqrt(keyed[n].first)));
      out.push_back(float(rx));
      out.push_back(float(ry));
      out.push_back(float(detmath::WrapDeg180(sim.heading_deg(j) - sim.heading_deg(i))));
      continue;
    }
    const double ux = sim.vx_kt(j) - sim.vx_kt(i), uy = sim.vy_kt(j) - sim.vy_kt(i);
    const double uu = ux * ux + uy * uy;
    double t_h = -(rx * ux + ry * uy) / std::max(uu, DBL_MIN);
    t_h = std::min(std::max(t_h, 0.0), cap_h);
    const double cx = rx + ux * t_h, cy = ry + uy * t_h;
    out.insert(out.end(),
               {1.0f, float(rx * hc - ry * hs), float(rx * hs + ry * hc), float(ux * hc - uy * hs),
                float(ux * hs + uy * hc), float(std::sqrt(keyed[n].first)), float(t_h * 3600.0),
                float(std::sqrt(cx * cx + cy * cy))});
  }
  return out;
}

TEST_CASE("Observations equal a from-the-definition reference bit for bit over whole episodes") {
  for (const char* name : {"SA", "PA", "RE"}) {
    for (int m : {3, 10, 20}) {
      for (int n : {1, 2, 4, 8, 12}) {
        auto env = MakeEnv(name, m, n);
        OwnedBuffers b(env->spec());
        Rng rng(static_cast<uint64_t>(m * 100 + n));
        std::vector<float> actions(static_cast<size_t>(m) * env->spec().action_dim);
        for (uint64_t seed = 1; seed <= 2; ++seed) {
          REQUIRE(env->Reset(seed, b.view()).ok());
          int mismatches = 0;
          while (!env->episode_over()) {
            for (float& a : actions) a = static_cast<float>(rng.Uniform(-1.0, 1.0));
            REQUIRE(env->Step(actions.data(), b.view()).ok());
            for (int i = 0; i < m; ++i) {
              if (!b.active[i]) continue;
              const std::vector<float> want = ReferenceObservation(*env, i);
              const float* got = b.obs.data() + static_cast<long>(i) * env->spec().obs_dim;
              if (std::memcmp(want.data(), got, want.size() * sizeof(float)) != 0) ++mismatches;
            }
          }
          INFO(name << " M=" << m << " N=" << n << " seed " << seed);
          CHECK(mismatches == 0);
        }
      }
    }
  }
}

TEST_CASE("Builders that take turns on one thread's scratch each match the reference") {
  // A worker steps many envs in turn, of any sizes: each Build must rely on nothing the last
  // one (another env's) left in the shared scratch, and keep its own neighbour hints.
  struct Player {
    std::unique_ptr<Env> env;
    OwnedBuffers buffers;
    std::vector<float> actions;
  };
  std::vector<Player> players;
  for (auto [name, m, n] : {std::tuple{"SA", 20, 4}, {"RE", 10, 12}, {"PA", 3, 2}, {"SA", 12, 8}}) {
    auto env = MakeEnv(name, m, n);
    OwnedBuffers buffers(env->spec());
    std::vector<float> actions(static_cast<size_t>(m) * env->spec().action_dim);
    players.push_back({std::move(env), std::move(buffers), std::move(actions)});
  }
  Rng rng(11);
  for (size_t p = 0; p < players.size(); ++p) {
    REQUIRE(players[p].env->Reset(p + 1, players[p].buffers.view()).ok());
  }
  int compared = 0, mismatches = 0;
  for (int round = 0; round < 150; ++round) {
    for (Player& player : players) {
      Env& env = *player.env;
      if (env.episode_over()) continue;
      for (float& a : player.actions) a = static_cast<float>(rng.Uniform(-1.0, 1.0));
      REQUIRE(env.Step(player.actions.data(), player.buffers.view()).ok());
      for (int i = 0; i < env.spec().num_agents; ++i) {
        if (!player.buffers.active[i]) continue;
        const std::vector<float> want = ReferenceObservation(env, i);
        const float* got = player.buffers.obs.data() + static_cast<long>(i) * env.spec().obs_dim;
        mismatches += std::memcmp(want.data(), got, want.size() * sizeof(float)) != 0;
        ++compared;
      }
    }
  }
  CHECK(compared > 1000);
  CHECK(mismatches == 0);
}

}  // namespace
}  // namespace atcsim
