#include "server/env/env_config.h"

#include <catch2/catch.hpp>
#include <cmath>

namespace atcsim {
namespace {

TEST_CASE("The registry gives each env its DESIGN defaults") {
  EnvConfig c;
  REQUIRE(MakeEnvConfig("SA", &c).ok());
  CHECK(c.use_priority);
  CHECK(c.action_dim() == 2);
  CHECK(c.reward.priority == -0.01);
  CHECK(c.max_steps() == 350);
  REQUIRE(MakeEnvConfig("PA", &c).ok());
  CHECK_FALSE(c.use_priority);
  CHECK(c.min_turn_deg == 0.0);
  REQUIRE(MakeEnvConfig("PL5", &c).ok());
  CHECK(c.min_turn_deg == 1.0);
  CHECK(c.reward.action_cost == -0.1);
  CHECK(c.step_s == 5.0);
  REQUIRE(MakeEnvConfig("PL20", &c).ok());
  CHECK(c.step_s == 20.0);
  CHECK(c.substeps_per_step() == 4);
  CHECK(c.max_steps() == 88);
  REQUIRE(MakeEnvConfig("RE", &c).ok());
  CHECK(c.observation == ObservationKind::kBadea);
  CHECK(c.reward.badea);
  CHECK(c.reward.intrusion == 0.0);
  for (const std::string& name : EnvNames()) {
    REQUIRE(MakeEnvConfig(name, &c).ok());
    CHECK(ValidateEnvConfig(c).ok());
  }
}

TEST_CASE("Unknown env names are refused with the known list") {
  EnvConfig c;
  Status s = MakeEnvConfig("XY", &c);
  CHECK(s.code() == StatusCode::kNotFound);
  CHECK_THAT(s.message(), Catch::Contains("XY"));
  CHECK_THAT(s.message(), Catch::Contains("PL20"));
  CHECK(s.field() == "env");
}

TEST_CASE("Invalid env configs name the field and the value") {
  EnvConfig c;
  REQUIRE(MakeEnvConfig("SA", &c).ok());
  SECTION("N < 1") {
    c.num_neighbours = 0;
    CHECK_THAT(ValidateEnvConfig(c).message(), Catch::Contains("num_neighbours=0"));
  }
  SECTION("fewer than 2 aircraft") {
    c.scenario.num_aircraft = 1;
    CHECK_THAT(ValidateEnvConfig(c).message(), Catch::Contains("scenario.num_aircraft=1"));
  }
  SECTION("NaN step") {
    c.step_s = std::nan("");
    CHECK_THAT(ValidateEnvConfig(c).message(), Catch::Contains("step_s=nan"));
  }
  SECTION("step not a multiple of the sub-step") {
    c.step_s = 7;
    CHECK_THAT(ValidateEnvConfig(c).message(), Catch::Contains("step_s=7"));
  }
  SECTION("turn range out of bounds") {
    c.max_turn_deg = 400;
    CHECK_THAT(ValidateEnvConfig(c).message(), Catch::Contains("max_turn_deg=400"));
  }
  SECTION("infinite reward coefficient") {
    c.reward.drift = INFINITY;
    CHECK_THAT(ValidateEnvConfig(c).message(), Catch::Contains("reward.drift=inf"));
  }
  SECTION("a reward coefficient so large a float32 reward could overflow (found by fuzzing)") {
    c.reward.priority = 1.6e283;
    CHECK_THAT(ValidateEnvConfig(c).message(),
               Catch::Contains("reward.priority=") && Catch::Contains("in [-1e6, 1e6]"));
    EnvConfig at_the_bound = c;
    at_the_bound.reward.priority = -1e6;
    CHECK(ValidateEnvConfig(at_the_bound).ok());
  }
  SECTION("a horizon too long to count in sub-steps (found by fuzzing)") {
    c.max_time_s = 5e245;
    CHECK_THAT(ValidateEnvConfig(c).message(),
               Catch::Contains("max_time_s=") && Catch::Contains("at most 1e7 sub-steps"));
  }
  SECTION("k < 1") {
    c.priority_k = 0;
    CHECK_THAT(ValidateEnvConfig(c).message(), Catch::Contains("priority_k=0"));
  }
  SECTION("negative threshold") {
    c.min_turn_deg = -1;
    CHECK_THAT(ValidateEnvConfig(c).message(), Catch::Contains("min_turn_deg=-1"));
  }
  CHECK(ValidateEnvConfig(c).code() == StatusCode::kInvalidArgument);
}

TEST_CASE("Specs name every feature, unit and flag") {
  for (int n : {1, 2, 4, 8, 12}) {
    EnvConfig c;
    REQUIRE(MakeEnvConfig("SA", &c).ok());
    c.num_neighbours = n;
    EnvSpec s = MakeEnvSpec(c);
    CHECK(s.obs_dim == 4 + 8 * n);
    CHECK(s.obs_features.size() == static_cast<size_t>(s.obs_dim));
    CHECK(s.obs_features[4].name == "neighbour0.present");
    CHECK(s.obs_features[4].is_flag);
    CHECK_FALSE(s.obs_features[5].is_flag);
    CHECK(s.obs_features[2].unit == "NM");
    CHECK(s.action_names == std::vector<std::string>{"priority", "turn"});
    REQUIRE(MakeEnvConfig("RE", &c).ok());
    c.num_neighbours = n;
    s = MakeEnvSpec(c);
    CHECK(s.obs_dim == 4 + 5 * n);
    CHECK(s.action_dim == 1);
  }
}

TEST_CASE("Termination modes parse by name") {
  TerminationMode m;
  CHECK(ParseTerminationMode("global", &m).ok());
  CHECK(m == TerminationMode::kGlobal);
  CHECK_THAT(ParseTerminationMode("sometimes", &m).message(), Catch::Contains("sometimes"));
}

}  // namespace
}  // namespace atcsim

