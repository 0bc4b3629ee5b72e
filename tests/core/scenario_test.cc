#include "server/core/scenario.h"

#include <algorithm>
#include <catch2/catch.hpp>
#include <cmath>
#include <cstring>
#include <set>

namespace atcsim {
namespace {

bool SameBits(const Scenario& a, const Scenario& b) {
  if (a.aircraft.size() != b.aircraft.size()) return false;
  return std::memcmp(a.aircraft.data(), b.aircraft.data(),
                     a.aircraft.size() * sizeof(AircraftStart)) == 0;
}

TEST_CASE("Generation is a pure function of (config, seed)") {
  ScenarioConfig c;
  Scenario a, b, other;
  REQUIRE(GenerateScenario(c, 99, &a).ok());
  REQUIRE(GenerateScenario(c, 99, &b).ok());
  REQUIRE(GenerateScenario(c, 100, &other).ok());
  CHECK(SameBits(a, b));
  CHECK_FALSE(SameBits(a, other));
  CHECK(a.seed == 99);
}

TEST_CASE("Generated scenarios keep every invariant over thousands of seeds") {
  for (int m : {2, 10, 15, 20}) {
    ScenarioConfig c;
    c.num_aircraft = m;
    for (uint64_t seed = 0; seed < 1500; ++seed) {
      Scenario s;
      REQUIRE(GenerateScenario(c, seed, &s).ok());
      REQUIRE(s.aircraft.size() == static_cast<size_t>(m));
      for (size_t i = 0; i < s.aircraft.size(); ++i) {
        const AircraftStart& a = s.aircraft[i];
        REQUIRE(a.x >= 20.0);
        REQUIRE(a.x <= 100.0);
        REQUIRE(a.y >= 20.0);
        REQUIRE(a.y <= 100.0);
        const bool on_border =
            a.exit_x == 0.0 || a.exit_x == 120.0 || a.exit_y == 0.0 || a.exit_y == 120.0;
        REQUIRE(on_border);
        REQUIRE(a.exit_x >= 0.0);
        REQUIRE(a.exit_x <= 120.0);
        REQUIRE(a.exit_y >= 0.0);
        REQUIRE(a.exit_y <= 120.0);
        REQUIRE(a.speed_kt >= 400.0);
        REQUIRE(a.speed_kt < 500.0);
        for (size_t j = i + 1; j < s.aircraft.size(); ++j) {
          const AircraftStart& b = s.aircraft[j];
          REQUIRE(std::hypot(a.x - b.x, a.y - b.y) >= 10.0);
        }
      }
    }
  }
}

TEST_CASE("Exit points cover all four borders") {
  ScenarioConfig c;
  c.num_aircraft = 20;
  int south = 0, east = 0, north = 0, west = 0;
  for (uint64_t seed = 0; seed < 200; ++seed) {
    Scenario s;
    REQUIRE(GenerateScenario(c, seed, &s).ok());
    for (const AircraftStart& a : s.aircraft) {
      south += a.exit_y == 0.0;
      east += a.exit_x == 120.0;
      north += a.exit_y == 120.0;
      west += a.exit_x == 0.0;
    }
  }
  // 4000 exits, about 1000 per edge.
  for (int n : {south, east, north, west}) {
    CHECK(n > 850);
    CHECK(n < 1150);
  }
}

TEST_CASE("A density the generator cannot meet fails with a clear error") {
  ScenarioConfig c;
  c.num_aircraft = 200;  // far beyond what fits 10 NM apart in an 80 NM square
  Scenario s;
  Status st = GenerateScenario(c, 1, &s);
  CHECK(st.code() == StatusCode::kUnavailable);
  CHECK_THAT(st.message(), Catch::Contains("scenario.num_aircraft=200"));
  CHECK(st.field() == "scenario.num_aircraft");
  CHECK(s.aircraft.empty());
}

TEST_CASE("1000 aircraft work in a sector sized for them") {
  ScenarioConfig c;
  c.num_aircraft = 1000;
  c.sector_size_nm = 120.0 * std::sqrt(1000 / 20.0);
  Scenario s;
  REQUIRE(GenerateScenario(c, 5, &s).ok());
  REQUIRE(s.aircraft.size() == 1000);
  const double side = c.sector_size_nm, lo = c.start_margin_nm, hi = side - c.start_margin_nm;
  for (size_t i = 0; i < s.aircraft.size(); ++i) {
    const AircraftStart& a = s.aircraft[i];
    REQUIRE(a.x >= lo);
    REQUIRE(a.x <= hi);
    REQUIRE(a.y >= lo);
    REQUIRE(a.y <= hi);
    const bool on_border =
        (a.exit_x == 0.0 || a.exit_x == side || a.exit_y == 0.0 || a.exit_y == side) &&
        a.exit_x >= 0.0 && a.exit_x <= side && a.exit_y >= 0.0 && a.exit_y <= side;
    REQUIRE(on_border);
    REQUIRE(a.speed_kt >= 400.0);
    REQUIRE(a.speed_kt < 500.0);
    for (size_t j = i + 1; j < s.aircraft.size(); ++j) {
      const AircraftStart& b = s.aircraft[j];
      REQUIRE(std::hypot(a.x - b.x, a.y - b.y) >= 10.0);
    }
  }
  // Starts spread over the whole sector, not packed into one part of it: every quarter holds
  // about a quarter of them.
  int quarter[4] = {0, 0, 0, 0};
  for (const AircraftStart& a : s.aircraft) quarter[(a.x >= side / 2) + 2 * (a.y >= side / 2)]++;
  for (int q : quarter) {
    CHECK(q > 200);
    CHECK(q < 300);
  }
}

TEST_CASE("Speeds are uniform from 400 up to 500 kt") {
  ScenarioConfig c;
  c.num_aircraft = 20;
  int bins[10] = {};
  double sum = 0;
  int n = 0;
  for (uint64_t seed = 0; seed < 500; ++seed) {
    Scenario s;
    REQUIRE(GenerateScenario(c, seed, &s).ok());
    for (const AircraftStart& a : s.aircraft) {
      ++bins[std::min(9, static_cast<int>((a.speed_kt - 400.0) / 10.0))];
      sum += a.speed_kt;
      ++n;
    }
  }
  // 10 000 speeds: 1000 expected per 10 kt bin (sd about 30), mean 450 (sd about 0.3).
  for (int count : bins) {
    CHECK(count > 880);
    CHECK(count < 1120);
  }
  CHECK(sum / n == Approx(450.0).margin(1.5));
}

TEST_CASE("Invalid scenario configs name the field and value") {
  Scenario s;
  ScenarioConfig c;
  SECTION("too few aircraft") {
    c.num_aircraft = 1;
    Status st = GenerateScenario(c, 1, &s);
    CHECK(st.code() == StatusCode::kInvalidArgument);
    CHECK_THAT(st.message(), Catch::Contains("scenario.num_aircraft=1"));
  }
  SECTION("NaN sector") {
    c.sector_size_nm = std::nan("");
    CHECK_THAT(GenerateScenario(c, 1, &s).message(), Catch::Contains("scenario.sector_size_nm"));
  }
  SECTION("margin too large") {
    c.start_margin_nm = 60;
    CHECK_THAT(GenerateScenario(c, 1, &s).message(),
               Catch::Contains("scenario.start_margin_nm=60"));
  }
  SECTION("speed range inverted") {
    c.speed_max_kt = 300;
    CHECK_THAT(GenerateScenario(c, 1, &s).message(), Catch::Contains("scenario.speed_max_kt=300"));
  }
  SECTION("negative speed") {
    c.speed_min_kt = -1;
    CHECK_THAT(GenerateScenario(c, 1, &s).message(), Catch::Contains("scenario.speed_min_kt=-1"));
  }
}

TEST_CASE("Scenario sets are disjoint and reproducible") {
  std::set<uint64_t> seeds;
  size_t expected = 0;
  for (int m : {10, 15, 20}) {
    for (uint64_t k = 0; k < 1000; ++k) {
      uint64_t seed;
      REQUIRE(ScenarioSeed(ScenarioSet::kTest, m, k, &seed).ok());
      seeds.insert(seed);
      ++expected;
    }
    for (uint64_t k = 0; k < 20; ++k) {
      uint64_t seed;
      REQUIRE(ScenarioSeed(ScenarioSet::kValidation, m, k, &seed).ok());
      seeds.insert(seed);
      ++expected;
    }
    for (uint64_t k = 0; k < 5000; ++k) {
      uint64_t seed;
      REQUIRE(ScenarioSeed(ScenarioSet::kTrain, m, k, &seed).ok());
      seeds.insert(seed);
      ++expected;
    }
  }
  CHECK(seeds.size() == expected);
  uint64_t a, b;
  REQUIRE(ScenarioSeed(ScenarioSet::kTest, 15, 7, &a).ok());
  REQUIRE(ScenarioSeed(ScenarioSet::kTest, 15, 7, &b).ok());
  CHECK(a == b);
  CHECK(ScenarioSeed(ScenarioSet::kTest, 15, 1000, &a).code() == StatusCode::kInvalidArgument);
  CHECK(ScenarioSeed(ScenarioSet::kValidation, 15, 20, &a).code() == StatusCode::kInvalidArgument);
  ScenarioSet set;
  CHECK(ParseScenarioSet("validation", &set).ok());
  CHECK(set == ScenarioSet::kValidation);
  CHECK_THAT(ParseScenarioSet("holdout", &set).message(), Catch::Contains("holdout"));
}

TEST_CASE("JSON export and import round-trip exactly") {
  ScenarioConfig c;
  c.num_aircraft = 20;
  Scenario s, back;
  REQUIRE(GenerateScenario(c, 2024, &s).ok());
  REQUIRE(ScenarioFromJson(ScenarioToJson(s), &back).ok());
  CHECK(SameBits(s, back));
  CHECK(back.seed == 2024);
  CHECK(back.sector_size_nm == 120.0);
}

TEST_CASE("Malformed scenario JSON is refused, naming the field") {
  Scenario s;
  CHECK(ScenarioFromJson("not json", &s).code() == StatusCode::kInvalidArgument);
  CHECK_THAT(ScenarioFromJson(R"({"format":"other"})", &s).message(), Catch::Contains("format"));
  CHECK_THAT(
      ScenarioFromJson(R"({"format":"atcsim.scenario.v1","aircraft":[{"x":1}]})", &s).message(),
      Catch::Contains("aircraft[0].y"));
  CHECK_THAT(ScenarioFromJson(R"({"format":"atcsim.scenario.v1"})", &s).message(),
             Catch::Contains("aircraft must be an array"));
}

TEST_CASE("ValidateScenario rejects unusable imported scenarios") {
  Scenario s;
  s.aircraft = {{50, 50, 0, 50, 450}};
  CHECK_THAT(ValidateScenario(s, 5).message(), Catch::Contains("at least 2"));
  s.aircraft.push_back({60, 60, 120, 60, -5});
  CHECK_THAT(ValidateScenario(s, 5).message(), Catch::Contains("aircraft[1].speed_kt=-5"));
  s.aircraft[1] = {118, 60, 120, 60, 450};
  CHECK_THAT(ValidateScenario(s, 5).message(), Catch::Contains("exit radius"));
}

}  // namespace
}  // namespace atcsim
