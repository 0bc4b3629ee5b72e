// atcsim-digest: prints a 64-bit FNV-1a digest of scenarios and seeded random roll-outs of every
// env, of SA with priority_k = 2, and of a pool stepped through autoresets on two threads. Two
// builds (Release and Debug, or two machines) must print the same lines, and every build must
// print the lines committed in tests/reference_digest.txt (--check): a behaviour change between
// commits shows there, and a change made on purpose updates that file in the same commit.
#include <cstdio>
#include <cstring>
#include <fstream>
#include <sstream>
#include <string>

#include "server/core/rng.h"
#include "server/env/env.h"
#include "server/pool/pool.h"
#include "server/tools/run_episode.h"

namespace atcsim {
namespace {

struct Fnv {
  uint64_t h = 1469598103934665603ULL;
  void Add(const void* data, size_t n) {
    const unsigned char* p = static_cast<const unsigned char*>(data);
    for (size_t i = 0; i < n; ++i) h = (h ^ p[i]) * 1099511628211ULL;
  }
  template <typename T>
  void AddValue(const T& value) {
    Add(&value, sizeof(value));
  }
  template <typename T>
  void AddVector(const std::vector<T>& values) {
    Add(values.data(), values.size() * sizeof(T));
  }
};

// Every field of the metrics, so a change to any reported figure changes the digest.
void AddMetrics(const EpisodeMetrics& m, Fnv* fnv) {
  fnv->AddValue(m.seed);
  fnv->AddValue(m.num_aircraft);
  fnv->AddValue(m.intrusions);
  fnv->AddValue(m.actions);
  fnv->AddVector(m.actions_per_aircraft);
  fnv->AddValue(m.distance_overhead);
  fnv->AddValue(m.steps);
  fnv->AddValue(m.aircraft_exited);
  fnv->AddValue(m.episode_return);
  fnv->AddValue(m.terminated);
  fnv->AddValue(m.truncated);
}

// Five seeded episodes of one env under uniform random actions.
Status DigestEnv(const EnvConfig& config, uint64_t* digest) {
  std::unique_ptr<Env> env;
  Status s = Env::Create(config, &env);
  if (!s.ok()) return s;
  OwnedBuffers b(env->spec());
  Fnv fnv;
  Rng rng(Mix64(0xD16E57));
  std::vector<float> actions(static_cast<size_t>(env->spec().num_agents) * env->spec().action_dim);
  for (uint64_t seed = 1; seed <= 5; ++seed) {
    env->Reset(seed, b.view());
    const std::string json = ScenarioToJson(env->scenario());
    fnv.Add(json.data(), json.size());
    fnv.AddVector(b.obs);
    while (!env->episode_over()) {
      for (float& a : actions) a = static_cast<float>(rng.Uniform(-1.0, 1.0));
      env->Step(actions.data(), b.view());
      fnv.AddVector(b.obs);
      fnv.AddVector(b.reward);
      fnv.AddVector(b.terminated);
      fnv.AddVector(b.truncated);
      fnv.AddVector(b.active);
    }
    AddMetrics(env->metrics(), &fnv);
  }
  *digest = fnv.h;
  return Status::Ok();
}

// A pool of SA envs stepped on two threads with random actions long enough for every env to
// autoreset several times; hashes every batch output and every finished episode.
Status DigestPool(uint64_t* digest) {
  EnvConfig config;
  MakeEnvConfig("SA", &config);
  config.scenario.num_aircraft = 8;
  std::unique_ptr<Pool> pool;
  Status s = Pool::Create(config, 6, {}, 7, true, &pool);
  if (!s.ok()) return s;
  ThreadPool threads(2);
  BatchResult out;
  s = pool->Reset({}, ResetSpec{}, &threads, &out);
  if (!s.ok()) return s;
  Fnv fnv;
  Rng rng(Mix64(0x9001));
  std::vector<float> actions(static_cast<size_t>(pool->num_envs()) * pool->spec().num_agents *
                             pool->spec().action_dim);
  for (int step = 0; step < 1500; ++step) {
    for (float& a : actions) a = static_cast<float>(rng.Uniform(-1.0, 1.0));
    s = pool->Step({}, actions.data(), actions.size(), &threads, &out);
    if (!s.ok()) return s;
    fnv.Add(out.obs.data(), out.obs.size() * sizeof(float));
    fnv.AddVector(out.reward);
    fnv.AddVector(out.terminated);
    fnv.AddVector(out.truncated);
    fnv.AddVector(out.active);
    fnv.AddVector(out.present);
    fnv.AddVector(out.autoreset);
    fnv.AddVector(out.state);
    for (const FinishedEpisode& e : out.episodes) {
      fnv.AddValue(e.env_id);
      fnv.AddValue(e.closed_by_autoreset);
      AddMetrics(e.metrics, &fnv);
    }
  }
  *digest = fnv.h;
  return Status::Ok();
}

std::string Line(const std::string& name, uint64_t digest) {
  char line[64];
  std::snprintf(line, sizeof(line), "%-5s %016llx\n", name.c_str(),
                static_cast<unsigned long long>(digest));
  return line;
}

// The digest lines: one per env, SA-k2, pool, and "all" (their xor).
Status Digest(std::string* lines) {
  uint64_t total = 0;
  std::vector<std::pair<std::string, EnvConfig>> cases;
  for (const std::string& name : EnvNames()) {
    EnvConfig config;
    MakeEnvConfig(name, &config);
    config.scenario.num_aircraft = 12;
    cases.emplace_back(name, config);
  }
  EnvConfig top2;
  MakeEnvConfig("SA", &top2);
  top2.scenario.num_aircraft = 12;
  top2.priority_k = 2;
  cases.emplace_back("SA-k2", top2);
  for (const auto& [name, config] : cases) {
    uint64_t digest = 0;
    Status s = DigestEnv(config, &digest);
    if (!s.ok()) return s;
    *lines += Line(name, digest);
    total ^= digest;
  }
  uint64_t digest = 0;
  Status s = DigestPool(&digest);
  if (!s.ok()) return s;
  *lines += Line("pool", digest);
  total ^= digest;
  *lines += Line("all", total);
  return Status::Ok();
}

int Main(const char* check_path) {
  std::string lines;
  Status s = Digest(&lines);
  if (!s.ok()) {
    std::fprintf(stderr, "atcsim-digest: %s\n", s.ToString().c_str());
    return 1;
  }
  std::fputs(lines.c_str(), stdout);
  if (check_path == nullptr) return 0;
  std::ifstream file(check_path);
  if (!file) {
    std::fprintf(stderr, "atcsim-digest: cannot read the reference '%s'\n", check_path);
    return 2;
  }
  std::stringstream reference;
  reference << file.rdbuf();
  if (reference.str() == lines) {
    std::printf("matches %s\n", check_path);
    return 0;
  }
  std::fprintf(stderr,
               "atcsim-digest: the digest differs from %s:\n%s"
               "A change of behaviour made on purpose updates the reference in the same commit:\n"
               "  build/atcsim-digest > tests/reference_digest.txt\n",
               check_path, reference.str().c_str());
  return 1;
}

}  // namespace
}  // namespace atcsim

