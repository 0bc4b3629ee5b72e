// atcsim-bench-core: single-thread agent-steps per second of every env, including observation
// and reward work, for M in {10, 15, 20, 100, 1000} and N in {2, 4, 8, 12}; beside it, in the same
// run, a naive all-pairs kinematics loop (move + count pairs) as the floor to compare against.
// Every figure is the best of --repeats runs of --seconds each: on a shared machine other tenants
// only ever slow a run down, so the best run is the least disturbed one.
// Then SA N = 4 with the spatial grid against all pairs, for M up to 10,000 (--grid-aircraft).
// Then the pool's batched step (SA, M = 20, N = 4, autoresets and the batch's output arrays
// included) for a few batch sizes: what the server's step costs before any protocol, beside the
// client bench's CPU time per request, and before it the heap a pool's env takes (malloc's
// count). With --cold-kb K the pool rows add the same step with K KB of other memory touched
// before each call (outside the timing): a server's step runs after the client, the I/O threads
// and the kernel have had the cores, and so with its caches cold. Last, after a blank line, what
// of the CPU time the run wanted the machine's hypervisor gave to other guests.
// Usage: atcsim-bench-core [--seconds 0.3] [--repeats 3] [--envs SA,PA,...]
//                          [--aircraft 10,15,20,100,1000] [--neighbours 2,4,8,12]
//                          [--grid-aircraft 10,20,100,1000,10000 | none]
//                          [--pool-envs 1,16,64,256 | none] [--cold-kb 0]
// (--help lists them; a bad or unknown flag exits 2 naming it, before anything runs.)
#include <malloc.h>

#include <algorithm>
#include <chrono>
#include <climits>
#include <cmath>
#include <cstdio>
#include <sstream>
#include <vector>

#include "server/core/rng.h"
#include "server/env/env.h"
#include "server/pool/pool.h"
#include "server/pool/thread_pool.h"
#include "server/tools/flags.h"
#include "server/tools/run_episode.h"