namespace atcsim {
namespace {

TEST_CASE("Config fields are settable and listable by name") {
  EnvConfig c;
  REQUIRE(MakeEnvConfig("SA", &c).ok());
  REQUIRE(SetConfigParam("reward.drift", -0.3, &c).ok());
  REQUIRE(SetConfigParam("scenario.sector_size_nm", 200, &c).ok());
  REQUIRE(SetConfigParam("priority_k", 2, &c).ok());
  REQUIRE(SetConfigParam("sim.exit_radius_nm", 4, &c).ok());
  CHECK(c.reward.drift == -0.3);
  CHECK(c.scenario.sector_size_nm == 200);
  CHECK(c.priority_k == 2);
  CHECK(c.sim.exit_radius_nm == 4);
  CHECK_THAT(SetConfigParam("priority_k", 1.5, &c).message(), Catch::Contains("priority_k=1.5"));
  Status s = SetConfigParam("reward.bogus", 1, &c);
  CHECK(s.code() == StatusCode::kNotFound);
  CHECK_THAT(s.message(), Catch::Contains("reward.bogus"));
  CHECK(s.field() == "params.reward.bogus");
  // resolved_params lists these two, but the config's own fields set them.
  const Status typed = SetConfigParam("num_neighbours", 8, &c);
  CHECK(typed.code() == StatusCode::kInvalidArgument);
  CHECK(typed.message() == "params.num_neighbours=8: set it with the config's num_neighbours");
  CHECK(SetConfigParam("scenario.num_aircraft", 20, &c).field() == "params.scenario.num_aircraft");
  bool seen = false;
  for (const auto& [name, value] : ListConfigParams(c)) {
    if (name == "reward.drift") {
      seen = true;
      CHECK(value == -0.3);
    }
    EnvConfig copy = c;
    if (name != "scenario.num_aircraft" && name != "num_neighbours") {
      CHECK(SetConfigParam(name, value, &copy).ok());
    }
  }
  CHECK(seen);
}

TEST_CASE("Every feature range is finite and not empty") {
  for (const char* name : {"SA", "PA", "PL5", "PL20", "RE"}) {
    EnvConfig c;
    REQUIRE(MakeEnvConfig(name, &c).ok());
    for (const FeatureSpec& f : MakeEnvSpec(c).obs_features) {
      INFO(name << " " << f.name);
      CHECK(std::isfinite(f.low));
      CHECK(std::isfinite(f.high));
      CHECK(f.low < f.high);
    }
  }
}

}  // namespace
}  // namespace atcsim
