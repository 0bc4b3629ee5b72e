// atcsim-digest: prints a 64-bit FNV-1a digest of scenarios and seeded random roll-outs of every
// env. Two builds (Release and Debug, or two machines) must print the same lines: the test script
// compares them to check "same seed, same bits" across build types.
#include <cstdio>
#include <cstring>

#include "server/core/rng.h"
#include "server/env/env.h"
#include "server/tools/run_episode.h"

namespace atcsim {
namespace {

struct Fnv {
  uint64_t h = 1469598103934665603ULL;
  void Add(const void* data, size_t n) {
    const unsigned char* p = static_cast<const unsigned char*>(data);
    for (size_t i = 0; i < n; ++i) h = (h ^ p[i]) * 1099511628211ULL;
  }
};

int Main() {
  uint64_t total = 0;
  for (const std::string& name : EnvNames()) {
    EnvConfig config;
    MakeEnvConfig(name, &config);
    config.scenario.num_aircraft = 12;
    std::unique_ptr<Env> env;
    Status s = Env::Create(config, &env);
    if (!s.ok()) {
      std::fprintf(stderr, "%s\n", s.ToString().c_str());
      return 1;
    }
    OwnedBuffers b(env->spec());
    Fnv fnv;
    Rng rng(Mix64(0xD16E57));
    std::vector<float> actions(static_cast<size_t>(env->spec().num_agents) *
                               env->spec().action_dim);
    for (uint64_t seed = 1; seed <= 5; ++seed) {
      env->Reset(seed, b.view());
      const std::string json = ScenarioToJson(env->scenario());
      fnv.Add(json.data(), json.size());
      while (!env->episode_over()) {
        for (float& a : actions) a = static_cast<float>(rng.Uniform(-1.0, 1.0));
        env->Step(actions.data(), b.view());
        fnv.Add(b.obs.data(), b.obs.size() * sizeof(float));
        fnv.Add(b.reward.data(), b.reward.size() * sizeof(float));
        fnv.Add(b.terminated.data(), b.terminated.size());
        fnv.Add(b.truncated.data(), b.truncated.size());
      }
      const EpisodeMetrics& m = env->metrics();
      fnv.Add(&m.intrusions, sizeof(m.intrusions));
      fnv.Add(&m.distance_overhead, sizeof(m.distance_overhead));
    }
    std::printf("%-5s %016llx\n", name.c_str(), static_cast<unsigned long long>(fnv.h));
    total ^= fnv.h;
  }
  std::printf("all   %016llx\n", static_cast<unsigned long long>(total));
  return 0;
}

}  // namespace
}  // namespace atcsim

int main(int argc, char** argv) {
  if (argc > 1 && (!std::strcmp(argv[1], "--help") || !std::strcmp(argv[1], "-h"))) {
    std::printf(
        "atcsim-digest: a digest of scenarios and seeded random roll-outs of every env, one line\n"
        "an env and one for all; two builds or machines must print the same lines.\n"
        "Usage: atcsim-digest (no arguments)\n");
    return 0;
  }
  if (argc > 1) {
    std::fprintf(stderr, "atcsim-digest: unexpected argument '%s' (it takes none; see --help)\n",
                 argv[1]);
    return 2;
  }
  return atcsim::Main();
}