namespace atcsim {
namespace {

using Clock = std::chrono::steady_clock;

double Seconds(Clock::time_point a, Clock::time_point b) {
  return std::chrono::duration<double>(b - a).count();
}

// Keeps the density of M = 20 in 120 NM for the large counts, which the default sector cannot
// hold 10 NM apart.
double SectorFor(int m) { return m <= 20 ? 120.0 : 120.0 * std::sqrt(m / 20.0); }

// The naive floor: constant-velocity motion plus an all-pairs separation check per step.
double NaiveAircraftStepsPerSecond(int m, double budget_s) {
  Rng rng(1);
  std::vector<double> x(m), y(m), vx(m), vy(m);
  const double side = SectorFor(m);
  for (int i = 0; i < m; ++i) {
    x[i] = rng.Uniform(0, side);
    y[i] = rng.Uniform(0, side);
    const double h = rng.Uniform(0, 2 * M_PI);
    vx[i] = 450 * std::sin(h) / 720.0;
    vy[i] = 450 * std::cos(h) / 720.0;
  }
  long long steps = 0;
  volatile long long sink = 0;  // the counts must be computed
  const auto t0 = Clock::now();
  double elapsed = 0;
  while (elapsed < budget_s) {
    for (int rep = 0; rep < 64; ++rep) {
      for (int i = 0; i < m; ++i) {
        x[i] += vx[i];
        y[i] += vy[i];
      }
      int count = 0;
      for (int i = 0; i < m; ++i) {
        for (int j = i + 1; j < m; ++j) {
          const double dx = x[i] - x[j], dy = y[i] - y[j];
          count += dx * dx + dy * dy < 25.0;
        }
      }
      sink += count;
      ++steps;
      // Keep the compiler from collapsing steps: the positions escape to memory every step.
      asm volatile("" : : "r"(x.data()), "r"(y.data()) : "memory");
    }
    elapsed = Seconds(t0, Clock::now());
  }
  return static_cast<double>(steps) * m / elapsed;
}

// Agent-steps per second of one env stepped with random actions (and env steps per second in
// *env_steps_per_s, if given). With grid_min_present >= 0 the simulator and the observations
// switch to the uniform grid from that many present aircraft on (else the defaults hold).
double EnvAgentStepsPerSecond(const std::string& name, int m, int n, double budget_s,
                              int grid_min_present = -1, double* env_steps_per_s = nullptr) {
  EnvConfig c;
  MakeEnvConfig(name, &c);
  c.scenario.num_aircraft = m;
  c.scenario.sector_size_nm = SectorFor(m);
  c.num_neighbours = n;
  std::unique_ptr<Env> env;
  Status s = Env::Create(c, &env);
  if (!s.ok()) {
    std::fprintf(stderr, "%s\n", s.ToString().c_str());
    return 0;
  }
  if (grid_min_present >= 0) env->set_grid_min_present(grid_min_present);
  OwnedBuffers b(env->spec());
  // Pre-drawn random actions: the policy is not what is measured.
  Rng rng(2);
  const int per_step = m * env->spec().action_dim;
  std::vector<float> actions(static_cast<size_t>(per_step) * 64);
  for (float& a : actions) a = static_cast<float>(rng.Uniform(-1, 1));
  uint64_t seed = 0;
  env->Reset(seed++, b.view());
  long long agent_steps = 0, k = 0;
  const auto t0 = Clock::now();
  double elapsed = 0;
  while (elapsed < budget_s) {
    for (int rep = 0; rep < 16; ++rep, ++k) {
      if (env->episode_over()) env->Reset(seed++, b.view());
      env->Step(actions.data() + (k % 64) * per_step, b.view());
      for (int i = 0; i < m; ++i) agent_steps += b.active[i];
    }
    elapsed = Seconds(t0, Clock::now());
  }
  if (env_steps_per_s != nullptr) *env_steps_per_s = k / elapsed;
  return agent_steps / elapsed;
}

// The pool rows' env: SA, M = 20, N = 4.
EnvConfig PoolEnvConfig() {
  EnvConfig c;
  MakeEnvConfig("SA", &c);
  c.scenario.num_aircraft = 20;
  c.num_neighbours = 4;
  return c;
}

// Floats in one step's actions for every env of a pool of `num_envs` envs of `config`.
size_t PoolActionCount(const EnvConfig& config, int num_envs) {
  return static_cast<size_t>(num_envs) * config.scenario.num_aircraft * config.action_dim();
}

// Agent-steps per second of one pool of `num_envs` SA envs (M = 20, N = 4) stepped on one
// thread, every env stepping (and autoresetting) in every call; *us_per_step gets the
// microseconds per call. With cold_bytes > 0 that much other memory is written before each call,
// untimed, so that the call finds the pool's data out of the caches.
double PoolAgentStepsPerSecond(int num_envs, double budget_s, size_t cold_bytes,
                               double* us_per_step) {
  const EnvConfig config = PoolEnvConfig();
  std::unique_ptr<Pool> pool;
  Status s = Pool::Create(config, num_envs, {}, /*base_seed=*/2, /*with_state=*/false, &pool);
  ThreadPool threads(1);
  BatchResult out;
  if (s.ok()) s = pool->Reset({}, ResetSpec{}, &threads, &out);
  if (!s.ok()) {
    std::fprintf(stderr, "%s\n", s.ToString().c_str());
    return 0;
  }
  Rng rng(1);
  const size_t per_step = PoolActionCount(config, num_envs);
  std::vector<float> actions(per_step * 8);
  for (float& a : actions) a = static_cast<float>(rng.Uniform(-1, 1));
  std::vector<unsigned char> other(cold_bytes);
  long long agent_steps = 0, k = 0;
  const auto t0 = Clock::now();
  double stepping = 0;  // the Step calls' own time
  while (Seconds(t0, Clock::now()) < budget_s) {
    // One write per cache line (64 bytes), of a value that changes with every call; the empty
    // asm tells the compiler the memory is read, so that the writes are not dropped as dead.
    for (size_t i = 0; i < other.size(); i += 64) other[i] = static_cast<unsigned char>(i + k);
    asm volatile("" : : "r"(other.data()) : "memory");
    const auto call = Clock::now();
    s = pool->Step({}, actions.data() + (k++ % 8) * per_step, per_step, &threads, &out);
    stepping += Seconds(call, Clock::now());
    if (!s.ok()) {
      std::fprintf(stderr, "%s\n", s.ToString().c_str());
      return 0;
    }
    for (uint8_t a : out.active) agent_steps += a;
  }
  *us_per_step = stepping / k * 1e6;
  return agent_steps / stepping;
}

#if defined(__GLIBC__) && (__GLIBC__ > 2 || (__GLIBC__ == 2 && __GLIBC_MINOR__ >= 33))
// Bytes malloc has handed out and not had back: from its arenas, and the large blocks it maps
// one by one (whether a block is mapped depends on what was freed before, so both count).
size_t HeapInUse() {
  const struct mallinfo2 info = mallinfo2();
  return info.uordblks + info.hblkhd;
}
#define ATCSIM_HAVE_HEAP_IN_USE 1
#endif

// Heap bytes per env of a pool of `num_envs` SA envs (M = 20, N = 4), by malloc's count of the
// bytes in use: once created, and after a reset and five steps (the envs' simulators, and the
// batch's output arrays, which the server keeps per pool). False where it cannot be counted.
bool PoolHeapPerEnv(int num_envs, double* created_bytes, double* stepped_bytes) {
#ifdef ATCSIM_HAVE_HEAP_IN_USE
  const EnvConfig c = PoolEnvConfig();
  ThreadPool threads(1);
  BatchResult out;
  std::vector<float> actions(PoolActionCount(c, num_envs), 0.0f);
  const size_t before = HeapInUse();
  std::unique_ptr<Pool> pool;
  if (!Pool::Create(c, num_envs, {}, /*base_seed=*/2, /*with_state=*/false, &pool).ok()) {
    return false;
  }
  const size_t created = HeapInUse();
  if (!pool->Reset({}, ResetSpec{}, &threads, &out).ok()) return false;
  for (int k = 0; k < 5; ++k) {
    if (!pool->Step({}, actions.data(), actions.size(), &threads, &out).ok()) return false;
  }
  const size_t stepped = HeapInUse();
  *created_bytes = static_cast<double>(created - before) / num_envs;
  *stepped_bytes = static_cast<double>(stepped - before) / num_envs;
  return true;
#else
  (void)num_envs, (void)created_bytes, (void)stepped_bytes;
  return false;
#endif
}

// The "steal" ticks and the busy ticks since boot, every CPU together, from /proc/stat's first
// line (user nice system idle iowait irq softirq steal; idle and iowait are not busy); false
// where it has no steal field. On a shared VM the figures fall as the host's steal rises
// (README), so the run reports what of the CPU time it wanted the host gave to other guests.
bool ReadStealTicks(unsigned long long* steal, unsigned long long* busy) {
  std::FILE* f = std::fopen("/proc/stat", "r");
  if (f == nullptr) return false;
  unsigned long long t[8];
  const int got = std::fscanf(f, "cpu %llu %llu %llu %llu %llu %llu %llu %llu", &t[0], &t[1], &t[2],
                              &t[3], &t[4], &t[5], &t[6], &t[7]);
  std::fclose(f);
  if (got != 8) return false;
  *steal = t[7];
  *busy = t[0] + t[1] + t[2] + t[5] + t[6];
  return true;
}

std::vector<std::string> SplitList(const std::string& text) {
  std::vector<std::string> out;
  std::stringstream ss(text);
  std::string item;
  while (std::getline(ss, item, ',')) out.push_back(item);
  return out;
}

// Reads a flag of comma-separated integers in [1, 1000000] into *out; the error names the flag.
Status PositiveIntList(const Flags& flags, const std::string& name, std::vector<int>* out) {
  std::vector<long long> values;
  ATCSIM_RETURN_IF_ERROR(flags.GetIntList(name, &values));
  for (long long v : values) {
    if (v < 1 || v > 1000000) {
      return InvalidField("--" + name, flags.Get(name), "must be integers in [1, 1000000]");
    }
  }
  out->assign(values.begin(), values.end());
  return Status::Ok();
}

int Main(int argc, char** argv) {
  Flags flags(
      "atcsim-bench-core: single-thread agent-steps per second of every env against a naive\n"
      "kinematics floor, then the pool's batched step (SA, M = 20, N = 4) and the host's steal.\n"
      "Usage: atcsim-bench-core [--seconds 0.3] [--repeats 3] [--envs SA,PA,...] ...");
  flags.Define("seconds", "0.3", "length of one timed cell");
  flags.Define("repeats", "3", "cells per figure; the best is printed");
  std::string all_envs;
  for (const std::string& name : EnvNames()) all_envs += (all_envs.empty() ? "" : ",") + name;
  flags.Define("envs", all_envs, "comma-separated env names");
  flags.Define("aircraft", "10,15,20,100,1000", "comma-separated aircraft counts M");
  flags.Define("neighbours", "2,4,8,12", "comma-separated neighbour counts N");
  flags.Define("grid-aircraft", "10,20,100,1000,10000",
               "aircraft counts M of the spatial grid rows (SA, N = 4), or none");
  flags.Define("pool-envs", "1,16,64,256", "batch sizes of the pool rows, or none");
  flags.Define("cold-kb", "0", "KB of other memory written before each pool step (0: none)");
  if (const std::optional<int> exit = flags.ParseForMain("atcsim-bench-core", argc, argv)) {
    return *exit;
  }
  double budget = 0;
  long long repeats_flag = 0, cold_kb = 0;
  std::vector<int> counts, neighbours, grid_counts, pool_envs;
  const std::vector<std::string> envs = SplitList(flags.Get("envs"));
  Status s = flags.GetDouble("seconds", &budget);
  if (s.ok() && !(budget > 0 && budget <= 3600)) {
    s = InvalidField("--seconds", flags.Get("seconds"), "must be in (0, 3600]");
  }
  if (s.ok()) s = flags.GetInt("repeats", &repeats_flag);
  if (s.ok() && (repeats_flag < 1 || repeats_flag > 1000)) {
    s = InvalidField("--repeats", repeats_flag, "must be in [1, 1000]");
  }
  if (s.ok()) s = flags.GetInt("cold-kb", &cold_kb);
  if (s.ok() && (cold_kb < 0 || cold_kb > (1LL << 22))) {
    s = InvalidField("--cold-kb", cold_kb, "must be in [0, 4194304]");
  }
  for (const std::string& name : envs) {
    EnvConfig unused;
    if (s.ok()) s = MakeEnvConfig(name, &unused);
  }
  if (s.ok() && envs.empty()) s = InvalidField("--envs", flags.Get("envs"), "must not be empty");
  if (s.ok()) s = PositiveIntList(flags, "aircraft", &counts);
  if (s.ok()) s = PositiveIntList(flags, "neighbours", &neighbours);
  if (s.ok() && flags.Get("grid-aircraft") != "none") {
    s = PositiveIntList(flags, "grid-aircraft", &grid_counts);
  }
  if (s.ok() && flags.Get("pool-envs") != "none")
    s = PositiveIntList(flags, "pool-envs", &pool_envs);
  if (!s.ok()) {
    std::fprintf(stderr, "atcsim-bench-core: %s\n", s.message().c_str());
    return 2;
  }
  const int repeats = static_cast<int>(repeats_flag);
  unsigned long long steal_start = 0, busy_start = 0;
  const bool steal_known = ReadStealTicks(&steal_start, &busy_start);
  std::printf(
      "atcsim-bench-core: one thread, best of %d x %.2f s per cell; agent-steps/s "
      "(millions)\n",
      repeats, budget);
  std::printf("M > 20 use a sector of side 120*sqrt(M/20) NM (the density of M = 20).\n\n");
  std::printf("naive all-pairs kinematics floor (aircraft-steps/s, millions):\n");
  std::vector<double> naive;
  for (int m : counts) {
    double best = 0;
    for (int r = 0; r < repeats; ++r) best = std::max(best, NaiveAircraftStepsPerSecond(m, budget));
    naive.push_back(best);
    std::printf("  M=%-5d %8.2f\n", m, naive.back() / 1e6);
  }
  bool failed = false;  // a cell whose env or pool could not be built or stepped
  std::printf("\n%-5s %-6s", "env", "M");
  for (int n : neighbours) std::printf("   N=%-3d  (x naive)", n);
  std::printf("\n");
  for (const std::string& name : envs) {
    for (size_t mi = 0; mi < counts.size(); ++mi) {
      std::printf("%-5s %-6d", name.c_str(), counts[mi]);
      for (int n : neighbours) {
        double rate = 0;
        for (int r = 0; r < repeats; ++r) {
          rate = std::max(rate, EnvAgentStepsPerSecond(name, counts[mi], n, budget));
        }
        failed |= rate <= 0;
        std::printf(" %8.2f (%5.2fx)   ", rate / 1e6, rate / naive[mi]);
      }
      std::printf("\n");
      std::fflush(stdout);
    }
  }
  if (!grid_counts.empty()) {
    // Both paths in the same run, cell by cell, so the machine's drift reaches both alike.
    std::printf(
        "\nspatial grid, SA N=4, one thread: env-steps/s and us per agent-step, all pairs "
        "against the grid\n  %6s %14s %10s %14s %10s %8s\n",
        "M", "all pairs", "us/agent", "grid", "us/agent", "speedup");
    for (int m : grid_counts) {
      // Per path the best run's env steps and agent-steps per second.
      double all_pairs[2] = {0, 0}, grid[2] = {0, 0};
      for (int r = 0; r < repeats; ++r) {
        for (double* best : {all_pairs, grid}) {
          double env_rate = 0;
          const double rate =
              EnvAgentStepsPerSecond("SA", m, 4, budget, best == grid ? 0 : INT_MAX, &env_rate);
          if (rate > best[1]) best[0] = env_rate, best[1] = rate;
        }
      }
      failed |= all_pairs[1] <= 0 || grid[1] <= 0;
      std::printf("  %6d %14.1f %10.3f %14.1f %10.3f %7.2fx\n", m, all_pairs[0], 1e6 / all_pairs[1],
                  grid[0], 1e6 / grid[1], grid[1] / all_pairs[1]);
      std::fflush(stdout);
    }
    std::printf(
        "  beside it, BlueSky with conflict detection: 180 ms a step at 1,000 aircraft (measured "
        "on this VM for issue 32)\n");
  }
  if (!pool_envs.empty()) {
    double created = 0, stepped = 0;
    if (PoolHeapPerEnv(128, &created, &stepped)) {
      std::printf(
          "\nheap per env, SA M=20 N=4, a pool of 128 (malloc's count): %.1f KB once created, "
          "%.1f KB after a reset and 5 steps (the batch outputs included)\n",
          created / 1024, stepped / 1024);
    }
    std::printf("\npool step, SA M=20 N=4, one thread (autoresets and batch outputs included):\n");
    std::printf("  %6s %20s %12s", "envs", "agent-steps/s (M)", "us per step");
    if (cold_kb > 0) std::printf("   us per step, %lld KB touched before each", cold_kb);
    std::printf("\n");
    for (int n : pool_envs) {
      // Best of the repeats for each column; the cold cells alternate with the warm ones, so
      // that the machine's drift reaches both alike.
      double rate = 0, us = 0, cold_rate = 0, cold_us = 0;
      for (int r = 0; r < repeats; ++r) {
        double us_run = 0;
        const double rate_run = PoolAgentStepsPerSecond(n, budget, 0, &us_run);
        if (rate_run > rate) rate = rate_run, us = us_run;
        if (cold_kb > 0) {
          const double cold_run =
              PoolAgentStepsPerSecond(n, budget, static_cast<size_t>(cold_kb) * 1024, &us_run);
          if (cold_run > cold_rate) cold_rate = cold_run, cold_us = us_run;
          failed |= cold_run <= 0;
        }
      }
      failed |= rate <= 0;
      std::printf("  %6d %20.2f %12.1f", n, rate / 1e6, us);
      if (cold_kb > 0) std::printf("   %12.1f (%4.2fx)", cold_us, cold_us / us);
      std::printf("\n");
      std::fflush(stdout);
    }
  }
  unsigned long long steal_end = 0, busy_end = 0;
  if (steal_known && ReadStealTicks(&steal_end, &busy_end)) {
    const double steal = static_cast<double>(steal_end - steal_start);
    const double wanted = steal + static_cast<double>(busy_end - busy_start);
    if (wanted > 0) {
      std::printf("\nhost steal during this run: %.0f%% of the CPU time wanted (/proc/stat)\n",
                  100.0 * steal / wanted);
    }
  }
  return failed ? 1 : 0;
}

}  // namespace
}  // namespace atcsim

int main(int argc, char** argv) { return atcsim::Main(argc, argv); }
