// atcsim-baseline: runs the no-action baseline (paper §2.3: "all the scenarios were also run
// without taking any action") or the MVP resolver over a named scenario set and prints the
// metrics table.
#include <cmath>
#include <cstdio>
#include <fstream>
#include <iostream>
#include <sstream>

#include "server/env/env.h"
#include "server/env/floor.h"
#include "server/env/geometric.h"
#include "server/env/mvp.h"
#include "server/tools/flags.h"
#include "server/tools/run_episode.h"

namespace atcsim {
namespace {

struct Moments {
  double sum = 0, sum2 = 0;
  int n = 0;
  void Add(double v) {
    sum += v;
    sum2 += v * v;
    ++n;
  }
  double mean() const { return n ? sum / n : 0; }
  double stddev() const {
    if (n < 2) return 0;
    const double m = mean();
    return std::sqrt(std::max(0.0, (sum2 - n * m * m) / (n - 1)));
  }
};

int Fail(const Status& s) {
  std::cerr << "atcsim-baseline: " << s.ToString() << "\n";
  return 2;
}

// The resolvers' settings, and which one acts ("none", "mvp" or "geometric").
struct PolicyChoice {
  std::string name;
  MvpConfig mvp;
  GeometricConfig geometric;
};

// Runs one episode from the env's reset state under the chosen policy.
void RunEpisode(Env* env, const PolicyChoice& policy, OwnedBuffers* buffers) {
  std::vector<float> actions = NoActionJoint(env->spec());
  while (!env->episode_over()) {
    if (policy.name == "mvp") MvpJointAction(*env, policy.mvp, actions.data());
    if (policy.name == "geometric") GeometricJointAction(*env, policy.geometric, actions.data());
    env->Step(actions.data(), buffers->view());
  }
}

int Main(int argc, char** argv) {
  Flags flags(
      "atcsim-baseline: the no-action baseline, or the MVP resolver, over a named scenario set.\n"
      "Usage: atcsim-baseline [--env SA] [--policy none] [--set test] [--aircraft 10,15,20]\n"
      "                       [--scenarios 1000]");
  flags.Define("env", "SA", "environment: SA, PA, PL5, PL20 or RE");
  flags.Define("policy", "none",
               "none (no action), mvp (the Modified Voltage Potential resolver) or geometric "
               "(the smallest fixed turn that clears the conflict)");
  const MvpConfig mvp_defaults;
  flags.Define("mvp-lookahead-s", std::to_string(mvp_defaults.lookahead_s),
               "MVP: conflicts are predicted this far ahead");
  flags.Define("mvp-margin", std::to_string(mvp_defaults.margin),
               "MVP: the protected zone is the separation minimum times this");
  flags.Define("mvp-min-turn-deg", std::to_string(mvp_defaults.min_turn_deg),
               "MVP: smaller heading changes are not instructed");
  const GeometricConfig geometric_defaults;
  flags.Define("geometric-lookahead-s", std::to_string(geometric_defaults.lookahead_s),
               "geometric: conflicts are predicted this far ahead");
  flags.Define("geometric-margin", std::to_string(geometric_defaults.margin),
               "geometric: the protected zone is the separation minimum times this");
  flags.Define("floor", "false",
               "true: also count the pairs that conflict with no action and, of them, those no "
               "tried manoeuvre separates (the floor of unavoidable intrusions)");
  flags.Define("set", "test", "scenario set: train, validation or test");
  flags.Define("aircraft", "10,15,20", "comma-separated aircraft counts M");
  flags.Define("scenarios", "1000", "scenarios per aircraft count (at most the set size)");
  flags.Define("csv", "", "write per-scenario metrics to this CSV file");
  flags.Define("export", "", "write the first scenario of the first count as JSON to this file");
  flags.Define("replay", "", "run the no-action policy on this scenario JSON file instead");
  if (const std::optional<int> exit = flags.ParseForMain("atcsim-baseline", argc, argv))
    return *exit;
  EnvConfig base;
  Status s = MakeEnvConfig(flags.Get("env"), &base);
  if (!s.ok()) return Fail(s);
  const std::string& policy = flags.Get("policy");
  if (policy != "none" && policy != "mvp" && policy != "geometric") {
    return Fail(InvalidField("--policy", policy, "must be none, mvp or geometric"));
  }
  PolicyChoice choice;
  choice.name = policy;
  MvpConfig& mvp_config = choice.mvp;
  GeometricConfig& geometric_config = choice.geometric;
  if (flags.Get("floor") != "true" && flags.Get("floor") != "false") {
    return Fail(InvalidField("--floor", flags.Get("floor"), "must be true or false"));
  }
  const bool floor = flags.Get("floor") == "true";
  if (!(s = flags.GetDouble("mvp-lookahead-s", &mvp_config.lookahead_s)).ok() ||
      !(s = flags.GetDouble("mvp-margin", &mvp_config.margin)).ok() ||
      !(s = flags.GetDouble("mvp-min-turn-deg", &mvp_config.min_turn_deg)).ok() ||
      !(s = flags.GetDouble("geometric-lookahead-s", &geometric_config.lookahead_s)).ok() ||
      !(s = flags.GetDouble("geometric-margin", &geometric_config.margin)).ok()) {
    return Fail(s);
  }
  if (!(geometric_config.lookahead_s > 0 && std::isfinite(geometric_config.lookahead_s))) {
    return Fail(InvalidField("--geometric-lookahead-s", geometric_config.lookahead_s,
                             "must be finite and > 0"));
  }
  if (!(geometric_config.margin >= 1 && std::isfinite(geometric_config.margin))) {
    return Fail(
        InvalidField("--geometric-margin", geometric_config.margin, "must be finite and >= 1"));
  }
  if (!(mvp_config.lookahead_s > 0 && std::isfinite(mvp_config.lookahead_s))) {
    return Fail(
        InvalidField("--mvp-lookahead-s", mvp_config.lookahead_s, "must be finite and > 0"));
  }
  if (!(mvp_config.margin >= 1 && std::isfinite(mvp_config.margin))) {
    return Fail(InvalidField("--mvp-margin", mvp_config.margin, "must be finite and >= 1"));
  }
  if (!(mvp_config.min_turn_deg >= 0)) {
    return Fail(InvalidField("--mvp-min-turn-deg", mvp_config.min_turn_deg, "must be >= 0"));
  }

  if (!flags.Get("replay").empty()) {
    std::ifstream in(flags.Get("replay"));
    if (!in)
      return Fail(Status(StatusCode::kNotFound,
                         "--replay=" + flags.Get("replay") + ": cannot open the file"));
    std::stringstream text;
    text << in.rdbuf();
    Scenario scenario;
    if (!(s = ScenarioFromJson(text.str(), &scenario)).ok()) return Fail(s);
    base.scenario.num_aircraft = static_cast<int>(scenario.aircraft.size());
    std::unique_ptr<Env> env;
    if (!(s = Env::Create(base, &env)).ok()) return Fail(s);
    OwnedBuffers buffers(env->spec());
    if (!(s = env->ResetToScenario(scenario, buffers.view())).ok()) return Fail(s);
    RunEpisode(env.get(), choice, &buffers);
    const EpisodeMetrics& m = env->metrics();
    std::printf("intrusions=%lld actions=%lld distance_overhead=%.6f steps=%d exited=%d/%d\n",
                static_cast<long long>(m.intrusions), static_cast<long long>(m.actions),
                m.distance_overhead, m.steps, m.aircraft_exited, m.num_aircraft);
    return 0;
  }

  ScenarioSet set;
  if (!(s = ParseScenarioSet(flags.Get("set"), &set)).ok()) return Fail(s);
  std::vector<long long> counts;
  long long scenarios = 0;
  if (!(s = flags.GetIntList("aircraft", &counts)).ok()) return Fail(s);
  if (!(s = flags.GetInt("scenarios", &scenarios)).ok()) return Fail(s);
  if (scenarios < 1 || static_cast<unsigned long long>(scenarios) > ScenarioSetSize(set)) {
    return Fail(InvalidField("--scenarios", scenarios, "must be in [1, set size]"));
  }
  std::ofstream csv;
  if (!flags.Get("csv").empty()) {
    csv.open(flags.Get("csv"));
    csv << "env,policy,set,num_aircraft,index,seed,intrusions,actions,distance_overhead,steps,"
           "exited\n";
  }
  std::printf("%s: env=%s set=%s scenarios=%lld per count\n",
              policy == "mvp"         ? "MVP resolver"
              : policy == "geometric" ? "geometric resolver"
                                      : "no-action baseline",
              flags.Get("env").c_str(), flags.Get("set").c_str(), scenarios);
  std::printf("%4s %22s %18s %22s %10s %8s\n", "M", "intrusions (mean±sd)", "actions/aircraft",
              "distance overhead", "exited", "steps");
  std::string floor_table;
  for (long long count : counts) {
    EnvConfig config = base;
    config.scenario.num_aircraft = static_cast<int>(count);
    std::unique_ptr<Env> env;
    if (!(s = Env::Create(config, &env)).ok()) return Fail(s);
    OwnedBuffers buffers(env->spec());
    Moments intrusions, actions, overhead, exited, steps;
    Moments conflicting, conflicting_intrusions, unresolved, unresolved_intrusions;
    for (long long k = 0; k < scenarios; ++k) {
      uint64_t seed;
      if (!(s = ScenarioSeed(set, config.scenario.num_aircraft, k, &seed)).ok()) return Fail(s);
      if (!(s = env->Reset(seed, buffers.view())).ok()) return Fail(s);
      if (k == 0 && count == counts.front() && !flags.Get("export").empty()) {
        std::ofstream(flags.Get("export")) << ScenarioToJson(env->scenario()) << "\n";
      }
      if (floor) {
        FloorCounts f;
        if (!(s = CountUnavoidablePairs(config, env->scenario(), &f)).ok()) return Fail(s);
        conflicting.Add(f.conflicting_pairs);
        conflicting_intrusions.Add(static_cast<double>(f.conflicting_intrusions));
        unresolved.Add(f.unresolved_pairs);
        unresolved_intrusions.Add(static_cast<double>(f.unresolved_intrusions));
      }
      RunEpisode(env.get(), choice, &buffers);
      const EpisodeMetrics& m = env->metrics();
      intrusions.Add(m.intrusions);
      actions.Add(static_cast<double>(m.actions) / m.num_aircraft);
      overhead.Add(m.distance_overhead);
      exited.Add(static_cast<double>(m.aircraft_exited) / m.num_aircraft);
      steps.Add(m.steps);
      if (csv.is_open()) {
        csv << flags.Get("env") << "," << policy << "," << flags.Get("set") << "," << count << ","
            << k << "," << seed << "," << m.intrusions << "," << m.actions << ","
            << m.distance_overhead << "," << m.steps << "," << m.aircraft_exited << "\n";
      }
    }
    std::printf("%4lld %12.2f ± %7.2f %10.3f ± %5.3f %12.4f ± %7.4f %9.1f%% %8.1f\n", count,
                intrusions.mean(), intrusions.stddev(), actions.mean(), actions.stddev(),
                overhead.mean(), overhead.stddev(), 100 * exited.mean(), steps.mean());
    if (floor) {
      char line[160];
      std::snprintf(line, sizeof line, "%4lld %18.2f %17.2f %17.2f %17.2f %12lld\n", count,
                    conflicting.mean(), conflicting_intrusions.mean(), unresolved.mean(),
                    unresolved_intrusions.mean(),
                    static_cast<long long>(std::lround(unresolved.sum)));
      floor_table += line;
    }
  }
  if (floor) {
    std::printf(
        "\nfloor, per scenario: the pairs that lose separation with no action, and those of them "
        "that\nno tried manoeuvre keeps apart (an upper bound of the unavoidable ones)\n"
        "%4s %18s %17s %17s %17s %12s\n%s",
        "M", "conflicting pairs", "their intrusions", "unresolved pairs", "their intrusions",
        "unresolved", floor_table.c_str());
  }
  return 0;
}

}  // namespace
}  // namespace atcsim

int main(int argc, char** argv) { return atcsim::Main(argc, argv); }
