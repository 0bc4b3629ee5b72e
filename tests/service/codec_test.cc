#include "server/service/codec.h"

#include <catch2/catch.hpp>

namespace atcsim {
namespace {

TEST_CASE("Wire configs resolve to registry defaults plus overrides") {
  v1::EnvConfig in;
  in.set_env("PL20");
  in.set_num_aircraft(12);
  in.set_termination("global");
  (*in.mutable_params())["reward.action_cost"] = -0.5;
  EnvConfig c;
  REQUIRE(EnvConfigFromProto(in, &c).ok());
  CHECK(c.kind == EnvKind::kPL20);
  CHECK(c.scenario.num_aircraft == 12);
  CHECK(c.num_neighbours == 4);
  CHECK(c.termination == TerminationMode::kGlobal);
  CHECK(c.reward.action_cost == -0.5);
  CHECK(c.step_s == 20);
}

TEST_CASE("Bad wire configs name the field") {
  v1::EnvConfig in;
  EnvConfig c;
  in.set_env("XX");
  CHECK(EnvConfigFromProto(in, &c).code() == StatusCode::kNotFound);
  in.set_env("SA");
  in.set_num_neighbours(0);
  CHECK_THAT(EnvConfigFromProto(in, &c).message(), Catch::Contains("num_neighbours=0"));
  in.set_num_neighbours(4);
  in.set_termination("sometimes");
  CHECK_THAT(EnvConfigFromProto(in, &c).message(), Catch::Contains("termination=sometimes"));
  in.clear_termination();
  (*in.mutable_params())["reward.nope"] = 1;
  CHECK_THAT(EnvConfigFromProto(in, &c).message(), Catch::Contains("reward.nope"));
}

TEST_CASE("Specs carry every feature and the resolved params") {
  EnvConfig c;
  REQUIRE(MakeEnvConfig("SA", &c).ok());
  v1::EnvSpec out;
  EnvSpecToProto(MakeEnvSpec(c), c, &out);
  CHECK(out.obs_dim() == 36);
  CHECK(out.obs_features_size() == 36);
  CHECK(out.obs_features(4).is_flag());
  CHECK(out.action_names_size() == 2);
  CHECK(out.termination() == "individual");
  CHECK(out.resolved_params().at("reward.priority") == -0.01);
}

TEST_CASE("Actions tensors are checked for dtype, shape and size") {
  EnvConfig c;
  REQUIRE(MakeEnvConfig("SA", &c).ok());
  c.scenario.num_aircraft = 3;
  const EnvSpec spec = MakeEnvSpec(c);
  v1::Tensor t;
  t.set_dtype(v1::FLOAT32);
  for (int d : {2, 3, 2}) t.add_shape(d);
  std::vector<float> v(12, 0.5f);
  t.set_data(v.data(), 48);
  std::vector<float> out;
  REQUIRE(DecodeActions(t, 2, spec, &out).ok());
  CHECK(out == v);
  t.set_dtype(v1::FLOAT64);
  CHECK_THAT(DecodeActions(t, 2, spec, &out).message(), Catch::Contains("actions.dtype=FLOAT64"));
  t.set_dtype(v1::FLOAT32);
  t.set_shape(1, 4);
  CHECK_THAT(DecodeActions(t, 2, spec, &out).message(), Catch::Contains("actions.shape=[2,4,2]"));
  t.set_shape(1, 3);
  t.set_data(v.data(), 40);
  CHECK_THAT(DecodeActions(t, 2, spec, &out).message(), Catch::Contains("actions.data.size=40"));
}

}  // namespace
}  // namespace atcsim
