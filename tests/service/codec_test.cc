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
  REQUIRE(DecodeActions(ActionsFromProto(t), 2, spec, &out).ok());
  CHECK(out == v);
  t.set_dtype(v1::FLOAT64);
  CHECK_THAT(DecodeActions(ActionsFromProto(t), 2, spec, &out).message(),
             Catch::Contains("actions.dtype=FLOAT64"));
  t.set_dtype(v1::FLOAT32);
  t.set_shape(1, 4);
  CHECK_THAT(DecodeActions(ActionsFromProto(t), 2, spec, &out).message(),
             Catch::Contains("actions.shape=[2,4,2]"));
  t.set_shape(1, 3);
  t.set_data(v.data(), 40);
  CHECK_THAT(DecodeActions(ActionsFromProto(t), 2, spec, &out).message(),
             Catch::Contains("actions.data.size=40"));
}

TEST_CASE("A packed blob fits MaxPackedBlobBytes and its frame's pieces are found together") {
  EnvConfig c;
  REQUIRE(MakeEnvConfig("SA", &c).ok());
  c.scenario.num_aircraft = 20;
  const EnvSpec spec = MakeEnvSpec(c);
  for (const bool with_state : {false, true}) {
    for (const size_t envs : {size_t{1}, size_t{3}, size_t{64}}) {
      BatchResult r;
      const size_t slots = envs * spec.num_agents;
      r.env_ids.assign(envs, 0);
      r.obs.Resize(slots * spec.obs_dim);
      for (std::vector<uint8_t>* v : {&r.terminated, &r.truncated, &r.active, &r.present}) {
        v->assign(slots, 0);
      }
      r.reward.assign(slots, 0.0f);
      r.autoreset.assign(envs, 0);
      if (with_state) r.state.assign(slots * 4, 0.0);
      v1::Batch b;
      std::vector<TensorFrame> frames;
      BatchToProto(r, spec, &b, TensorLayout::kPacked, &frames);
      // Under 32 KiB the blob is the message's; over it, pieces of frame 1.
      const size_t blob =
          frames.empty() ? b.packed().size() : frames.back().offset + frames.back().size;
      INFO("envs " << envs << ", state " << with_state);
      CHECK(blob <= MaxPackedBlobBytes(spec, envs, with_state));
      CHECK(blob + 8 * kPackedAlignment >= MaxPackedBlobBytes(spec, envs, with_state));
      if (!frames.empty()) CHECK(LastPieceOfFrame(frames, 0) == frames.size() - 1);
    }
  }
  const std::vector<TensorFrame> two = {
      {nullptr, 8, 1, 0}, {nullptr, 8, 1, 16}, {nullptr, 4, 2, 0}};
  CHECK(LastPieceOfFrame(two, 0) == 1);
  CHECK(LastPieceOfFrame(two, 1) == 1);
  CHECK(LastPieceOfFrame(two, 2) == 2);
}

}  // namespace
}  // namespace atcsim
