// The ATC simulator of paper §2.1: aircraft at one flight level flying straight lines at constant
// speed, instant turns (or, as an option, a finite turn rate), removal within the exit radius,
// and intrusion counting per sub-step.
#ifndef ATCSIM_SERVER_CORE_SIMULATOR_H_
#define ATCSIM_SERVER_CORE_SIMULATOR_H_

#include <Eigen/Core>
#include <cmath>
#include <cstdint>
#include <vector>

#include "server/core/scenario.h"
#include "server/core/spatial_grid.h"
#include "server/core/state_io.h"
#include "server/core/status.h"

namespace atcsim {

// Read-only physical parameters of the simulation.
struct SimConfig {
  double substep_s = 5.0;       // one kinematic update; intrusions are counted once per sub-step
  double separation_nm = 5.0;   // a present pair closer than this is an intrusion
  double exit_radius_nm = 5.0;  // an aircraft within this distance of its exit point is removed
  // 0: turns are instant (the paper's). Otherwise the heading turns toward the instructed one
  // by at most this many degrees a second: at the start of each sub-step by up to
  // turn_rate_deg_s * substep_s, then straight for the sub-step (3: a standard-rate turn).
  double turn_rate_deg_s = 0.0;
};

// Checks every field; the error names the field and its value.
Status ValidateSimConfig(const SimConfig& config);

// Mutable simulation state for one episode. Aircraft keep their index (slot) for the whole
// episode; removed aircraft stay in the arrays with present(i) == false and do not move.
class Simulator {
 public:
  // Creates an empty simulator; call Reset before anything else.
  explicit Simulator(const SimConfig& config) : config_(config) {}

  // Loads a scenario: every aircraft present, heading straight to its exit, time 0.
  Status Reset(const Scenario& scenario);

  // Adds `degrees` (clockwise positive) to aircraft i's heading, at once or, with a turn rate,
  // over the next sub-steps (added to any turn still under way), and counts one executed action.
  void Turn(int i, double degrees);

  // Moves every present aircraft for one sub-step, removes those that reached their exit, then
  // counts intrusions among the aircraft still present. Returns that sub-step's intrusion count.
  int Advance();

  // Number of aircraft slots in the scenario.
  int num_aircraft() const { return static_cast<int>(x_.size()); }
  // Number of aircraft still present.
  int num_present() const { return static_cast<int>(present_list_.size()); }
  // Slots of the present aircraft, ascending.
  const std::vector<int>& present_list() const { return present_list_; }
  // Whether aircraft i is still in the simulation.
  bool present(int i) const { return present_[i] != 0; }
  // Whether aircraft i was part of an intrusion in the last sub-step.
  bool in_intrusion(int i) const { return in_intrusion_[i] != 0; }
  // Degrees of instructed turn aircraft i has still to fly (0 with instant turns).
  double remaining_turn_deg(int i) const { return remaining_turn_deg_[i]; }
  // Simulated seconds since reset.
  double time_s() const { return time_s_; }
  // Sub-steps since reset.
  int64_t substeps() const { return substeps_; }

