#include "server/core/simulator.h"

#include <catch2/catch.hpp>
#include <climits>
#include <cmath>
#include <cstring>
#include <utility>

#include "server/core/rng.h"

namespace atcsim {
namespace {

TEST_CASE("A no-action episode flies straight lines and every aircraft exits") {
  ScenarioConfig c;
  c.num_aircraft = 20;
  for (uint64_t seed = 0; seed < 50; ++seed) {
    Scenario s;
    REQUIRE(GenerateScenario(c, seed, &s).ok());
    Simulator sim(SimConfig{});
    REQUIRE(sim.Reset(s).ok());
    std::vector<double> x0(20), y0(20), h0(20);
    for (int i = 0; i < 20; ++i) {
      x0[i] = sim.x(i);
      y0[i] = sim.y(i);
      h0[i] = sim.heading_deg(i);
    }
    while (sim.num_present() > 0 && sim.substeps() < 350) {
      sim.Advance();
      for (int i : sim.present_list()) {
        // Still on the line from the start along the initial heading.
        const double dx = sim.x(i) - x0[i], dy = sim.y(i) - y0[i];
        const double h = h0[i] * M_PI / 180.0;
        REQUIRE(std::fabs(dx * std::cos(h) - dy * std::sin(h)) < 1e-9);
        REQUIRE(sim.heading_deg(i) == h0[i]);
      }
    }
    CHECK(sim.num_present() == 0);
    // Flown straight: the overhead can only come from the last sub-step's overshoot.
    CHECK(sim.DistanceOverhead() >= 0.0);
    CHECK(sim.DistanceOverhead() < 0.02);
    for (int i = 0; i < 20; ++i) CHECK(sim.actions_per_aircraft()[i] == 0);
  }
}

TEST_CASE("Exit removes an aircraft within the exit radius") {
  Scenario s;
  // 450 kt = 0.625 NM per 5 s. Aircraft 0 starts 5.5 NM from its exit: one sub-step brings it
  // to 4.875 NM.
  s.aircraft = {{50, 50, 50, 55.5, 450}, {20, 20, 0, 20, 450}};
  Simulator sim(SimConfig{});
  REQUIRE(sim.Reset(s).ok());
  CHECK(sim.present(0));
  sim.Advance();
  CHECK_FALSE(sim.present(0));
  CHECK(sim.present(1));
  CHECK(sim.num_present() == 1);
  const double x_after = sim.x(0);
  sim.Advance();
  CHECK(sim.x(0) == x_after);  // removed aircraft no longer move
  CHECK(sim.distance_flown(0) == Approx(0.625));
}

TEST_CASE("Turns are applied instantly and counted") {
  Scenario s;
  s.aircraft = {{50, 50, 50, 120, 360}, {20, 20, 0, 20, 450}};
  Simulator sim(SimConfig{});
  REQUIRE(sim.Reset(s).ok());
  CHECK(sim.heading_deg(0) == Approx(0.0));
  sim.Turn(0, 90);
  CHECK(sim.heading_deg(0) == Approx(90.0));
  sim.Advance();  // 360 kt for 5 s = 0.5 NM east
  CHECK(sim.x(0) == Approx(50.5));
  CHECK(sim.y(0) == Approx(50.0).margin(1e-12));
  sim.Turn(0, -180);
  CHECK(sim.heading_deg(0) == Approx(270.0));
  CHECK(sim.actions_per_aircraft()[0] == 2);
  CHECK(sim.DriftDeg(0) == Approx(90.0).epsilon(1e-2));
}

TEST_CASE("Intrusion counts match a brute-force reference on random states") {
  Rng rng(11);
  for (int trial = 0; trial < 300; ++trial) {
    Scenario s;
    const int m = 2 + static_cast<int>(rng.NextU64() % 40);
    for (int i = 0; i < m; ++i) {
      // Crowded: many pairs inside 5 NM.
      s.aircraft.push_back({rng.Uniform(40, 70), rng.Uniform(40, 70), rng.Uniform(0, 120), 0.0,
                            rng.Uniform(400, 500)});
    }
    Simulator sim(SimConfig{});
    REQUIRE(sim.Reset(s).ok());
    for (int step = 0; step < 10; ++step) {
      for (int i : sim.present_list()) {
        if (rng.NextUnit() < 0.3) sim.Turn(i, rng.Uniform(-22.5, 22.5));
      }
      const int counted = sim.Advance();
      REQUIRE(counted == sim.CountIntrusionsBruteForce());
      for (int i = 0; i < m; ++i) {
        bool involved = false;
        for (int j = 0; j < m; ++j) {
          if (j != i && sim.present(i) && sim.present(j) &&
              std::hypot(sim.x(i) - sim.x(j), sim.y(i) - sim.y(j)) < 5.0) {
            involved = true;
          }
        }
        REQUIRE(sim.in_intrusion(i) == involved);
      }
    }
  }
}

TEST_CASE("An aircraft that exits in a sub-step is not counted in that sub-step's intrusions") {
  Scenario s;
  // Aircraft 0 starts 5.5 NM from its exit and is within it after one sub-step (450 kt = 0.625
  // NM); aircraft 1 flies a parallel track 3 NM east, so the pair is 3 NM apart throughout.
  s.aircraft = {{50, 50, 50, 55.5, 450}, {53, 50, 53, 120, 450}};
  Simulator sim(SimConfig{});
  REQUIRE(sim.Reset(s).ok());
  REQUIRE(sim.CountIntrusionsBruteForce() == 1);  // an intrusion before the sub-step
  CHECK(sim.Advance() == 0);
  CHECK_FALSE(sim.present(0));
  CHECK(sim.total_intrusions() == 0);
  CHECK_FALSE(sim.in_intrusion(0));
  CHECK_FALSE(sim.in_intrusion(1));
}

TEST_CASE("Intrusion counts match the reference while aircraft reach their exits") {
  // Crowded pairs next to their exits: each sub-step removes some aircraft while others intrude.
  Rng rng(23);
  int64_t removed_while_close = 0;
  for (int trial = 0; trial < 300; ++trial) {
    Scenario s;
    const int m = 2 + static_cast<int>(rng.NextU64() % 30);
    for (int i = 0; i < m; ++i) {
      const double x = rng.Uniform(50, 70), y = rng.Uniform(50, 70);
      // Exit 5.1 to 8 NM straight ahead of the start: reached within a few sub-steps.
      const double bearing = rng.Uniform(0, 2 * M_PI), d = rng.Uniform(5.1, 8.0);
      s.aircraft.push_back(
          {x, y, x + d * std::sin(bearing), y + d * std::cos(bearing), rng.Uniform(400, 500)});
    }
    Simulator sim(SimConfig{});
    REQUIRE(sim.Reset(s).ok());
    while (sim.num_present() > 0) {
      std::vector<uint8_t> close_before(m, 0);
      for (int i : sim.present_list()) {
        for (int j : sim.present_list()) {
          if (i != j && std::hypot(sim.x(i) - sim.x(j), sim.y(i) - sim.y(j)) < 6.0) {
            close_before[i] = 1;
          }
        }
      }
      const int counted = sim.Advance();
      REQUIRE(counted == sim.CountIntrusionsBruteForce());
      for (int i = 0; i < m; ++i) removed_while_close += close_before[i] && !sim.present(i);
    }
  }
  CHECK(removed_while_close > 100);  // the case under test happened often
}

TEST_CASE("A pair closer than 5 NM for two sub-steps counts twice") {
  Scenario s;
  // Parallel tracks 4 NM apart, same speed, far from their exits.
  s.aircraft = {{30, 30, 30, 120, 450}, {34, 30, 34, 120, 450}};
  Simulator sim(SimConfig{});
  REQUIRE(sim.Reset(s).ok());
  CHECK(sim.Advance() == 1);
  CHECK(sim.Advance() == 1);
  CHECK(sim.total_intrusions() == 2);
}

TEST_CASE("A pair exactly 5 NM apart is separated, just under 5 NM it is not") {
  // Parallel tracks due north: x stays exact, so the distance is exactly the track spacing.
  for (const auto& [spacing, intrusions] : {std::pair{5.0, 0}, std::pair{4.999, 1}}) {
    Scenario s;
    s.aircraft = {{30, 30, 30, 120, 450}, {30 + spacing, 30, 30 + spacing, 120, 450}};
    Simulator sim(SimConfig{});
    REQUIRE(sim.Reset(s).ok());
    CHECK(sim.Advance() == intrusions);
    CHECK(sim.in_intrusion(0) == (intrusions > 0));
  }
}

TEST_CASE("Distance overhead counts the remaining straight distance of present aircraft") {
  Scenario s;
  s.aircraft = {{50, 20, 50, 0, 360}, {20, 60, 0, 60, 360}};  // 20 NM each from exit
  Simulator sim(SimConfig{});
  REQUIRE(sim.Reset(s).ok());
  CHECK(sim.DistanceOverhead() == Approx(0.0).margin(1e-12));
  sim.Turn(0, 180);  // fly away for one sub-step: 0.5 NM away, then needs 15.5 more
  sim.Advance();
  // flown 0.5 + 0.5, remaining (20.5-5) + (19.5-5) = 30, minimum 30 -> (31 / 30) - 1
  CHECK(sim.DistanceOverhead() == Approx(31.0 / 30.0 - 1.0));
}

TEST_CASE("Reset refuses invalid scenarios and sim configs") {
  Scenario s;
  s.aircraft = {{50, 50, 0, 50, 450}, {60, 60, 120, 60, NAN}};
  Simulator sim(SimConfig{});
  CHECK_THAT(sim.Reset(s).message(), Catch::Contains("aircraft[1].speed_kt"));
  SimConfig bad;
  bad.separation_nm = -1;
  Simulator sim2(bad);
  s.aircraft[1].speed_kt = 450;
  CHECK_THAT(sim2.Reset(s).message(), Catch::Contains("separation_nm=-1"));
}

TEST_CASE("A finite turn rate turns the heading a sub-step's worth at a time") {
  // 360 kt = 0.5 NM a 5 s sub-step; 3 deg/s = at most 15 deg a sub-step. Aircraft 0 flies east
  // and is told +22.5 deg: 15 deg at the start of the first sub-step, the last 7.5 at the second.
  Scenario s;
  s.aircraft = {{0, 0, 100, 0, 360}, {0, 50, -100, 50, 360}};
  SimConfig config;
  config.turn_rate_deg_s = 3.0;
  Simulator sim(config);
  REQUIRE(sim.Reset(s).ok());
  sim.Turn(0, 22.5);
  CHECK(sim.heading_deg(0) == 90.0);  // nothing yet: the turn is flown in the sub-steps
  CHECK(sim.remaining_turn_deg(0) == 22.5);
  CHECK(sim.actions_per_aircraft()[0] == 1);
  sim.Advance();
  CHECK(sim.heading_deg(0) == Approx(105.0));
  CHECK(sim.remaining_turn_deg(0) == 7.5);
  const double rad = M_PI / 180.0;
  CHECK(sim.x(0) == Approx(0.5 * std::sin(105 * rad)));
  CHECK(sim.y(0) == Approx(0.5 * std::cos(105 * rad)));
  sim.Advance();
  CHECK(sim.heading_deg(0) == Approx(112.5));
  CHECK(sim.remaining_turn_deg(0) == 0.0);
  CHECK(sim.x(0) == Approx(0.5 * std::sin(105 * rad) + 0.5 * std::sin(112.5 * rad)));
  sim.Advance();
  CHECK(sim.heading_deg(0) == Approx(112.5));  // the turn is over
  SECTION("a second instruction adds to the turn under way, left turns alike") {
    sim.Turn(1, -10.0);
    sim.Turn(1, -10.0);
    sim.Advance();
    CHECK(sim.heading_deg(1) == Approx(270.0 - 15.0));
    sim.Advance();
    CHECK(sim.heading_deg(1) == Approx(250.0));
    CHECK(sim.actions_per_aircraft()[1] == 2);
  }
  SECTION("turn rate 0 is the paper's instant turn") {
    Simulator instant(SimConfig{});
    REQUIRE(instant.Reset(s).ok());
    instant.Turn(0, 22.5);
    CHECK(instant.heading_deg(0) == 112.5);
    CHECK(instant.remaining_turn_deg(0) == 0.0);
  }
}

TEST_CASE("The grid counts the same intrusions and flags as all pairs") {
  Rng rng(23);
  for (int trial = 0; trial < 60; ++trial) {
    Scenario s;
    const int m = 2 + static_cast<int>(rng.NextU64() % 600);
    // From crowded (many pairs inside 5 NM) to sparse, a few aircraft far from the rest.
    const double side = rng.Uniform(20, 400);
    for (int i = 0; i < m; ++i) {
      const double spread = rng.NextUnit() < 0.01 ? 50 * side : side;
      s.aircraft.push_back({rng.Uniform(0, spread), rng.Uniform(0, spread), rng.Uniform(0, side),
                            -side, rng.Uniform(400, 500)});
    }
    Simulator grid(SimConfig{}), all_pairs(SimConfig{});
    grid.set_grid_min_present(0);
    all_pairs.set_grid_min_present(INT_MAX);
    REQUIRE(grid.Reset(s).ok());
    REQUIRE(all_pairs.Reset(s).ok());
    for (int step = 0; step < 12; ++step) {
      for (int i : grid.present_list()) {
        if (rng.NextUnit() < 0.3) {
          const double degrees = rng.Uniform(-22.5, 22.5);
          grid.Turn(i, degrees);
          all_pairs.Turn(i, degrees);
        }
      }
      REQUIRE(grid.Advance() == all_pairs.Advance());
      for (int i = 0; i < m; ++i) REQUIRE(grid.in_intrusion(i) == all_pairs.in_intrusion(i));
    }
    REQUIRE(grid.total_intrusions() == all_pairs.total_intrusions());
    if (trial % 10 == 0)
      REQUIRE(grid.CountIntrusionsBruteForce() == all_pairs.CountIntrusionsBruteForce());
  }
}

TEST_CASE("A saved state loads to the same bits and steps alike") {
  ScenarioConfig c;
  c.num_aircraft = 12;
  Scenario s;
  REQUIRE(GenerateScenario(c, 4, &s).ok());
  SimConfig config;
  config.turn_rate_deg_s = 3;  // turns still under way are part of the state
  Simulator sim(config);
  REQUIRE(sim.Reset(s).ok());
  Rng rng(2);
  for (int k = 0; k < 40; ++k) {
    for (int i : sim.present_list()) {
      if (rng.NextUnit() < 0.1) sim.Turn(i, rng.Uniform(-22.5, 22.5));
    }
    sim.Advance();
  }
  StateWriter saved;
  sim.SaveState(&saved);
  Simulator copy(config);
  StateReader in(saved.bytes());
  REQUIRE(copy.LoadState(&in, 12).ok());
  CHECK(in.remaining() == 0);
  StateWriter again;
  copy.SaveState(&again);
  CHECK(again.bytes() == saved.bytes());
  CHECK(copy.present_list() == sim.present_list());
  for (int k = 0; k < 200; ++k) {
    REQUIRE(copy.Advance() == sim.Advance());
    for (int i = 0; i < 12; ++i) REQUIRE(copy.x(i) == sim.x(i));
  }
  CHECK(copy.DistanceOverhead() == sim.DistanceOverhead());

  SECTION("a state of another size, or cut short, is refused") {
    StateReader other(saved.bytes());
    CHECK_THAT(copy.LoadState(&other, 11).message(), Catch::Contains("not of the env's size"));
    const std::string cut = saved.bytes().substr(0, saved.bytes().size() - 3);
    StateReader short_read(cut);
    CHECK_THAT(copy.LoadState(&short_read, 12).message(), Catch::Contains("ends early"));
  }
  SECTION("values no simulator holds are refused, naming the aircraft") {
    // Arrays are a 64-bit length and 12 doubles each: x first, the heading the eighth.
    const auto with = [&](size_t array, double value) {
      std::string bytes = saved.bytes();
      std::memcpy(&bytes[array * (8 + 8 * 12) + 8], &value, 8);
      return bytes;
    };
    const std::string nan_x = with(0, NAN), turned = with(7, 91.0), far = with(1, 2e9);
    for (const std::string* bytes : {&nan_x, &turned, &far}) {
      StateReader bad(*bytes);
      const Status status = copy.LoadState(&bad, 12);
      CHECK(status.code() == StatusCode::kInvalidArgument);
      CHECK_THAT(status.message(), Catch::Contains("aircraft 0"));
    }
    StateReader turned_in(turned);
    CHECK_THAT(copy.LoadState(&turned_in, 12).message(), Catch::Contains("not its heading's"));
  }
}

TEST_CASE("A negative or non-finite turn rate is refused by name") {
  SimConfig config;
  config.turn_rate_deg_s = -1;
  CHECK_THAT(ValidateSimConfig(config).message(), Catch::Contains("turn_rate_deg_s=-1"));
  config.turn_rate_deg_s = INFINITY;
  CHECK_FALSE(ValidateSimConfig(config).ok());
}

}  // namespace
}  // namespace atcsim
