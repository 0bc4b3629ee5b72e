// Fuzzes the scenario JSON loader (atcsim-baseline --replay FILE). A scenario it accepts must
// come back unchanged through ScenarioToJson, and one an env accepts must run: an SA env of its
// aircraft count resets to it and steps without error.
#include <cstddef>
#include <cstdint>
#include <cstring>
#include <memory>
#include <string>
#include <vector>

#include "server/core/scenario.h"
#include "server/env/env.h"
#include "server/env/env_config.h"
#include "server/tools/run_episode.h"
#include "tests/fuzz/fuzz_util.h"

namespace {

bool SameBits(double a, double b) { return std::memcmp(&a, &b, sizeof a) == 0; }

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  atcsim::Scenario scenario;
  if (!atcsim::ScenarioFromJson(std::string(reinterpret_cast<const char*>(data), size), &scenario)
           .ok()) {
    return 0;
  }
  atcsim::EnvConfig config;
  FUZZ_CHECK(atcsim::MakeEnvConfig("SA", &config).ok());
  if (!atcsim::ValidateScenario(scenario, config.sim.exit_radius_nm).ok()) return 0;

  atcsim::Scenario again;
  FUZZ_CHECK(atcsim::ScenarioFromJson(atcsim::ScenarioToJson(scenario), &again).ok());
  FUZZ_CHECK(again.seed == scenario.seed &&
             SameBits(again.sector_size_nm, scenario.sector_size_nm));
  FUZZ_CHECK(again.aircraft.size() == scenario.aircraft.size());
  for (size_t i = 0; i < scenario.aircraft.size(); ++i) {
    const atcsim::AircraftStart &a = scenario.aircraft[i], &b = again.aircraft[i];
    FUZZ_CHECK(SameBits(a.x, b.x) && SameBits(a.y, b.y) && SameBits(a.exit_x, b.exit_x) &&
               SameBits(a.exit_y, b.exit_y) && SameBits(a.speed_kt, b.speed_kt));
  }

  if (scenario.aircraft.size() > 40) return 0;  // many aircraft are the benchmarks' business
  config.scenario.num_aircraft = static_cast<int>(scenario.aircraft.size());
  std::unique_ptr<atcsim::Env> env;
  if (!atcsim::Env::Create(config, &env).ok()) return 0;
  atcsim::OwnedBuffers buffers(env->spec());
  if (!env->ResetToScenario(scenario, buffers.view()).ok()) return 0;
  const std::vector<float> no_action = atcsim::NoActionJoint(env->spec());
  for (int step = 0; step < 20 && !env->episode_over(); ++step) {
    FUZZ_CHECK(env->Step(no_action.data(), buffers.view()).ok());
  }
  return 0;
}