  // Position (NM, x east, y north).
  double x(int i) const { return x_[i]; }
  double y(int i) const { return y_[i]; }
  // Exit point (NM).
  double exit_x(int i) const { return exit_x_[i]; }
  double exit_y(int i) const { return exit_y_[i]; }
  // Heading in degrees clockwise from north, in [0, 360), and its sine and cosine.
  double heading_deg(int i) const { return heading_deg_[i]; }
  double heading_sin(int i) const { return heading_sin_[i]; }
  double heading_cos(int i) const { return heading_cos_[i]; }
  // Ground speed (kt) and velocity components (kt, east and north).
  double speed_kt(int i) const { return speed_kt_[i]; }
  double vx_kt(int i) const { return vx_[i]; }
  double vy_kt(int i) const { return vy_[i]; }
  // Straight-line distance from aircraft i to its exit point (NM).
  double DistanceToExit(int i) const;
  // Bearing to the exit minus heading, in degrees, in [-180, 180].
  double DriftDeg(int i) const;
  // sin and cos of the drift, from the unit vectors (no angle is formed); (0, 1) on the exit
  // point itself.
  void DriftSinCos(int i, double* s, double* c) const {
    double distance;
    const bool at_exit = DriftSinCosUnchecked(i, s, c, &distance);
    *s = at_exit ? 0.0 : *s;
    *c = at_exit ? 1.0 : *c;
  }
  // DriftSinCos without the exit-point case, where it gives zeros (of either sign) and returns
  // true; *distance is DistanceToExit(i), bit for bit. Inline and branch-free, so a loop over
  // aircraft vectorises.
  bool DriftSinCosUnchecked(int i, double* s, double* c, double* distance) const {
    const double dx = exit_x_[i] - x_[i], dy = exit_y_[i] - y_[i];
    const double d = std::sqrt(dx * dx + dy * dy);
    *distance = d;
    const bool at_exit = d == 0.0;
    const double safe_d = at_exit ? 1.0 : d;
    // Unit vector to the exit is (sin b, cos b); sin(b - h) and cos(b - h) by the
    // angle-difference identities.
    const double sb = dx / safe_d, cb = dy / safe_d;
    *s = sb * heading_cos_[i] - cb * heading_sin_[i];
    *c = cb * heading_cos_[i] + sb * heading_sin_[i];
    return at_exit;
  }

  // Intrusions over the whole episode (pair x sub-step).
  int64_t total_intrusions() const { return total_intrusions_; }
  // Executed actions per aircraft.
  const std::vector<int32_t>& actions_per_aircraft() const { return actions_; }
  // Distance flown by aircraft i so far (NM).
  double distance_flown(int i) const { return flown_[i]; }
  // Σ flown / Σ (straight start-exit distance − exit radius) − 1; an aircraft still present adds
  // its remaining straight distance beyond the exit radius.
  double DistanceOverhead() const;
  // Counts present pairs closer than the separation by brute force (a reference for tests).
  int CountIntrusionsBruteForce() const;
  // From how many present aircraft on Advance counts intrusions through a uniform grid rather
  // than over all pairs (default kIntrusionGridMinPresent). The count and flags are the same
  // either way; tests and benchmarks set it to compare the two.
  void set_grid_min_present(int count) { grid_min_present_ = count; }
  int grid_min_present() const { return grid_min_present_; }

  // The parameters in use.
  const SimConfig& config() const { return config_; }

  // Writes the episode's whole state (not the config, which the snapshot's header identifies).
  void SaveState(StateWriter* out) const;
  // Reads a state SaveState wrote for `num_aircraft` aircraft. A short read or a value no
  // simulator holds fails with INVALID_ARGUMENT naming it and leaves *this partly read, so load
  // into a copy.
  Status LoadState(StateReader* in, int num_aircraft);

 private:
  void CountIntrusions();
  // CountIntrusions' pair search over a grid of present_x_, present_y_; returns the count.
  int64_t CountIntrusionsOnGrid();
  // Turns aircraft i's heading by `degrees` now.
  void Rotate(int i, double degrees);
  // With a turn rate: each present aircraft flies the next part of its remaining turn.
  void FlyTurns();

  SimConfig config_;
  Eigen::ArrayXd x_, y_, exit_x_, exit_y_, speed_kt_, vx_, vy_;
  Eigen::ArrayXd heading_deg_, heading_sin_, heading_cos_;
  Eigen::ArrayXd flown_, straight_, moving_;  // moving_: 1.0 for present aircraft, else 0.0
  std::vector<uint8_t> present_, in_intrusion_;
  std::vector<int> present_list_;
  std::vector<double> present_x_, present_y_;  // CountIntrusions' scratch, by present_list_ order
  UniformGrid grid_;                           // CountIntrusionsOnGrid's scratch
  int grid_min_present_ = kIntrusionGridMinPresent;
  std::vector<int32_t> actions_;
  std::vector<double> remaining_turn_deg_;
  double time_s_ = 0;
  int64_t substeps_ = 0;
  int last_intrusions_ = 0;
  int64_t total_intrusions_ = 0;
};

}  // namespace atcsim

#endif  // ATCSIM_SERVER_CORE_SIMULATOR_H_
