#include "server/core/scenario.h"

#include <cmath>
#include <nlohmann/json.hpp>

#include "server/core/rng.h"

namespace atcsim {
namespace {

bool Finite(double v) { return std::isfinite(v); }

// A point uniform on the perimeter of the square [0, side]^2.
void PointOnPerimeter(double side, double u, double* x, double* y) {
  const double t = u * 4.0 * side;
  const int edge = static_cast<int>(t / side);
  const double along = t - edge * side;
  switch (edge) {
    case 0:
      *x = along;
      *y = 0.0;
      break;  // south edge, west to east
    case 1:
      *x = side;
      *y = along;
      break;  // east edge, south to north
    case 2:
      *x = side - along;
      *y = side;
      break;  // north edge, east to west
    default:
      *x = 0.0;
      *y = side - along;
      break;  // west edge, north to south
  }
}

}  // namespace

Status ValidateScenarioConfig(const ScenarioConfig& c) {
  if (c.num_aircraft < 2) {
    return InvalidField("scenario.num_aircraft", c.num_aircraft, "must be at least 2");
  }
  if (c.num_aircraft > 100000) {
    return InvalidField("scenario.num_aircraft", c.num_aircraft, "must be at most 100000");
  }
  if (!Finite(c.sector_size_nm) || c.sector_size_nm <= 0) {
    return InvalidField("scenario.sector_size_nm", c.sector_size_nm, "must be finite and > 0");
  }
  if (!Finite(c.start_margin_nm) || c.start_margin_nm < 0 ||
      2 * c.start_margin_nm >= c.sector_size_nm) {
    return InvalidField("scenario.start_margin_nm", c.start_margin_nm,
                        "must be finite, >= 0 and below half the sector size");
  }
  if (!Finite(c.min_start_separation_nm) || c.min_start_separation_nm < 0) {
    return InvalidField("scenario.min_start_separation_nm", c.min_start_separation_nm,
                        "must be finite and >= 0");
  }
  if (!Finite(c.speed_min_kt) || c.speed_min_kt <= 0) {
    return InvalidField("scenario.speed_min_kt", c.speed_min_kt, "must be finite and > 0");
  }
  if (!Finite(c.speed_max_kt) || c.speed_max_kt < c.speed_min_kt) {
    return InvalidField("scenario.speed_max_kt", c.speed_max_kt,
                        "must be finite and >= speed_min_kt");
  }
  if (c.max_tries_per_aircraft < 1) {
    return InvalidField("scenario.max_tries_per_aircraft", c.max_tries_per_aircraft,
                        "must be at least 1");
  }
  return Status::Ok();
}

Status GenerateScenario(const ScenarioConfig& c, uint64_t seed, Scenario* out) {
  ATCSIM_RETURN_IF_ERROR(ValidateScenarioConfig(c));
  Rng rng(seed);
  Scenario s;
  s.seed = seed;
  s.sector_size_nm = c.sector_size_nm;
  s.aircraft.reserve(c.num_aircraft);
  const double lo = c.start_margin_nm, hi = c.sector_size_nm - c.start_margin_nm;
  const double sep2 = c.min_start_separation_nm * c.min_start_separation_nm;
  for (int i = 0; i < c.num_aircraft; ++i) {
    AircraftStart a;
    bool placed = false;
    for (int attempt = 0; attempt < c.max_tries_per_aircraft && !placed; ++attempt) {
      a.x = rng.Uniform(lo, hi);
      a.y = rng.Uniform(lo, hi);
      placed = true;
      for (const AircraftStart& b : s.aircraft) {
        const double dx = a.x - b.x, dy = a.y - b.y;
        if (dx * dx + dy * dy < sep2) {
          placed = false;
          break;
        }
      }
    }
    if (!placed) {
      return FieldError(StatusCode::kUnavailable, "scenario.num_aircraft", c.num_aircraft,
                        "could not place aircraft " + std::to_string(i) + " at least " +
                            std::to_string(c.min_start_separation_nm) + " NM from the others in " +
                            std::to_string(c.max_tries_per_aircraft) +
                            " tries; enlarge scenario.sector_size_nm, lower "
                            "scenario.min_start_separation_nm or use fewer aircraft");
    }
    PointOnPerimeter(c.sector_size_nm, rng.NextUnit(), &a.exit_x, &a.exit_y);
    a.speed_kt = rng.Uniform(c.speed_min_kt, c.speed_max_kt);
    s.aircraft.push_back(a);
  }
  *out = std::move(s);
  return Status::Ok();
}

uint64_t ScenarioSetSize(ScenarioSet set) {
  switch (set) {
    case ScenarioSet::kTrain:
      return uint64_t{1} << 32;
    case ScenarioSet::kValidation:
      return 20;
    case ScenarioSet::kTest:
      return 1000;
  }
  return 0;
}

Status ParseScenarioSet(const std::string& name, ScenarioSet* out) {
  if (name == "train") {
    *out = ScenarioSet::kTrain;
  } else if (name == "validation") {
    *out = ScenarioSet::kValidation;
  } else if (name == "test") {
    *out = ScenarioSet::kTest;
  } else {
    return InvalidField("scenario_set", name, "must be one of train, validation, test");
  }
  return Status::Ok();
}

Status ScenarioSeed(ScenarioSet set, int num_aircraft, uint64_t index, uint64_t* seed) {
  if (num_aircraft < 2 || num_aircraft > 0xFFFFFF) {
    return InvalidField("num_aircraft", num_aircraft, "must be in [2, 16777215]");
  }
  if (index >= ScenarioSetSize(set)) {
    return InvalidField("scenario_index", index,
                        "must be below the set size " + std::to_string(ScenarioSetSize(set)));
  }
  // 8 bits of set, 24 of aircraft count, 32 of index: distinct triples give distinct words, and
  // Mix64 is a bijection.
  const uint64_t word =
      (uint64_t{static_cast<uint8_t>(set)} << 56) | (uint64_t(num_aircraft) << 32) | index;
  *seed = Mix64(word);
  return Status::Ok();
}

std::string ScenarioToJson(const Scenario& s) {
  nlohmann::json j;
  j["format"] = "atcsim.scenario.v1";
  j["seed"] = s.seed;
  j["sector_size_nm"] = s.sector_size_nm;
  nlohmann::json list = nlohmann::json::array();
  for (const AircraftStart& a : s.aircraft) {
    list.push_back({{"x", a.x},
                    {"y", a.y},
                    {"exit_x", a.exit_x},
                    {"exit_y", a.exit_y},
                    {"speed_kt", a.speed_kt}});
  }
  j["aircraft"] = std::move(list);
  return j.dump(1);
}

Status ScenarioFromJson(const std::string& text, Scenario* out) {
  nlohmann::json j = nlohmann::json::parse(text, nullptr, /*allow_exceptions=*/false);
  if (j.is_discarded() || !j.is_object()) {
    return Status(StatusCode::kInvalidArgument, "scenario json: not a JSON object");
  }
  if (!j.contains("format") || j["format"] != "atcsim.scenario.v1") {
    return Status(StatusCode::kInvalidArgument,
                  "scenario json: field format must be \"atcsim.scenario.v1\"");
  }
  Scenario s;
  if (j.contains("seed")) {
    if (!j["seed"].is_number_unsigned() && !j["seed"].is_number_integer()) {
      return Status(StatusCode::kInvalidArgument, "scenario json: seed must be an integer");
    }
    s.seed = j["seed"].get<uint64_t>();
  }
  if (j.contains("sector_size_nm")) {
    if (!j["sector_size_nm"].is_number()) {
      return Status(StatusCode::kInvalidArgument, "scenario json: sector_size_nm must be a number");
    }
    s.sector_size_nm = j["sector_size_nm"].get<double>();
  }
  if (!j.contains("aircraft") || !j["aircraft"].is_array()) {
    return Status(StatusCode::kInvalidArgument, "scenario json: aircraft must be an array");
  }
  const char* kFields[] = {"x", "y", "exit_x", "exit_y", "speed_kt"};
  for (size_t i = 0; i < j["aircraft"].size(); ++i) {
    const nlohmann::json& e = j["aircraft"][i];
    double v[5];
    for (int f = 0; f < 5; ++f) {
      if (!e.is_object() || !e.contains(kFields[f]) || !e[kFields[f]].is_number()) {
        return Status(StatusCode::kInvalidArgument, "scenario json: aircraft[" + std::to_string(i) +
                                                        "]." + kFields[f] + " must be a number");
      }
      v[f] = e[kFields[f]].get<double>();
    }
    s.aircraft.push_back(AircraftStart{v[0], v[1], v[2], v[3], v[4]});
  }
  *out = std::move(s);
  return Status::Ok();
}

Status ValidateScenario(const Scenario& s, double exit_radius_nm) {
  if (s.aircraft.size() < 2) {
    return InvalidField("scenario.aircraft.size", s.aircraft.size(), "must be at least 2");
  }
  for (size_t i = 0; i < s.aircraft.size(); ++i) {
    const AircraftStart& a = s.aircraft[i];
    const std::string name = "scenario.aircraft[" + std::to_string(i) + "]";
    if (!Finite(a.x) || !Finite(a.y) || !Finite(a.exit_x) || !Finite(a.exit_y)) {
      return Status(StatusCode::kInvalidArgument, name + ": positions must be finite");
    }
    if (!Finite(a.speed_kt) || a.speed_kt <= 0) {
      return InvalidField(name + ".speed_kt", a.speed_kt, "must be finite and > 0");
    }
    const double dx = a.exit_x - a.x, dy = a.exit_y - a.y;
    if (std::sqrt(dx * dx + dy * dy) <= exit_radius_nm) {
      return Status(StatusCode::kInvalidArgument,
                    name + ": starts within the exit radius of its exit point");
    }
  }
  return Status::Ok();
}

}  // namespace atcsim
