#include "server/env/env_config.h"

#include <cmath>

namespace atcsim {
namespace {

bool IsWholeMultiple(double a, double b) {
  const double q = a / b;
  return std::fabs(q - std::round(q)) < 1e-9 && std::round(q) >= 1;
}

Status CheckFinite(const char* field, double v) {
  if (!std::isfinite(v)) return InvalidField(field, v, "must be finite");
  return Status::Ok();
}

}  // namespace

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
    return Status(StatusCode::kNotFound,
                  "env name=" + name + ": unknown environment; known: SA, PA, PL5, PL20, RE");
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
  if (!std::isfinite(c.max_turn_deg) || c.max_turn_deg <= 0 || c.max_turn_deg > 180) {
    return InvalidField("max_turn_deg", c.max_turn_deg, "must be in (0, 180]");
  }
  if (!std::isfinite(c.min_turn_deg) || c.min_turn_deg < 0 || c.min_turn_deg > c.max_turn_deg) {
    return InvalidField("min_turn_deg", c.min_turn_deg, "must be in [0, max_turn_deg]");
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
  ATCSIM_RETURN_IF_ERROR(CheckFinite("reward.intrusion", r.intrusion));
  ATCSIM_RETURN_IF_ERROR(CheckFinite("reward.drift", r.drift));
  ATCSIM_RETURN_IF_ERROR(CheckFinite("reward.turn_size", r.turn_size));
  ATCSIM_RETURN_IF_ERROR(CheckFinite("reward.priority", r.priority));
  ATCSIM_RETURN_IF_ERROR(CheckFinite("reward.action_cost", r.action_cost));
  ATCSIM_RETURN_IF_ERROR(CheckFinite("reward.re_intrusion", r.re_intrusion));
  ATCSIM_RETURN_IF_ERROR(CheckFinite("reward.re_drift", r.re_drift));
  ATCSIM_RETURN_IF_ERROR(CheckFinite("reward.re_drift_offset", r.re_drift_offset));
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
  auto add = [&s](const std::string& name, const char* unit, bool flag) {
    s.obs_features.push_back(FeatureSpec{name, unit, flag});
  };
  if (c.observation == ObservationKind::kStandard) {
    add("own.sin_drift", "1", false);
    add("own.cos_drift", "1", false);
    add("own.distance_to_exit", "NM", false);
    add("own.speed", "kt", false);
    for (int n = 0; n < c.num_neighbours; ++n) {
      const std::string p = "neighbour" + std::to_string(n) + ".";
      add(p + "present", "flag", true);
      add(p + "dx", "NM", false);
      add(p + "dy", "NM", false);
      add(p + "dvx", "kt", false);
      add(p + "dvy", "kt", false);
      add(p + "distance", "NM", false);
      add(p + "time_to_cpa", "s", false);
      add(p + "distance_at_cpa", "NM", false);
    }
  } else {
    add("own.speed", "kt", false);
    add("own.optimal_speed", "kt", false);
    add("own.sin_drift", "1", false);
    add("own.cos_drift", "1", false);
    for (int n = 0; n < c.num_neighbours; ++n) {
      const std::string p = "neighbour" + std::to_string(n) + ".";
      add(p + "distance", "NM", false);
      add(p + "predicted_distance", "NM", false);
      add(p + "dx", "NM", false);
      add(p + "dy", "NM", false);
      add(p + "heading_difference", "deg", false);
    }
  }
  s.obs_dim = static_cast<int>(s.obs_features.size());
  return s;
}

}  // namespace atcsim