int main(int argc, char** argv) {
  if (argc > 1 && (!std::strcmp(argv[1], "--help") || !std::strcmp(argv[1], "-h"))) {
    std::printf(
        "atcsim-digest: a digest of scenarios and seeded random roll-outs of every env, of SA "
        "with\n"
        "priority_k = 2 and of an autoresetting pool, one line each and one for all; two builds\n"
        "or machines must print the same lines.\n"
        "Usage: atcsim-digest [--check FILE]\n"
        "  --check FILE  also compare the lines with FILE (tests/reference_digest.txt); exit 1\n"
        "                if they differ\n");
    return 0;
  }
  const char* check_path = nullptr;
  if (argc == 3 && !std::strcmp(argv[1], "--check")) {
    check_path = argv[2];
  } else if (argc > 1) {
    const bool lone_check = argc == 2 && !std::strcmp(argv[1], "--check");
    const char* bad = lone_check ? "--check needs a FILE" : argv[argc > 3 ? 3 : 1];
    std::fprintf(stderr,
                 lone_check ? "atcsim-digest: %s (see --help)\n"
                            : "atcsim-digest: unexpected argument '%s' (usage: [--check FILE]; "
                              "see --help)\n",
                 bad);
    return 2;
  }
  return atcsim::Main(check_path);
}
