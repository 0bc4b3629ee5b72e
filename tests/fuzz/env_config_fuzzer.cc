// Fuzzes the env config and its params as a client sends them (a wire EnvConfig: env name, M, N,
// termination and named params). A config the decoder accepts must (1) be reproduced exactly by
// its resolved params, as a spec reports them, and (2) give an env that resets and steps with
// every active agent's observation inside its spec's feature ranges and finite rewards.
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <memory>
#include <vector>

#include "atcsim/v2/atcsim.pb.h"
#include "server/env/env.h"
#include "server/env/env_config.h"
#include "server/service/codec.h"
#include "server/tools/run_episode.h"
#include "tests/fuzz/fuzz_util.h"

namespace {

// Rebuilds a config as a client would from its spec: the env, M and N, the termination and
// every other resolved param.
atcsim::EnvConfig FromResolvedParams(const atcsim::EnvConfig& config) {
  atcsim::v2::EnvConfig wire;
  wire.set_env(config.name);
  wire.set_num_aircraft(config.scenario.num_aircraft);
  wire.set_num_neighbours(config.num_neighbours);
  wire.set_termination(atcsim::TerminationModeName(config.termination));
  for (const auto& [name, value] : atcsim::ListConfigParams(config)) {
    if (name != "scenario.num_aircraft" && name != "num_neighbours") {
      (*wire.mutable_params())[name] = value;
    }
  }
  atcsim::EnvConfig rebuilt;
  FUZZ_CHECK(atcsim::EnvConfigFromProto(wire, &rebuilt).ok());
  return rebuilt;
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  QuietLogs();
  atcsim::v2::EnvConfig wire;
  if (!wire.ParseFromArray(data, static_cast<int>(size))) return 0;
  atcsim::EnvConfig config;
  if (!atcsim::EnvConfigFromProto(wire, &config).ok()) return 0;

  const atcsim::EnvConfig rebuilt = FromResolvedParams(config);
  FUZZ_CHECK(atcsim::ListConfigParams(rebuilt) == atcsim::ListConfigParams(config));

  // Valid but slow configs (many aircraft, many sub-steps a step) are left to the benchmarks.
  if (config.scenario.num_aircraft > 40 || config.substeps_per_step() > 64) return 0;
  std::unique_ptr<atcsim::Env> env;
  FUZZ_CHECK(atcsim::Env::Create(config, &env).ok());
  const atcsim::EnvSpec& spec = env->spec();
  atcsim::OwnedBuffers buffers(spec);
  if (!env->Reset(size, buffers.view()).ok()) return 0;  // e.g. a density no scenario meets
  std::vector<float> actions(static_cast<size_t>(spec.num_agents) * spec.action_dim);
  for (int step = 0; step < 12 && !env->episode_over(); ++step) {
    for (int agent = 0; agent < spec.num_agents; ++agent) {
      if (!buffers.active[agent]) continue;
      for (int f = 0; f < spec.obs_dim; ++f) {
        const float v = buffers.obs[static_cast<size_t>(agent) * spec.obs_dim + f];
        const atcsim::FeatureSpec& feature = spec.obs_features[f];
        if (!(v >= feature.low && v <= feature.high)) {
          std::fprintf(stderr, "agent %d feature %s = %g outside [%g, %g] at step %d\n", agent,
                       feature.name.c_str(), v, feature.low, feature.high, step);
        }
        FUZZ_CHECK(v >= feature.low && v <= feature.high);
      }
      FUZZ_CHECK(std::isfinite(buffers.reward[agent]));
    }
    for (size_t i = 0; i < actions.size(); ++i) {
      actions[i] = size == 0 ? 0.0f : data[(i + step) % size] / 127.5f - 1.0f;
    }
    FUZZ_CHECK(env->Step(actions.data(), buffers.view()).ok());
  }
  return 0;
}
