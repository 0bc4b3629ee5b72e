#include "server/service/codec.h"

#include <catch2/catch.hpp>

namespace atcsim {
namespace {

TEST_CASE("Wire configs resolve to registry defaults plus overrides") {
  v2::EnvConfig in;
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
  v2::EnvConfig in;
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
  v2::EnvSpec out;
  EnvSpecToProto(MakeEnvSpec(c), c, &out);
  CHECK(out.obs_dim() == 36);
  CHECK(out.obs_features_size() == 36);
  CHECK(out.obs_features(4).is_flag());
  const EnvSpec spec = MakeEnvSpec(c);
  for (int k = 0; k < 36; ++k) {
    CHECK(out.obs_features(k).low() == spec.obs_features[k].low);
    CHECK(out.obs_features(k).high() == spec.obs_features[k].high);
  }
  CHECK(out.obs_features(3).high() == 500.0f);  // own.speed: the top of the speed band
  CHECK(out.action_names_size() == 2);
  CHECK(out.termination() == "individual");
  CHECK(out.resolved_params().at("reward.priority") == -0.01);
}

TEST_CASE("An actions frame is checked for its size and copied out") {
  EnvConfig c;
  REQUIRE(MakeEnvConfig("SA", &c).ok());
  c.scenario.num_aircraft = 3;
  const EnvSpec spec = MakeEnvSpec(c);
  std::vector<float> v(12, 0.5f);
  std::vector<float> out;
  REQUIRE(DecodeActions(v.data(), 48, 2, spec, &out).ok());
  CHECK(out == v);
  const Status short_frame = DecodeActions(v.data(), 40, 2, spec, &out);
  CHECK(short_frame.field() == "actions");
  CHECK_THAT(short_frame.message(),
             Catch::Contains("actions=40 bytes: must be 2 envs x 3 agents x 2 x 4 bytes "
                             "(float32) = 48"));
  CHECK(DecodeActions(nullptr, 0, 0, spec, &out).ok());  // no envs, no actions
}

TEST_CASE("A blob's arrays follow one another at 16-byte boundaries, the gaps zeroed") {
  EnvConfig c;
  REQUIRE(MakeEnvConfig("SA", &c).ok());
  c.scenario.num_aircraft = 3;  // 3 agents: flag arrays of 3 bytes per env, odd lengths
  const EnvSpec spec = MakeEnvSpec(c);
  for (const bool with_state : {false, true}) {
    INFO("state " << with_state);
    const BlobLayout l = MakeBlobLayout(spec, 5, with_state);
    const size_t slots = 5 * 3;
    CHECK(l.offset[BlobLayout::kObs] == 0);
    CHECK(l.size[BlobLayout::kObs] == slots * 36 * 4);
    CHECK(l.offset[BlobLayout::kReward] == slots * 36 * 4);  // 2160: a multiple of 16
    CHECK(l.offset[BlobLayout::kTerminated] == 2160 + 64);   // 60 bytes of reward, padded
    CHECK(l.offset[BlobLayout::kTruncated] == 2224 + 16);    // 15 flag bytes, padded
    CHECK(l.offset[BlobLayout::kAutoreset] == 2272 + 16);
    CHECK(l.size[BlobLayout::kAutoreset] == 5);
    if (with_state) {
      CHECK(l.offset[BlobLayout::kState] == 2288 + 16);
      CHECK(l.bytes == 2304 + slots * 32);
    } else {
      CHECK(l.size[BlobLayout::kState] == 0);
      CHECK(l.bytes == 2288 + 5);  // ends where autoreset does
    }
    std::vector<char> blob(l.bytes + 16, '\x7f');
    char* base = blob.data();
    const BatchView v = ViewBlob(l, base);
    CHECK(reinterpret_cast<char*>(v.reward) == base + l.offset[BlobLayout::kReward]);
    CHECK(reinterpret_cast<char*>(v.autoreset) == base + l.offset[BlobLayout::kAutoreset]);
    CHECK((v.state != nullptr) == with_state);
    for (int k = 1; k < BlobLayout::kNumArrays; ++k) {
      const size_t end = l.offset[k - 1] + l.size[k - 1];
      for (size_t at = end; at < l.offset[k]; ++at) CHECK(blob[at] == 0);
    }
    CHECK(blob[l.offset[BlobLayout::kObs]] == '\x7f');  // the arrays are the pool's to write
    CHECK(blob[l.bytes] == '\x7f');                     // nothing past the end
  }
}

}  // namespace
}  // namespace atcsim
