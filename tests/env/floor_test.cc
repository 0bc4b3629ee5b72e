#include "server/env/floor.h"

#include <catch2/catch.hpp>

#include "tests/env/env_test_util.h"

namespace atcsim {
namespace {

using testing::Crafted;

EnvConfig Sa() {
  EnvConfig c;
  REQUIRE(MakeEnvConfig("SA", &c).ok());
  return c;
}

FloorCounts Count(const Scenario& s) {
  FloorCounts f;
  REQUIRE(CountUnavoidablePairs(Sa(), s, &f).ok());
  return f;
}

TEST_CASE("A head-on pair far apart conflicts and can be separated") {
  const FloorCounts f = Count(Crafted({{50, 100, 200, 100, 450}, {150, 100, 0, 100, 450}}));
  CHECK(f.conflicting_pairs == 1);
  CHECK(f.conflicting_intrusions > 0);
  CHECK(f.unresolved_pairs == 0);
  CHECK(f.unresolved_intrusions == 0);
}

TEST_CASE("A pair that never meets does not conflict") {
  const FloorCounts f = Count(Crafted({{50, 20, 50, 200, 450}, {90, 20, 90, 200, 450}}));
  CHECK(f.conflicting_pairs == 0);
  CHECK(f.unresolved_pairs == 0);
}

TEST_CASE("A pair inside the separation at the start cannot be separated") {
  const FloorCounts f = Count(Crafted({{50, 100, 50, 200, 450}, {53, 100, 53, 200, 450}}));
  CHECK(f.conflicting_pairs == 1);
  CHECK(f.unresolved_pairs == 1);
  CHECK(f.unresolved_intrusions == f.conflicting_intrusions);
}

TEST_CASE("A head-on pair closing faster than the turns open cannot be separated") {
  // 6.5 NM apart at 500 kt each: 1.39 NM closer after one 5 s step, whatever is turned.
  const FloorCounts f = Count(Crafted({{50, 100, 200, 100, 500}, {56.5, 100, 0, 100, 500}}));
  CHECK(f.conflicting_pairs == 1);
  CHECK(f.unresolved_pairs == 1);
  // 20 NM apart the same pair has time to turn away.
  CHECK(Count(Crafted({{50, 100, 200, 100, 500}, {70, 100, 0, 100, 500}})).unresolved_pairs == 0);
}

TEST_CASE("Only the conflicting pair of three is counted") {
  const FloorCounts f =
      Count(Crafted({{50, 100, 200, 100, 450}, {150, 100, 0, 100, 450}, {10, 10, 10, 200, 450}}));
  CHECK(f.conflicting_pairs == 1);
  CHECK(f.unresolved_pairs == 0);
}

}  // namespace
}  // namespace atcsim
