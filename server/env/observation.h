// Observation builders (reconstructed Table 1): the standard layout of SA/PA/PL5/PL20 and the
// Badea et al. layout of RE. Raw physical values; the spec names each feature and its unit.
#ifndef ATCSIM_SERVER_ENV_OBSERVATION_H_
#define ATCSIM_SERVER_ENV_OBSERVATION_H_

#include <cstdint>
#include <vector>

#include "server/core/simulator.h"
#include "server/core/spatial_grid.h"
#include "server/env/env_config.h"

namespace atcsim {

// Per-step drift and distance to exit of every aircraft: computed once, read by the observation
// and the reward.
struct DriftCache {
  std::vector<double> sin, cos;     // sin and cos of bearing-to-exit minus heading
  std::vector<double> abs_deg;      // |drift| in degrees, in [0, 180]
  std::vector<double> distance_nm;  // straight-line distance to the exit (DistanceToExit)

  // Recomputes every slot's entries (a removed aircraft's from where it left).
  void Update(const Simulator& sim);
};

// Builds per-agent observations into a caller-owned [num_aircraft, obs_dim] float buffer. Holds
// last step's neighbours (hints that change the speed, never the result), so one builder serves
// one env and is not shared across threads; its scratch space is per thread.
class ObservationBuilder {
 public:
  // A builder for the config's observation kind and neighbour count.
  explicit ObservationBuilder(const EnvConfig& config);

  // Features per agent.
  int obs_dim() const { return obs_dim_; }

  // Forgets the neighbour hints of the last episode (call when the env resets to a new scenario).
  // Hints only speed the selection up: a stale hint gives the same observation, more slowly.
  void ForgetNeighbours();

  // Writes the observation of every slot with observe[slot] != 0 (zeros elsewhere). Neighbours
  // are the present aircraft other than the observer, nearest first (ties: lower slot first).
  // `drift` must be up to date for the observed slots.
  void Build(const Simulator& sim, const DriftCache& drift, const uint8_t* observe, float* obs);

  // From how many present aircraft on Build finds neighbours through a uniform grid rather than
  // over all aircraft (default kNeighbourGridMinPresent). The observations are the same either
  // way; tests and benchmarks set it to compare the two.
  void set_grid_min_present(int count) { grid_min_present_ = count; }

 private:
  // Selects the num_neighbours smallest key_of(k) (k != self_index) by (key, k), ascending, into
  // best_key / best_index; returns how many. Over all k (setting keys[k] = key_of(k)), using and
  // updating the hint of slot `observer`; or, with the grid, around (grid_x, grid_y), the
  // observer's point in the grid's frame, where key_of(k) is the squared distance to k's point.
  template <typename KeyOf>
  int SelectNearest(int observer, int self_index, double grid_x, double grid_y, KeyOf key_of);
  // SelectNearest's search with the grid: rings of cells outward until no cell left can hold a
  // nearer point.
  template <typename KeyOf>
  void GridNearest(double grid_x, double grid_y, int self_index, KeyOf key_of);
  // Keeps the selection (of `want` neighbours) as the observer's hint.
  void RememberNeighbours(int* hint, int want);
  // Insertion scan over keys (self already excluded) into best_key / best_index: the fallback when
  // the hint does not settle the selection.
  void ScanNearest();
  // Writes slot i's own features and zero blocks, and queues its neighbour pairs at index `pairs`
  // onward for the batched feature pass; returns the new pair count.
  size_t QueueStandard(const Simulator& sim, const DriftCache& drift, int i, float* out,
                       size_t pairs);
  void BuildBadea(const Simulator& sim, const DriftCache& drift, int i, float* out);

  // Scratch that lives only within one Build: the present aircraft gathered into contiguous
  // arrays (the hot loops scan them once per observer), the selection's result and the queued
  // neighbour pairs. One per thread, not per builder: a worker steps many envs in turn, and with
  // a copy each their scratch (about 9 KB at M = 20, N = 4) crowded the core's caches.
  struct Scratch {
    std::vector<double> px, py, pvx, pvy, keys;
    std::vector<int> slot, index_of_slot;
    // The selection's result, nearest first.
    std::vector<double> best_key;
    std::vector<int> best_index;
    // With the grid: each present aircraft's point in it, and the grid over them.
    bool use_grid = false;
    std::vector<double> gx, gy;
    UniformGrid grid;
    // Every (observer, neighbour) pair of one Build as arrays: relative position and velocity,
    // key, the observer's heading, where its block goes, and the finished blocks.
    struct PairQueue {
      std::vector<double> rx, ry, ux, uy, key, hs, hc;
      std::vector<float*> out;
      std::vector<float> blocks;
    } pair;
  };
  // This thread's scratch.
  static Scratch& ThreadScratch();

  const EnvConfig config_;
  int obs_dim_;
  Scratch* s_ = nullptr;  // this thread's, set by Build for the calls it makes
  // Per slot, the slots of its last num_neighbours neighbours (-1: none). Any num_neighbours
  // distinct present aircraft bound the nearest ones from above, so last step's list usually
  // turns the selection into a count fused with the key loop.
  std::vector<int> hint_;
  int grid_min_present_ = kNeighbourGridMinPresent;
};

}  // namespace atcsim

#endif  // ATCSIM_SERVER_ENV_OBSERVATION_H_
