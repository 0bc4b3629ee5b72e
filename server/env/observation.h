// Observation builders (reconstructed Table 1): the standard layout of SA/PA/PL5/PL20 and the
// Badea et al. layout of RE. Raw physical values; the spec names each feature and its unit.
#ifndef ATCSIM_SERVER_ENV_OBSERVATION_H_
#define ATCSIM_SERVER_ENV_OBSERVATION_H_

#include <cstdint>
#include <vector>

#include "server/core/simulator.h"
#include "server/env/env_config.h"

namespace atcsim {

// Per-step drift of the aircraft an env observes: computed once, read by the observation and
// the reward.
struct DriftCache {
  std::vector<double> sin, cos;  // sin and cos of bearing-to-exit minus heading
  std::vector<double> abs_deg;   // |drift| in degrees, in [0, 180]

  // Recomputes the entries of every slot with which[slot] != 0; others keep stale values.
  void Update(const Simulator& sim, const uint8_t* which);
};

// Builds per-agent observations into a caller-owned [num_aircraft, obs_dim] float buffer. Holds
// only scratch space, so one builder serves one env and is not shared across threads.
class ObservationBuilder {
 public:
  // Prepares scratch for the config's neighbour count.
  explicit ObservationBuilder(const EnvConfig& config);

  // Features per agent.
  int obs_dim() const { return obs_dim_; }

  // Writes the observation of every slot with observe[slot] != 0 (zeros elsewhere). Neighbours
  // are the present aircraft other than the observer, nearest first (ties: lower slot first).
  // `drift` must be up to date for the observed slots.
  void Build(const Simulator& sim, const DriftCache& drift, const uint8_t* observe, float* obs);

 private:
  // Selects the num_neighbours smallest keys_[k] (k != self_index), ascending, into best_*;
  // returns how many were found.
  int SelectNearest(int self_index);
  void BuildStandard(const Simulator& sim, const DriftCache& drift, int i, float* out);
  void BuildBadea(const Simulator& sim, const DriftCache& drift, int i, float* out);

  const EnvConfig config_;
  int obs_dim_;
  // The present aircraft gathered once per Build into contiguous arrays (the hot loops scan them
  // once per observer).
  std::vector<double> px_, py_, pvx_, pvy_, keys_;
  std::vector<int> slot_, index_of_slot_;
  std::vector<double> best_key_;
  std::vector<int> best_index_;
};

}  // namespace atcsim

#endif  // ATCSIM_SERVER_ENV_OBSERVATION_H_
