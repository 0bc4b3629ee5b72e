// Fuzzes the snapshot reader behind set_state. The input is a flag byte, then a snapshot; unless
// the flag's low bit is set, its last 8 bytes are replaced by the right checksum, so that the
// fuzzer reaches the values behind it. The snapshot goes into env 0 of a pool of the config the
// seeds were taken from (tests/fuzz/make_seeds.py). A refused snapshot must leave the env's own
// as it was; an accepted one must come back from get_state byte for byte, and the env must then
// step and autoreset with finite rewards.
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "server/pool/pool.h"
#include "tests/fuzz/fuzz_util.h"

namespace {

// The seeds' config: SA, M = 4, N = 2, a pilot delay and a turn rate, so that every part of the
// state is in use.
atcsim::EnvConfig SeedConfig() {
  atcsim::EnvConfig config;
  FUZZ_CHECK(atcsim::MakeEnvConfig("SA", &config).ok());
  config.scenario.num_aircraft = 4;
  config.num_neighbours = 2;
  config.pilot_delay_steps = 1;
  config.sim.turn_rate_deg_s = 3;
  return config;
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  QuietLogs();
  static atcsim::ThreadPool threads(1);
  static std::unique_ptr<atcsim::Pool> pool = [] {
    std::unique_ptr<atcsim::Pool> made;
    FUZZ_CHECK(atcsim::Pool::Create(SeedConfig(), 1, {}, 3, true, &made).ok());
    return made;
  }();
  // Every input starts from the same env: one reset and stepped a little.
  static const std::vector<std::string> start = [] {
    atcsim::BatchResult out;
    FUZZ_CHECK(pool->Reset({}, atcsim::ResetSpec{}, &threads, &out).ok());
    std::vector<float> turns(4 * 2, 0.5f);
    for (int k = 0; k < 3; ++k) {
      FUZZ_CHECK(pool->Step({}, turns.data(), turns.size(), &threads, &out).ok());
    }
    std::vector<std::string> states;
    FUZZ_CHECK(pool->GetState({}, &states).ok());
    return states;
  }();
  atcsim::BatchResult out;
  FUZZ_CHECK(pool->SetState({}, {start[0]}, &threads, &out).ok());
  if (size == 0) return 0;

  std::string snapshot(reinterpret_cast<const char*>(data) + 1, size - 1);
  if ((data[0] & 1) == 0 && snapshot.size() >= 8) {
    const uint64_t checksum =
        atcsim::SnapshotChecksum(std::string_view(snapshot).substr(0, snapshot.size() - 8));
    snapshot.replace(snapshot.size() - 8, 8, reinterpret_cast<const char*>(&checksum), 8);
  }
  const atcsim::Status status = pool->SetState({}, {snapshot}, &threads, &out);
  std::vector<std::string> now;
  FUZZ_CHECK(pool->GetState({}, &now).ok());
  if (!status.ok()) {
    FUZZ_CHECK(status.code() == atcsim::StatusCode::kInvalidArgument);
    FUZZ_CHECK(status.field() == "states[0]");
    FUZZ_CHECK(now == start);
    return 0;
  }
  FUZZ_CHECK(now[0] == snapshot);
  if (!pool->env(0).started()) {
    FUZZ_CHECK(pool->Reset({}, atcsim::ResetSpec{}, &threads, &out).ok());
  }
  std::vector<float> actions(4 * 2);
  for (int step = 0; step < 24; ++step) {
    for (size_t k = 0; k < actions.size(); ++k) {
      actions[k] = static_cast<float>(((step * 7 + k * 3) % 9) / 4.0 - 1.0);
    }
    FUZZ_CHECK(pool->Step({}, actions.data(), actions.size(), &threads, &out).ok());
    for (float r : out.reward) FUZZ_CHECK(std::isfinite(r));
  }
  return 0;
}
