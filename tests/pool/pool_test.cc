#include "server/pool/pool.h"

#include <algorithm>
#include <catch2/catch.hpp>
#include <cmath>
#include <cstring>
#include <map>

#include "server/core/rng.h"
#include "server/env/geometric.h"
#include "server/env/mvp.h"
#include "server/tools/run_episode.h"

namespace atcsim {
namespace {

EnvConfig Config(const std::string& name, int m) {
  EnvConfig c;
  REQUIRE(MakeEnvConfig(name, &c).ok());
  c.scenario.num_aircraft = m;
  return c;
}

// Steps every env with seeded random actions for `steps` steps; returns a digest of all output.
uint64_t Rollout(Pool* pool, ThreadPool* threads, int steps) {
  BatchResult r;
  REQUIRE(pool->Reset({}, ResetSpec{}, threads, &r).ok());
  Rng rng(3);
  const size_t n = pool->num_envs() * pool->spec().num_agents * pool->spec().action_dim;
  std::vector<float> actions(n);
  uint64_t h = 1469598103934665603ULL;
  auto mix = [&h](const void* p, size_t bytes) {
    const unsigned char* c = static_cast<const unsigned char*>(p);
    for (size_t i = 0; i < bytes; ++i) h = (h ^ c[i]) * 1099511628211ULL;
  };
  for (int s = 0; s < steps; ++s) {
    for (float& a : actions) a = static_cast<float>(rng.Uniform(-1, 1));
    REQUIRE(pool->Step({}, actions.data(), actions.size(), threads, &r).ok());
    mix(r.obs.data(), r.obs.size() * 4);
    mix(r.reward.data(), r.reward.size() * 4);
    mix(r.terminated.data(), r.terminated.size());
    mix(r.autoreset.data(), r.autoreset.size());
    for (const FinishedEpisode& e : r.episodes) mix(&e.metrics.intrusions, 8);
  }
  return h;
}

TEST_CASE("Results are identical whatever the thread count") {
  // 64 envs give each of two threads four chunks, so which thread steps an env varies between
  // calls as the threads steal from each other.
  for (int envs : {16, 64}) {
    uint64_t reference = 0;
    for (int threads : {1, 2, 4}) {
      ThreadPool tp(threads);
      std::unique_ptr<Pool> pool;
      REQUIRE(Pool::Create(Config("SA", 10), envs, {}, 42, false, &pool).ok());
      // 400 steps: every env finishes at least one episode and autoresets.
      const uint64_t h = Rollout(pool.get(), &tp, 400);
      if (threads == 1) reference = h;
      CHECK(h == reference);
    }
  }
}

TEST_CASE("A pool env matches a standalone env with the same seed") {
  ThreadPool tp(2);
  std::unique_ptr<Pool> pool;
  REQUIRE(Pool::Create(Config("PL5", 8), 3, {11, 22, 33}, 0, false, &pool).ok());
  BatchResult r;
  REQUIRE(pool->Reset({}, ResetSpec{}, &tp, &r).ok());
  std::unique_ptr<Env> env;
  REQUIRE(Env::Create(Config("PL5", 8), &env).ok());
  OwnedBuffers b(env->spec());
  REQUIRE(env->Reset(22, b.view()).ok());
  const size_t per_env = b.obs.size();
  CHECK(std::memcmp(r.obs.data() + per_env, b.obs.data(), per_env * 4) == 0);
}

TEST_CASE("Autoreset: the step after the end resets, ignores the action, reports metrics") {
  ThreadPool tp(1);
  EnvConfig c = Config("PA", 4);
  c.max_time_s = 10;  // two steps
  std::unique_ptr<Pool> pool;
  REQUIRE(Pool::Create(c, 2, {1, 2}, 0, true, &pool).ok());
  BatchResult r;
  REQUIRE(pool->Reset({}, ResetSpec{}, &tp, &r).ok());
  std::vector<float> a(2 * 4, 0.0f);
  REQUIRE(pool->Step({}, a.data(), a.size(), &tp, &r).ok());
  CHECK(r.episodes.empty());
  REQUIRE(pool->Step({}, a.data(), a.size(), &tp, &r).ok());
  REQUIRE(r.episodes.size() == 2);
  CHECK_FALSE(r.episodes[0].closed_by_autoreset);
  CHECK(r.episodes[0].metrics.truncated);
  CHECK(r.episodes[0].metrics.steps == 2);
  CHECK(r.truncated[0] == 1);
  std::fill(a.begin(), a.end(), 1.0f);  // ignored
  REQUIRE(pool->Step({1}, a.data(), 4, &tp, &r).ok());
  CHECK(r.autoreset == std::vector<uint8_t>{1});
  REQUIRE(r.episodes.size() == 1);
  CHECK(r.episodes[0].closed_by_autoreset);
  CHECK(r.episodes[0].env_id == 1);
  CHECK(r.active == std::vector<uint8_t>(4, 1));
  CHECK(pool->env(1).metrics().steps == 0);
  CHECK(pool->env(1).metrics().actions == 0);  // the all-turn action was not executed
  CHECK(r.state.size() == 4 * 4);
  CHECK(r.state[3] == 1.0);  // present flag
}

// Every field of two episodes' metrics, so a mismatch names the field.
void CheckSameMetrics(const EpisodeMetrics& a, const EpisodeMetrics& b) {
  CHECK(a.seed == b.seed);
  CHECK(a.num_aircraft == b.num_aircraft);
  CHECK(a.intrusions == b.intrusions);
  CHECK(a.actions == b.actions);
  CHECK(a.actions_per_aircraft == b.actions_per_aircraft);
  CHECK(a.distance_overhead == b.distance_overhead);
  CHECK(a.steps == b.steps);
  CHECK(a.aircraft_exited == b.aircraft_exited);
  CHECK(a.episode_return == b.episode_return);
  CHECK(a.terminated == b.terminated);
  CHECK(a.truncated == b.truncated);
}

TEST_CASE("The episode an autoreset closes is the one that ended, metrics and all") {
  ThreadPool tp(2);
  std::unique_ptr<Pool> pool;
  REQUIRE(Pool::Create(Config("SA", 10), 8, {}, 5, false, &pool).ok());
  BatchResult r;
  REQUIRE(pool->Reset({}, ResetSpec{}, &tp, &r).ok());
  Rng rng(8);
  std::vector<float> actions(8 * 10 * 2);
  std::map<uint32_t, EpisodeMetrics> ended;         // by env, the episode reported as it ended
  std::map<uint32_t, std::vector<uint64_t>> seeds;  // by env, the seeds of its episodes
  for (uint32_t e = 0; e < 8; ++e) seeds[e].push_back(pool->env(e).scenario().seed);
  int closed = 0;
  for (int step = 0; step < 3000 && closed < 16; ++step) {
    for (float& v : actions) v = static_cast<float>(rng.Uniform(-1, 1));
    REQUIRE(pool->Step({}, actions.data(), actions.size(), &tp, &r).ok());
    for (const FinishedEpisode& e : r.episodes) {
      if (!e.closed_by_autoreset) {
        CHECK(e.metrics.steps > 0);
        CHECK(e.metrics.episode_return != 0.0);
        ended[e.env_id] = e.metrics;
        continue;
      }
      REQUIRE(ended.count(e.env_id) == 1);
      INFO("env " << e.env_id << " at step " << step);
      CheckSameMetrics(e.metrics, ended[e.env_id]);
      ended.erase(e.env_id);
      seeds[e.env_id].push_back(pool->env(e.env_id).scenario().seed);  // the one just started
      ++closed;
    }
  }
  CHECK(closed >= 16);
  int envs_with_two = 0;
  for (auto& [env, list] : seeds) {  // every autoreset starts a scenario of its own
    std::sort(list.begin(), list.end());
    CHECK(std::adjacent_find(list.begin(), list.end()) == list.end());
    envs_with_two += list.size() >= 3;
  }
  CHECK(envs_with_two >= 4);
}

TEST_CASE("Resets without seeds follow each env's own sequence, whatever the ids asked") {
  ThreadPool tp(1);
  std::unique_ptr<Pool> whole, partial;
  REQUIRE(Pool::Create(Config("PA", 5), 4, {}, 9, false, &whole).ok());
  REQUIRE(Pool::Create(Config("PA", 5), 4, {}, 9, false, &partial).ok());
  BatchResult r;
  REQUIRE(whole->Reset({}, ResetSpec{}, &tp, &r).ok());
  REQUIRE(partial->Reset({3, 1}, ResetSpec{}, &tp, &r).ok());
  CHECK(partial->env(3).scenario().seed == whole->env(3).scenario().seed);
  CHECK(partial->env(1).scenario().seed == whole->env(1).scenario().seed);
  const uint64_t first = whole->env(0).scenario().seed;
  REQUIRE(whole->Reset({0}, ResetSpec{}, &tp, &r).ok());
  CHECK(whole->env(0).scenario().seed != first);  // the next of env 0's sequence
  REQUIRE(partial->Reset({0}, ResetSpec{}, &tp, &r).ok());
  CHECK(partial->env(0).scenario().seed == first);  // env 0's first, untouched until now
}

TEST_CASE("The state is each env's aircraft x, y, heading and presence, in request order") {
  ThreadPool tp(1);
  std::unique_ptr<Pool> pool;
  REQUIRE(Pool::Create(Config("PA", 4), 3, {}, 2, true, &pool).ok());
  BatchResult r;
  REQUIRE(pool->Reset({}, ResetSpec{}, &tp, &r).ok());
  const std::vector<float> none(2 * 4, 0.0f);  // straight to the exits, so some leave
  int absent_seen = 0;
  for (int step = 0; step < 300; ++step) {
    REQUIRE(pool->Step({2, 0}, none.data(), none.size(), &tp, &r).ok());
    REQUIRE(r.state.size() == 2 * 4 * 4);
    for (int b = 0; b < 2; ++b) {
      const Simulator& sim = pool->env(r.env_ids[b]).sim();
      for (int i = 0; i < 4; ++i) {
        const double* s = &r.state[(b * 4 + i) * 4];
        CHECK(s[0] == sim.x(i));
        CHECK(s[1] == sim.y(i));
        CHECK(s[2] == sim.heading_deg(i));
        CHECK(s[3] == (sim.present(i) ? 1.0 : 0.0));
        CHECK(r.present[b * 4 + i] == (sim.present(i) ? 1 : 0));
        absent_seen += !sim.present(i);
      }
    }
  }
  CHECK(absent_seen > 0);  // the flags were seen both ways
}

TEST_CASE("PolicyActions gives each named env's resolver joint action, in request order") {
  ThreadPool tp(1);
  std::unique_ptr<Pool> pool;
  REQUIRE(Pool::Create(Config("SA", 12), 3, {}, 4, false, &pool).ok());
  std::vector<float> actions;
  const Status not_reset = pool->PolicyActions({1}, "mvp", &actions);
  CHECK(not_reset.message() == "env 1 has not been reset");
  CHECK(not_reset.field() == "env_ids[0]");
  BatchResult r;
  REQUIRE(pool->Reset({}, ResetSpec{}, &tp, &r).ok());
  CHECK(pool->PolicyActions({}, "none", &actions).code() == StatusCode::kNotFound);
  CHECK(pool->PolicyActions({0, 3}, "mvp", &actions).code() == StatusCode::kNotFound);
  bool acted = false;
  for (int step = 0; step < 400 && !acted; ++step) {
    REQUIRE(pool->PolicyActions({2, 0}, "mvp", &actions).ok());
    REQUIRE(actions.size() == 2 * 12 * 2);
    for (int b = 0; b < 2; ++b) {
      std::vector<float> want(12 * 2);
      MvpJointAction(pool->env(b == 0 ? 2 : 0), MvpConfig{}, want.data());
      CHECK(std::equal(want.begin(), want.end(), actions.begin() + b * 12 * 2));
      for (int i = 0; i < 12; ++i) acted |= want[2 * i] >= 0;
    }
    std::vector<float> geometric;
    REQUIRE(pool->PolicyActions({1}, "geometric", &geometric).ok());
    std::vector<float> want(12 * 2);
    GeometricJointAction(pool->env(1), GeometricConfig{}, want.data());
    CHECK(geometric == want);
    const std::vector<float> none = NoActionJoint(pool->spec());
    std::vector<float> all;
    for (int e = 0; e < 3; ++e) all.insert(all.end(), none.begin(), none.end());
    REQUIRE(pool->Step({}, all.data(), all.size(), &tp, &r).ok());
  }
  CHECK(acted);  // some conflict came up, so the comparison saw turns
}

TEST_CASE("Pool calls are all-or-nothing") {
  ThreadPool tp(2);
  std::unique_ptr<Pool> pool;
  REQUIRE(Pool::Create(Config("SA", 5), 4, {}, 7, false, &pool).ok());
  BatchResult r;
  std::vector<float> a(4 * 5 * 2, -1.0f);
  const Status whole = pool->Step({}, a.data(), a.size(), &tp, &r);
  CHECK(whole.code() == StatusCode::kFailedPrecondition);
  CHECK(whole.field().empty());  // the request holds no field that names the env
  const Status listed = pool->Step({2, 1}, a.data(), 2 * 5 * 2, &tp, &r);
  CHECK(listed.message() == "env 2 has not been reset");
  CHECK(listed.field() == "env_ids[0]");
  REQUIRE(pool->Reset({}, ResetSpec{}, &tp, &r).ok());
  const std::vector<float> obs = r.obs;
  SECTION("one bad action refuses the batch") {
    a[4 * 5 * 2 - 1] = NAN;
    Status s = pool->Step({}, a.data(), a.size(), &tp, &r);
    CHECK(s.message() == "actions[3][4].turn=nan: must be finite and within [-1, 1] (env 3)");
    CHECK(s.field() == "actions[3][4].turn");
    for (int e = 0; e < 4; ++e) CHECK(pool->env(e).metrics().steps == 0);
  }
  SECTION("a bad action names its row of the request, and the env that row steps") {
    a[1 * 5 * 2 + 1] = 2.0f;  // row 1, agent 0, turn
    const Status s = pool->Step({3, 2}, a.data(), 2 * 5 * 2, &tp, &r);
    CHECK(s.field() == "actions[1][0].turn");
    CHECK_THAT(s.message(), Catch::EndsWith("(env 2)"));
  }
  SECTION("unknown and duplicate ids") {
    const Status unknown = pool->Step({0, 9}, a.data(), 20, &tp, &r);
    CHECK(unknown.code() == StatusCode::kNotFound);
    CHECK(unknown.message() == "env_ids[1]=9: the pool has envs 0..3");
    CHECK(unknown.field() == "env_ids[1]");
    const Status twice = pool->Step({1, 1}, a.data(), 20, &tp, &r);
    CHECK_THAT(twice.message(), Catch::Contains("twice"));
    CHECK(twice.field() == "env_ids[1]");
  }
  SECTION("wrong action count") {
    CHECK_THAT(pool->Step({}, a.data(), 7, &tp, &r).message(), Catch::Contains("actions.size=7"));
  }
  SECTION("reset with too few or too many seeds") {
    ResetSpec rs;
    rs.seeds = {1, 2};
    Status s = pool->Reset({}, rs, &tp, &r);
    CHECK_THAT(s.message(), Catch::Contains("seeds.size=2"));
    CHECK(s.field() == "seeds.size");
    rs.seeds = {1, 2, 3};
    s = pool->Reset({0, 1}, rs, &tp, &r);
    CHECK_THAT(s.message(), Catch::Contains("seeds.size=3"));
    CHECK(s.field() == "seeds.size");
  }
  SECTION("reset with seeds and a scenario set") {
    ResetSpec rs;
    rs.seeds = {1, 2, 3, 4};
    rs.use_scenario_set = true;
    rs.scenario_indices = {0, 1, 2, 3};
    const Status s = pool->Reset({}, rs, &tp, &r);
    CHECK(s.code() == StatusCode::kInvalidArgument);
    CHECK(s.field() == "seeds");
    CHECK_THAT(s.message(), Catch::Contains("not both"));
  }
  SECTION("reset to an index past the test set") {
    ResetSpec rs;
    rs.use_scenario_set = true;
    rs.scenario_indices = {0, 1, 2, 1000};
    const Status s = pool->Reset({}, rs, &tp, &r);
    CHECK_THAT(s.message(), Catch::Contains("scenario_indices[3]"));
    CHECK(s.field() == "scenario_indices[3]");
  }
  CHECK(r.obs == obs);  // the output buffers were not touched either
}

TEST_CASE("Reset to the test set gives the set's scenarios") {
  ThreadPool tp(1);
  std::unique_ptr<Pool> pool;
  REQUIRE(Pool::Create(Config("SA", 10), 2, {}, 0, false, &pool).ok());
  ResetSpec rs;
  rs.use_scenario_set = true;
  rs.scenario_indices = {5, 6};
  BatchResult r;
  REQUIRE(pool->Reset({}, rs, &tp, &r).ok());
  uint64_t seed;
  REQUIRE(ScenarioSeed(ScenarioSet::kTest, 10, 6, &seed).ok());
  CHECK(pool->env(1).scenario().seed == seed);
}

TEST_CASE("A pool's envs share one spec") {
  std::unique_ptr<Pool> pool;
  REQUIRE(Pool::Create(Config("SA", 5), 3, {}, 0, false, &pool).ok());
  CHECK(&pool->spec() == &pool->env(1).spec());
  CHECK(&pool->env(0).spec() == &pool->env(2).spec());
}

TEST_CASE("Pool creation refuses bad configs and unmeetable densities") {
  std::unique_ptr<Pool> pool;
  CHECK(Pool::Create(Config("SA", 5), 0, {}, 0, false, &pool).code() ==
        StatusCode::kInvalidArgument);
  CHECK(Pool::Create(Config("SA", 300), 1, {}, 0, false, &pool).code() == StatusCode::kUnavailable);
  CHECK(Pool::Create(Config("SA", 5), 2, {1}, 0, false, &pool).code() ==
        StatusCode::kInvalidArgument);
}

TEST_CASE("Every call writes every output, so a fresh reply blob needs no zeroing") {
  // The service gives each reply a new, uninitialised blob (or a reply slot holding an older
  // reply): a value left unwritten would leak an older reply's bytes. Here the second pool writes
  // into arrays poisoned before every call, and its results must equal those of a pool that
  // writes into its own BatchResult.
  ThreadPool tp(1);
  for (const std::string& name : EnvNames()) {
    INFO(name);
    std::unique_ptr<Pool> kept, poisoned;
    REQUIRE(Pool::Create(Config(name, 10), 4, {}, 9, true, &kept).ok());
    REQUIRE(Pool::Create(Config(name, 10), 4, {}, 9, true, &poisoned).ok());
    const size_t slots = 4 * kept->spec().num_agents;
    std::vector<float> obs(slots * kept->spec().obs_dim), reward(slots);
    std::vector<uint8_t> terminated(slots), truncated(slots), active(slots), present(slots),
        autoreset(4);
    std::vector<double> state(slots * 4);
    const BatchView view{obs.data(),    reward.data(),  terminated.data(), truncated.data(),
                         active.data(), present.data(), autoreset.data(),  state.data()};
    auto poison = [&] {
      std::fill(obs.begin(), obs.end(), NAN);
      std::fill(reward.begin(), reward.end(), NAN);
      std::fill(state.begin(), state.end(), NAN);
      for (auto* flags : {&terminated, &truncated, &active, &present, &autoreset}) {
        std::fill(flags->begin(), flags->end(), 0xAB);
      }
    };
    auto same = [&](const BatchResult& a) {
      return std::memcmp(a.obs.data(), obs.data(), obs.size() * sizeof(float)) == 0 &&
             std::memcmp(a.reward.data(), reward.data(), reward.size() * sizeof(float)) == 0 &&
             std::memcmp(a.state.data(), state.data(), state.size() * sizeof(double)) == 0 &&
             a.terminated == terminated && a.truncated == truncated && a.active == active &&
             a.present == present && a.autoreset == autoreset;
    };
    BatchResult a;
    REQUIRE(kept->Reset({}, ResetSpec{}, &tp, &a).ok());
    poison();
    REQUIRE(poisoned->Reset({}, ResetSpec{}, &tp, view).ok());
    CHECK(same(a));
    Rng rng(5);
    std::vector<float> actions(slots * kept->spec().action_dim);
    std::vector<FinishedEpisode> episodes;
    int autoresets = 0;
    for (int step = 0; step < 400; ++step) {  // every env ends an episode by then
      for (float& x : actions) x = static_cast<float>(rng.Uniform(-1, 1));
      REQUIRE(kept->Step({}, actions.data(), actions.size(), &tp, &a).ok());
      poison();
      REQUIRE(poisoned->Step({}, actions.data(), actions.size(), &tp, view, &episodes).ok());
      REQUIRE(same(a));
      REQUIRE(episodes.size() == a.episodes.size());
      for (uint8_t r : a.autoreset) autoresets += r;
    }
    CHECK(autoresets > 0);  // the reset path wrote into poisoned arrays too
  }
}

namespace snapshot_test {

// Digest of one BatchResult's outputs, episodes included.
uint64_t Digest(const BatchResult& r) {
  uint64_t h = 1469598103934665603ULL;
  auto mix = [&h](const void* p, size_t bytes) {
    const unsigned char* c = static_cast<const unsigned char*>(p);
    for (size_t i = 0; i < bytes; ++i) h = (h ^ c[i]) * 1099511628211ULL;
  };
  mix(r.obs.data(), r.obs.size() * 4);
  mix(r.reward.data(), r.reward.size() * 4);
  mix(r.terminated.data(), r.terminated.size());
  mix(r.truncated.data(), r.truncated.size());
  mix(r.active.data(), r.active.size());
  mix(r.present.data(), r.present.size());
  mix(r.autoreset.data(), r.autoreset.size());
  for (const FinishedEpisode& e : r.episodes) {
    mix(&e.env_id, 4);
    mix(&e.metrics.seed, 8);
    mix(&e.metrics.intrusions, 8);
    mix(&e.metrics.actions, 8);
    mix(&e.metrics.episode_return, 8);
    mix(&e.metrics.distance_overhead, 8);
  }
  return h;
}

std::vector<std::string_view> Views(const std::vector<std::string>& states) {
  return {states.begin(), states.end()};
}

// Steps the named envs of two pools with the same random actions, comparing every output.
void StepAlike(Pool* a, const std::vector<uint32_t>& ids_a, ThreadPool* threads_a, Pool* b,
               const std::vector<uint32_t>& ids_b, ThreadPool* threads_b, int steps,
               uint64_t seed) {
  Rng rng(seed);
  const size_t n = ids_a.size() * a->spec().num_agents * a->spec().action_dim;
  std::vector<float> actions(n);
  BatchResult ra, rb;
  for (int s = 0; s < steps; ++s) {
    for (float& v : actions) v = static_cast<float>(rng.Uniform(-1, 1));
    REQUIRE(a->Step(ids_a, actions.data(), n, threads_a, &ra).ok());
    REQUIRE(b->Step(ids_b, actions.data(), n, threads_b, &rb).ok());
    REQUIRE(ra.episodes.size() == rb.episodes.size());
    // The envs' ids differ between the pools; everything else must not.
    for (size_t k = 0; k < ra.episodes.size(); ++k) rb.episodes[k].env_id = ra.episodes[k].env_id;
    REQUIRE(Digest(ra) == Digest(rb));
  }
}

}  // namespace snapshot_test

TEST_CASE("A restored env steps as the original, in another pool on other threads") {
  using namespace snapshot_test;
  const auto delayed = [](EnvConfig c) {
    c.pilot_delay_steps = 2;  // turns in flight between instruction and start
    c.sim.turn_rate_deg_s = 3;
    return c;
  };
  for (const EnvConfig& config :
       {Config("SA", 10), Config("PA", 12), Config("RE", 8), delayed(Config("SA", 10))}) {
    ThreadPool one(1), two(2);
    std::unique_ptr<Pool> original, copy;
    REQUIRE(Pool::Create(config, 6, {}, 5, true, &original).ok());
    REQUIRE(Pool::Create(config, 3, {}, 99, true, &copy).ok());
    BatchResult r;
    REQUIRE(original->Reset({}, ResetSpec{}, &one, &r).ok());
    REQUIRE(copy->Reset({}, ResetSpec{}, &two, &r).ok());
    // Into the middle of an episode (and, for some envs, past its end and an autoreset).
    Rng rng(7);
    std::vector<float> actions(6 * config.scenario.num_aircraft * config.action_dim());
    BatchResult last;
    for (int s = 0; s < 40; ++s) {
      for (float& v : actions) v = static_cast<float>(rng.Uniform(-1, 1));
      REQUIRE(original->Step({}, actions.data(), actions.size(), &one, &last).ok());
    }
    std::vector<std::string> states;
    REQUIRE(original->GetState({4, 1, 2}, &states).ok());
    REQUIRE(states.size() == 3);
    BatchResult restored;
    REQUIRE(copy->SetState({0, 1, 2}, Views(states), &two, &restored).ok());
    // What it writes is the original's last step, as a step writes it. (No SECTIONs: Catch2
    // would run each for the first config only.)
    const size_t a = config.scenario.num_aircraft, d = original->spec().obs_dim;
    for (size_t b = 0; b < 3; ++b) {
      const size_t from = std::vector<size_t>{4, 1, 2}[b];
      for (size_t i = 0; i < a; ++i) {
        const bool present = last.present[from * a + i];
        REQUIRE(restored.present[b * a + i] == present);
        REQUIRE(restored.active[b * a + i] == present);
        REQUIRE(restored.reward[b * a + i] == 0.0f);
        if (present) {
          REQUIRE(std::memcmp(&restored.obs[(b * a + i) * d], &last.obs[(from * a + i) * d],
                              d * 4) == 0);
        }
      }
      REQUIRE(std::memcmp(&restored.state[b * a * 4], &last.state[from * a * 4], a * 32) == 0);
    }
    // Snapshots of the copy are the original's bytes.
    std::vector<std::string> again;
    REQUIRE(copy->GetState({0, 1, 2}, &again).ok());
    REQUIRE(again == states);
    // Stepping both gives the same bits, autoresets and episodes included.
    StepAlike(original.get(), {4, 1, 2}, &one, copy.get(), {0, 1, 2}, &two, 400, 11);
  }
}

TEST_CASE("An env saved after its episode ended autoresets to the same next scenario") {
  using namespace snapshot_test;
  ThreadPool threads(1);
  std::unique_ptr<Pool> original, copy;
  REQUIRE(Pool::Create(Config("SA", 6), 1, {}, 3, false, &original).ok());
  REQUIRE(Pool::Create(Config("SA", 6), 1, {}, 4, false, &copy).ok());
  BatchResult r;
  REQUIRE(original->Reset({}, ResetSpec{}, &threads, &r).ok());
  std::vector<float> none(6 * 2, 0.0f);
  for (int k = 0; k < 6; ++k) none[2 * k] = -1.0f;  // no priority: no instruction
  while (!original->env(0).episode_over()) {
    REQUIRE(original->Step({}, none.data(), none.size(), &threads, &r).ok());
  }
  std::vector<std::string> states;
  REQUIRE(original->GetState({}, &states).ok());
  REQUIRE(copy->SetState({}, Views(states), &threads, &r).ok());
  CHECK(std::count(r.active.begin(), r.active.end(), 1) == 0);
  CHECK(copy->env(0).episode_over());
  StepAlike(original.get(), {0}, &threads, copy.get(), {0}, &threads, 5, 1);
  CHECK(copy->env(0).metrics().seed == original->env(0).metrics().seed);
}

TEST_CASE("A snapshot of an env never reset restores one that must be reset") {
  using namespace snapshot_test;
  ThreadPool threads(1);
  std::unique_ptr<Pool> fresh, used;
  REQUIRE(Pool::Create(Config("PL5", 5), 2, {}, 8, false, &fresh).ok());
  REQUIRE(Pool::Create(Config("PL5", 5), 2, {}, 9, false, &used).ok());
  BatchResult r;
  REQUIRE(used->Reset({}, ResetSpec{}, &threads, &r).ok());
  std::vector<std::string> states;
  REQUIRE(fresh->GetState({1}, &states).ok());
  REQUIRE(used->SetState({0}, Views(states), &threads, &r).ok());
  CHECK_FALSE(used->env(0).started());
  CHECK(std::count(r.obs.begin(), r.obs.end(), 0.0f) == static_cast<long>(r.obs.size()));
  std::vector<float> actions(5, 0.0f);
  CHECK(used->Step({0}, actions.data(), actions.size(), &threads, &r).code() ==
        StatusCode::kFailedPrecondition);
  // Its seed sequence came along: the next reset plays the fresh env's first scenario.
  REQUIRE(used->Reset({0}, ResetSpec{}, &threads, &r).ok());
  REQUIRE(fresh->Reset({1}, ResetSpec{}, &threads, &r).ok());
  CHECK(used->env(0).scenario().seed == fresh->env(1).scenario().seed);
}

TEST_CASE("Snapshots that do not fit are refused by place and change nothing") {
  using namespace snapshot_test;
  ThreadPool threads(1);
  std::unique_ptr<Pool> pool;
  REQUIRE(Pool::Create(Config("SA", 8), 2, {}, 1, false, &pool).ok());
  BatchResult r;
  REQUIRE(pool->Reset({}, ResetSpec{}, &threads, &r).ok());
  std::vector<std::string> good, before, after;
  REQUIRE(pool->GetState({}, &good).ok());
  before = good;
  const auto refused = [&](std::vector<std::string> states, const std::string& words) {
    const Status s = pool->SetState({}, Views(states), &threads, &r);
    CHECK(s.code() == StatusCode::kInvalidArgument);
    CHECK_THAT(s.message(), Catch::Contains(words));
    REQUIRE(pool->GetState({}, &after).ok());
    CHECK(after == before);
    return s;
  };
  const auto other = [&](EnvConfig config, TerminationMode mode = TerminationMode::kIndividual) {
    config.termination = mode;
    std::unique_ptr<Pool> p;
    REQUIRE(Pool::Create(config, 1, {}, 1, false, &p).ok());
    std::vector<std::string> s;
    REQUIRE(p->GetState({}, &s).ok());
    return s[0];
  };
  SECTION("a count that is not the ids'") {
    CHECK(refused({good[0]}, "states.size").field() == "states.size");
  }
  SECTION("bytes that are no snapshot, the second named") {
    CHECK(refused({good[0], "hello"}, "not an atcsim env snapshot").field() == "states[1]");
    refused({good[0], ""}, "states[1] (env 1)");
  }
  SECTION("another format version") {
    std::string v = good[1];
    v[8 + 16] = 7;  // the version follows the tag's length and characters
    refused({good[0], v}, "format version 7; this server reads version 1");
  }
  SECTION("damaged bytes anywhere, or cut short") {
    for (size_t at : {size_t{40}, good[1].size() / 2, good[1].size() - 1}) {
      std::string d = good[1];
      d[at] ^= 0x10;
      refused({good[0], d}, "damaged");
    }
    refused({good[0], good[1].substr(0, good[1].size() - 9)}, "damaged");
  }
  SECTION("another env, aircraft count, termination or parameter, named") {
    refused({good[0], other(Config("PA", 8))}, "a snapshot of PA with 8 aircraft; this pool is SA");
    refused({other(Config("SA", 9)), good[1]}, "SA with 9 aircraft");
    refused({good[0], other(Config("SA", 8), TerminationMode::kGlobal)},
            "termination is global there and individual in this pool");
    EnvConfig drift = Config("SA", 8);
    drift.reward.drift = -0.3;
    refused({good[0], other(drift)}, "reward.drift is -0.3 there");
  }
}

}  // namespace
}  // namespace atcsim
