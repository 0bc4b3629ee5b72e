// Environment configuration and specs (paper §2.1.2, DESIGN §2). An env declares its config and
// spec once; everything an experiment varies is a named field here, never a literal in code.
#ifndef ATCSIM_SERVER_ENV_ENV_CONFIG_H_
#define ATCSIM_SERVER_ENV_ENV_CONFIG_H_

#include <string>
#include <utility>
#include <vector>

#include "server/core/scenario.h"
#include "server/core/simulator.h"
#include "server/core/status.h"

namespace atcsim {

// The five environment variants.
enum class EnvKind { kSA, kPA, kPL5, kPL20, kRE };

// How agents that leave are marked (paper §2.2).
enum class TerminationMode {
  kIndividual,  // an agent's exit step has terminated = 1 (the paper's proposal; default)
  kGlobal,      // terminated = 1 for every agent only when the whole episode terminates
};

// Which observation layout an env uses.
enum class ObservationKind {
  kStandard,  // own drift/distance/speed plus N closest neighbours in the own frame
  kBadea,     // Badea et al.'s layout (RE)
};

// Reward coefficients (reconstructed Table 2). Each term is zero where its coefficient is zero.
struct RewardConfig {
  double intrusion = -1.0;   // per intrusion (pair x sub-step)
  double drift = -0.1;       // x sum over present aircraft of |drift| / 180 deg
  double turn_size = -0.1;   // x |turn| / max_turn_deg, per executed turn
  double priority = 0.0;     // per agent whose priority > 0 (SA: -0.01)
  double action_cost = 0.0;  // per executed turn (PL5, PL20: -0.1)
  // 1: each agent gets its own terms (its intrusions, drift, priority and executed turn) instead
  // of the shared sum; 0 (DESIGN's, the paper's): every agent gets the shared sum.
  double individual = 0.0;
  // Badea et al. (RE): sum over present aircraft of
  //   re_intrusion * in_intrusion + re_drift * (re_drift_offset - |drift in rad|).
  bool badea = false;
  double re_intrusion = -10.0;
  double re_drift = 0.2;
  double re_drift_offset = 0.5;
};

// Everything that defines an environment. Built by MakeEnvConfig from a name, then edited.
struct EnvConfig {
  std::string name = "SA";  // one of SA, PA, PL5, PL20, RE
  EnvKind kind = EnvKind::kSA;
  ScenarioConfig scenario;  // M, sector, speeds, initial separation
  SimConfig sim;            // sub-step, separation, exit radius
  int num_neighbours = 4;   // N closest aircraft observed
  TerminationMode termination = TerminationMode::kIndividual;
  ObservationKind observation = ObservationKind::kStandard;
  double step_s = 5.0;                   // simulated seconds per env step (PL20: 20)
  double max_time_s = 1750.0;            // truncation: 350 x 5 s
  double max_turn_deg = 22.5;            // action 1.0 maps to this turn
  bool use_priority = true;              // SA: actions are (priority, turn) through the filter
  int priority_k = 1;                    // the filter keeps this many actions
  double min_turn_deg = 0.0;             // a turn executes when |turn| > 0 and >= this (PL: 1)
  double cpa_time_cap_s = 1750.0;        // time-to-closest-approach features are capped here
  double badea_lookahead_s = 20.0;       // RE: neighbours sorted by distance in this many s
  double badea_pad_distance_nm = 250.0;  // RE: distance given to missing neighbours
  // 0: an instruction's turn starts in the step it is given (the paper's). k: the pilot starts
  // it k steps later; it counts as an action, and in the reward, when given.
  int pilot_delay_steps = 0;
  RewardConfig reward;

  // Sub-steps per env step (step_s / sim.substep_s).
  int substeps_per_step() const;
  // Env steps until truncation (ceil(max_time_s / step_s)); the last may be shorter.
  int max_steps() const;
  // Action components per agent (2 with the priority filter, else 1).
  int action_dim() const { return use_priority ? 2 : 1; }
};

// Fills `out` with the defaults of the named environment (DESIGN §2). Unknown names fail with
// NOT_FOUND listing the known ones.
Status MakeEnvConfig(const std::string& name, EnvConfig* out);

// The known environment names, in the paper's order.
const std::vector<std::string>& EnvNames();

// Checks every field; the error names the field and its value.
Status ValidateEnvConfig(const EnvConfig& config);

// Parses "individual" or "global".
Status ParseTerminationMode(const std::string& text, TerminationMode* out);
// "individual" or "global".
const char* TerminationModeName(TerminationMode mode);

// Sets a numeric config field by its name (e.g. "reward.drift", "scenario.sector_size_nm",
// "priority_k"). Integer fields need an integral value. Unknown names fail with NOT_FOUND.
Status SetConfigParam(const std::string& name, double value, EnvConfig* config);

// Every numeric field, name -> value, in a fixed order (the names SetConfigParam takes).
std::vector<std::pair<std::string, double>> ListConfigParams(const EnvConfig& config);

// One observation feature: its name, unit, whether it is a 0/1 flag (flags are not normalised),
// and the closed range every observation of it lies in, for the env's scenarios and horizon.
struct FeatureSpec {
  std::string name;
  std::string unit;
  bool is_flag = false;
  float low = 0.0f, high = 0.0f;
};

// What an env's agents see and do, sent once at the handshake.
struct EnvSpec {
  std::string env_name;
  int num_agents = 0;                     // agent slots: one per aircraft
  int obs_dim = 0;                        // features per agent
  std::vector<FeatureSpec> obs_features;  // obs_dim entries, in layout order
  int action_dim = 0;                     // components per agent
  std::vector<std::string> action_names;  // e.g. {"priority", "turn"}
  float action_low = -1.0f, action_high = 1.0f;
  int max_steps = 0;  // truncation horizon in env steps
  double step_s = 0;  // simulated seconds per step
};

// Builds the spec of a validated config.
EnvSpec MakeEnvSpec(const EnvConfig& config);

}  // namespace atcsim

#endif  // ATCSIM_SERVER_ENV_ENV_CONFIG_H_
