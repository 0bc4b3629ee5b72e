#include "server/env/env_config.h"

#include <algorithm>
#include <cmath>

namespace atcsim {
namespace {

bool IsWholeMultiple(double a, double b) {
  const double q = a / b;
  return std::fabs(q - std::round(q)) < 1e-9 && std::round(q) >= 1;
}

// Rewards go out as float32: a coefficient beyond this could overflow one to infinity (a step
// sums a term over every aircraft and pair), and no reward design needs one.
constexpr double kMaxRewardCoefficient = 1e6;

Status CheckRewardCoefficient(const char* field, double v) {
  if (!(std::abs(v) <= kMaxRewardCoefficient)) {
    return InvalidField(field, v, "must be finite, in [-1e6, 1e6]");
  }
  return Status::Ok();
}

// A numeric field of EnvConfig addressable by name.
struct ParamField {
  const char* name;
  double EnvConfig::*as_double;
  int EnvConfig::*as_int;
  double RewardConfig::*reward;
  double ScenarioConfig::*scenario_double;
  int ScenarioConfig::*scenario_int;
  double SimConfig::*sim;
};

const std::vector<ParamField>& ParamFields() {
  static const std::vector<ParamField> kFields = {
      {"scenario.sector_size_nm", nullptr, nullptr, nullptr, &ScenarioConfig::sector_size_nm,
       nullptr, nullptr},
      {"scenario.start_margin_nm", nullptr, nullptr, nullptr, &ScenarioConfig::start_margin_nm,
       nullptr, nullptr},
      {"scenario.min_start_separation_nm", nullptr, nullptr, nullptr,
       &ScenarioConfig::min_start_separation_nm, nullptr, nullptr},
      {"scenario.speed_min_kt", nullptr, nullptr, nullptr, &ScenarioConfig::speed_min_kt, nullptr,
       nullptr},
      {"scenario.speed_max_kt", nullptr, nullptr, nullptr, &ScenarioConfig::speed_max_kt, nullptr,
       nullptr},
      {"scenario.max_tries_per_aircraft", nullptr, nullptr, nullptr, nullptr,
       &ScenarioConfig::max_tries_per_aircraft, nullptr},
      {"sim.substep_s", nullptr, nullptr, nullptr, nullptr, nullptr, &SimConfig::substep_s},
      {"sim.separation_nm", nullptr, nullptr, nullptr, nullptr, nullptr, &SimConfig::separation_nm},
      {"sim.exit_radius_nm", nullptr, nullptr, nullptr, nullptr, nullptr,
       &SimConfig::exit_radius_nm},
      {"sim.turn_rate_deg_s", nullptr, nullptr, nullptr, nullptr, nullptr,
       &SimConfig::turn_rate_deg_s},
      {"step_s", &EnvConfig::step_s, nullptr, nullptr, nullptr, nullptr, nullptr},
      {"max_time_s", &EnvConfig::max_time_s, nullptr, nullptr, nullptr, nullptr, nullptr},
      {"max_turn_deg", &EnvConfig::max_turn_deg, nullptr, nullptr, nullptr, nullptr, nullptr},
      {"priority_k", nullptr, &EnvConfig::priority_k, nullptr, nullptr, nullptr, nullptr},
      {"min_turn_deg", &EnvConfig::min_turn_deg, nullptr, nullptr, nullptr, nullptr, nullptr},
      {"pilot_delay_steps", nullptr, &EnvConfig::pilot_delay_steps, nullptr, nullptr, nullptr,
       nullptr},
      {"cpa_time_cap_s", &EnvConfig::cpa_time_cap_s, nullptr, nullptr, nullptr, nullptr, nullptr},
      {"badea_lookahead_s", &EnvConfig::badea_lookahead_s, nullptr, nullptr, nullptr, nullptr,
       nullptr},
      {"badea_pad_distance_nm", &EnvConfig::badea_pad_distance_nm, nullptr, nullptr, nullptr,
       nullptr, nullptr},
      {"reward.intrusion", nullptr, nullptr, &RewardConfig::intrusion, nullptr, nullptr, nullptr},
      {"reward.drift", nullptr, nullptr, &RewardConfig::drift, nullptr, nullptr, nullptr},
      {"reward.turn_size", nullptr, nullptr, &RewardConfig::turn_size, nullptr, nullptr, nullptr},
      {"reward.priority", nullptr, nullptr, &RewardConfig::priority, nullptr, nullptr, nullptr},
      {"reward.action_cost", nullptr, nullptr, &RewardConfig::action_cost, nullptr, nullptr,
       nullptr},
      {"reward.individual", nullptr, nullptr, &RewardConfig::individual, nullptr, nullptr, nullptr},
      {"reward.re_intrusion", nullptr, nullptr, &RewardConfig::re_intrusion, nullptr, nullptr,
       nullptr},
      {"reward.re_drift", nullptr, nullptr, &RewardConfig::re_drift, nullptr, nullptr, nullptr},
      {"reward.re_drift_offset", nullptr, nullptr, &RewardConfig::re_drift_offset, nullptr, nullptr,
       nullptr},
  };
  return kFields;
}

}  // namespace

Status SetConfigParam(const std::string& name, double value, EnvConfig* c) {
  for (const ParamField& f : ParamFields()) {
    if (name != f.name) continue;
    const bool is_int = f.as_int != nullptr || f.scenario_int != nullptr;
    if (is_int) {
      if (!std::isfinite(value) || value != std::floor(value) || std::fabs(value) > 1e9) {
        return InvalidField(name, value, "must be an integer");
      }
      if (f.as_int) c->*f.as_int = static_cast<int>(value);
      if (f.scenario_int) c->scenario.*f.scenario_int = static_cast<int>(value);
    } else if (f.as_double) {
      c->*f.as_double = value;
    } else if (f.reward) {
      c->reward.*f.reward = value;
    } else if (f.scenario_double) {
      c->scenario.*f.scenario_double = value;
    } else if (f.sim) {
      c->sim.*f.sim = value;
    }
    return Status::Ok();
  }
  // Listed in resolved_params beside the parameters, but set by the config's own fields.
  if (name == "scenario.num_aircraft" || name == "num_neighbours") {
    return FieldError(StatusCode::kInvalidArgument, "params." + name, value,
                      name == "num_neighbours" ? "set it with the config's num_neighbours"
                                               : "set it with the config's num_aircraft");
  }
  return FieldError(StatusCode::kNotFound, "params." + name, value, "unknown config field");
}

std::vector<std::pair<std::string, double>> ListConfigParams(const EnvConfig& c) {
  std::vector<std::pair<std::string, double>> out;
  out.emplace_back("scenario.num_aircraft", c.scenario.num_aircraft);
  out.emplace_back("num_neighbours", c.num_neighbours);
  for (const ParamField& f : ParamFields()) {
    double v = 0;
    if (f.as_int) v = c.*f.as_int;
    if (f.scenario_int) v = c.scenario.*f.scenario_int;
    if (f.as_double) v = c.*f.as_double;
    if (f.reward) v = c.reward.*f.reward;
    if (f.scenario_double) v = c.scenario.*f.scenario_double;
    if (f.sim) v = c.sim.*f.sim;
    out.emplace_back(f.name, v);
  }
  return out;
}

int EnvConfig::substeps_per_step() const {
  return static_cast<int>(std::lround(step_s / sim.substep_s));
}

int EnvConfig::max_steps() const { return static_cast<int>(std::ceil(max_time_s / step_s - 1e-9)); }

const std::vector<std::string>& EnvNames() {
  static const std::vector<std::string> kNames = {"SA", "PA", "PL5", "PL20", "RE"};
  return kNames;
}

Status MakeEnvConfig(const std::string& name, EnvConfig* out) {
  EnvConfig c;
  c.name = name;
  if (name == "SA") {
    c.kind = EnvKind::kSA;
    c.use_priority = true;
    c.reward.priority = -0.01;
  } else if (name == "PA") {
    c.kind = EnvKind::kPA;
    c.use_priority = false;
  } else if (name == "PL5" || name == "PL20") {
    c.kind = name == "PL5" ? EnvKind::kPL5 : EnvKind::kPL20;
    c.use_priority = false;
    c.min_turn_deg = 1.0;
    c.reward.action_cost = -0.1;
    c.step_s = name == "PL5" ? 5.0 : 20.0;
  } else if (name == "RE") {
    c.kind = EnvKind::kRE;
    c.use_priority = false;
    c.observation = ObservationKind::kBadea;
    c.reward = RewardConfig{};
    c.reward.badea = true;
    c.reward.intrusion = 0;
    c.reward.drift = 0;
    c.reward.turn_size = 0;
  } else {
    return FieldError(StatusCode::kNotFound, "env", name,
                      "unknown environment; known: SA, PA, PL5, PL20, RE");
  }
  *out = c;
  return Status::Ok();
}

Status ParseTerminationMode(const std::string& text, TerminationMode* out) {
  if (text == "individual") {
    *out = TerminationMode::kIndividual;
  } else if (text == "global") {
    *out = TerminationMode::kGlobal;
  } else {
    return InvalidField("termination", text, "must be individual or global");
  }
  return Status::Ok();
}

const char* TerminationModeName(TerminationMode mode) {
  return mode == TerminationMode::kIndividual ? "individual" : "global";
}

Status ValidateEnvConfig(const EnvConfig& c) {
  ATCSIM_RETURN_IF_ERROR(ValidateScenarioConfig(c.scenario));
  ATCSIM_RETURN_IF_ERROR(ValidateSimConfig(c.sim));
  if (c.num_neighbours < 1) {
    return InvalidField("num_neighbours", c.num_neighbours, "must be at least 1");
  }
  if (c.num_neighbours > 1024) {
    return InvalidField("num_neighbours", c.num_neighbours, "must be at most 1024");
  }
  if (!std::isfinite(c.step_s) || c.step_s <= 0 || !IsWholeMultiple(c.step_s, c.sim.substep_s)) {
    return InvalidField("step_s", c.step_s, "must be a positive whole multiple of substep_s");
  }
  if (!std::isfinite(c.max_time_s) || c.max_time_s < c.sim.substep_s ||
      !IsWholeMultiple(c.max_time_s, c.sim.substep_s)) {
    return InvalidField("max_time_s", c.max_time_s,
                        "must be a positive whole multiple of substep_s");
  }
  // Steps and horizons are counted in ints of sub-steps: far beyond any episode, far from
  // overflow.
  constexpr double kMaxSubsteps = 1e7;
  if (c.step_s / c.sim.substep_s > kMaxSubsteps) {
    return InvalidField("step_s", c.step_s, "must be at most 1e7 sub-steps");
  }
  if (c.max_time_s / c.sim.substep_s > kMaxSubsteps) {
    return InvalidField("max_time_s", c.max_time_s, "must be at most 1e7 sub-steps");
  }
  if (!std::isfinite(c.max_turn_deg) || c.max_turn_deg <= 0 || c.max_turn_deg > 180) {
    return InvalidField("max_turn_deg", c.max_turn_deg, "must be in (0, 180]");
  }
  if (!std::isfinite(c.min_turn_deg) || c.min_turn_deg < 0 || c.min_turn_deg > c.max_turn_deg) {
    return InvalidField("min_turn_deg", c.min_turn_deg, "must be in [0, max_turn_deg]");
  }
  if (c.pilot_delay_steps < 0 || c.pilot_delay_steps > 1000) {
    return InvalidField("pilot_delay_steps", c.pilot_delay_steps, "must be in [0, 1000]");
  }
  if (c.use_priority && c.priority_k < 1) {
    return InvalidField("priority_k", c.priority_k, "must be at least 1");
  }
  if (!std::isfinite(c.cpa_time_cap_s) || c.cpa_time_cap_s <= 0) {
    return InvalidField("cpa_time_cap_s", c.cpa_time_cap_s, "must be finite and > 0");
  }
  if (!std::isfinite(c.badea_lookahead_s) || c.badea_lookahead_s < 0) {
    return InvalidField("badea_lookahead_s", c.badea_lookahead_s, "must be finite and >= 0");
  }
  if (!std::isfinite(c.badea_pad_distance_nm) || c.badea_pad_distance_nm < 0) {
    return InvalidField("badea_pad_distance_nm", c.badea_pad_distance_nm,
                        "must be finite and >= 0");
  }
  const RewardConfig& r = c.reward;
  ATCSIM_RETURN_IF_ERROR(CheckRewardCoefficient("reward.intrusion", r.intrusion));
  ATCSIM_RETURN_IF_ERROR(CheckRewardCoefficient("reward.drift", r.drift));
  ATCSIM_RETURN_IF_ERROR(CheckRewardCoefficient("reward.turn_size", r.turn_size));
  ATCSIM_RETURN_IF_ERROR(CheckRewardCoefficient("reward.priority", r.priority));
  ATCSIM_RETURN_IF_ERROR(CheckRewardCoefficient("reward.action_cost", r.action_cost));
  if (r.individual != 0.0 && r.individual != 1.0) {
    return InvalidField("reward.individual", r.individual, "must be 0 (shared) or 1 (individual)");
  }
  ATCSIM_RETURN_IF_ERROR(CheckRewardCoefficient("reward.re_intrusion", r.re_intrusion));
  ATCSIM_RETURN_IF_ERROR(CheckRewardCoefficient("reward.re_drift", r.re_drift));
  ATCSIM_RETURN_IF_ERROR(CheckRewardCoefficient("reward.re_drift_offset", r.re_drift_offset));
  return Status::Ok();
}

EnvSpec MakeEnvSpec(const EnvConfig& c) {
  EnvSpec s;
  s.env_name = c.name;
  s.num_agents = c.scenario.num_aircraft;
  s.action_dim = c.action_dim();
  s.action_names = c.use_priority ? std::vector<std::string>{"priority", "turn"}
                                  : std::vector<std::string>{"turn"};
  s.max_steps = c.max_steps();
  s.step_s = c.step_s;
  // The ranges follow from the generator and the horizon (the protocol plays only generated
  // scenarios): starts and exits lie in the square sector, speeds stay in their band, and no
  // aircraft flies further than the top speed over max_time_s, so no two are ever further apart
  // than the sector's diagonal plus twice that. Each range holds 0, the value of every feature of
  // an absent aircraft's slot.
  const double travel_nm = c.scenario.speed_max_kt * c.max_time_s / 3600.0;
  const double reach_nm = c.scenario.sector_size_nm * std::sqrt(2.0) + 2.0 * travel_nm;
  const double v_min = 0.0, v_max = c.scenario.speed_max_kt;
  auto add = [&s](const std::string& name, const char* unit, bool flag, double low, double high) {
    s.obs_features.push_back(
        FeatureSpec{name, unit, flag, static_cast<float>(low), static_cast<float>(high)});
  };
  if (c.observation == ObservationKind::kStandard) {
    add("own.sin_drift", "1", false, -1, 1);
    add("own.cos_drift", "1", false, -1, 1);
    add("own.distance_to_exit", "NM", false, 0, reach_nm);
    add("own.speed", "kt", false, v_min, v_max);
    for (int n = 0; n < c.num_neighbours; ++n) {
      const std::string p = "neighbour" + std::to_string(n) + ".";
      add(p + "present", "flag", true, 0, 1);
      add(p + "dx", "NM", false, -reach_nm, reach_nm);
      add(p + "dy", "NM", false, -reach_nm, reach_nm);
      add(p + "dvx", "kt", false, -2 * v_max, 2 * v_max);
      add(p + "dvy", "kt", false, -2 * v_max, 2 * v_max);
      add(p + "distance", "NM", false, 0, reach_nm);
      add(p + "time_to_cpa", "s", false, 0, c.cpa_time_cap_s);
      add(p + "distance_at_cpa", "NM", false, 0, reach_nm);
    }
  } else {
    // A missing neighbour is padded to badea_pad_distance_nm; the predicted distance looks
    // badea_lookahead_s ahead at the relative speed, at most twice the top speed.
    const double far_nm = std::max(reach_nm, c.badea_pad_distance_nm);
    const double ahead_nm = 2.0 * v_max * c.badea_lookahead_s / 3600.0;
    add("own.speed", "kt", false, v_min, v_max);
    add("own.optimal_speed", "kt", false, v_min, v_max);
    add("own.sin_drift", "1", false, -1, 1);
    add("own.cos_drift", "1", false, -1, 1);
    for (int n = 0; n < c.num_neighbours; ++n) {
      const std::string p = "neighbour" + std::to_string(n) + ".";
      add(p + "distance", "NM", false, 0, far_nm);
      add(p + "predicted_distance", "NM", false, 0, far_nm + ahead_nm);
      add(p + "dx", "NM", false, -reach_nm, reach_nm);
      add(p + "dy", "NM", false, -reach_nm, reach_nm);
      add(p + "heading_difference", "deg", false, -180, 180);
    }
  }
  s.obs_dim = static_cast<int>(s.obs_features.size());
  return s;
}

}  // namespace atcsim
