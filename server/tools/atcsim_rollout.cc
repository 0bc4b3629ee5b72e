// atcsim-rollout: runs one env in-process (no server) on a seed with actions read from a file,
// and writes every step's observation and reward. Integration tests compare its output with what
// a client receives over the wire for the same scenario and actions.
//   actions file: float32 [steps, agents, action_dim]; output: per step obs then reward, float32.
#include <cstdio>
#include <cstring>
#include <fstream>
#include <iostream>
#include <vector>

#include "server/env/env.h"
#include "server/tools/flags.h"
#include "server/tools/run_episode.h"

int main(int argc, char** argv) {
  using namespace atcsim;
  Flags flags(
      "atcsim-rollout: an in-process roll-out for cross-checking the server.\n"
      "Usage: atcsim-rollout --actions FILE --out FILE [--env SA] [--aircraft 10] [--seed 0]");
  flags.Define("env", "SA", "environment name");
  flags.Define("aircraft", "10", "aircraft per scenario");
  flags.Define("neighbours", "4", "observed neighbours");
  flags.Define("seed", "0", "scenario seed");
  flags.Define("actions", "", "float32 actions file [steps, agents, action_dim]");
  flags.Define("out", "", "output file");
  if (const std::optional<int> exit = flags.ParseForMain("atcsim-rollout", argc, argv))
    return *exit;
  EnvConfig config;
  long long aircraft, neighbours, seed;
  for (Status s : {MakeEnvConfig(flags.Get("env"), &config), flags.GetInt("aircraft", &aircraft),
                   flags.GetInt("neighbours", &neighbours), flags.GetInt("seed", &seed)}) {
    if (!s.ok()) {
      std::cerr << "atcsim-rollout: " << s.ToString() << "\n";
      return 2;
    }
  }
  config.scenario.num_aircraft = static_cast<int>(aircraft);
  config.num_neighbours = static_cast<int>(neighbours);
  std::unique_ptr<Env> env;
  Status s = Env::Create(config, &env);
  if (!s.ok()) {
    std::cerr << "atcsim-rollout: " << s.ToString() << "\n";
    return 2;
  }
  std::ifstream in(flags.Get("actions"), std::ios::binary);
  std::vector<char> bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  const size_t per_step = static_cast<size_t>(env->spec().num_agents) * env->spec().action_dim;
  const size_t steps = bytes.size() / (per_step * sizeof(float));
  std::vector<float> actions(steps * per_step);
  std::memcpy(actions.data(), bytes.data(), actions.size() * sizeof(float));
  OwnedBuffers b(env->spec());
  std::ofstream out(flags.Get("out"), std::ios::binary);
  auto write = [&] {
    out.write(reinterpret_cast<const char*>(b.obs.data()), b.obs.size() * sizeof(float));
    out.write(reinterpret_cast<const char*>(b.reward.data()), b.reward.size() * sizeof(float));
  };
  if (!(s = env->Reset(static_cast<uint64_t>(seed), b.view())).ok()) {
    std::cerr << "atcsim-rollout: " << s.ToString() << "\n";
    return 1;
  }
  write();
  for (size_t k = 0; k < steps && !env->episode_over(); ++k) {
    if (!(s = env->Step(actions.data() + k * per_step, b.view())).ok()) {
      std::cerr << "atcsim-rollout: " << s.ToString() << "\n";
      return 1;
    }
    write();
  }
  return 0;
}
