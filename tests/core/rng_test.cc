#include "server/core/rng.h"

#include <catch2/catch.hpp>
#include <set>

namespace atcsim {
namespace {

TEST_CASE("SplitMix64 reproduces the reference sequence for seed 0") {
  // Reference outputs of Vigna's splitmix64.c seeded with 0.
  Rng rng(0);
  CHECK(rng.NextU64() == 0xE220A8397B1DCDAFULL);
  CHECK(rng.NextU64() == 0x6E789E6AA1B965F4ULL);
  CHECK(rng.NextU64() == 0x06C45D188009454FULL);
}

TEST_CASE("NextUnit stays from 0 up to 1 and Uniform from lo up to hi") {
  Rng rng(123);
  double lo = 1, hi = 0, sum = 0;
  const int n = 100000;
  for (int k = 0; k < n; ++k) {
    const double u = rng.NextUnit();
    lo = std::min(lo, u);
    hi = std::max(hi, u);
    sum += u;
    const double v = rng.Uniform(400, 500);
    REQUIRE(v >= 400);
    REQUIRE(v < 500);
  }
  CHECK(lo >= 0.0);
  CHECK(hi < 1.0);
  CHECK(sum / n == Approx(0.5).epsilon(0.01));
}

TEST_CASE("Mix64 has no collisions on consecutive words") {
  std::set<uint64_t> seen;
  for (uint64_t k = 0; k < 100000; ++k) seen.insert(Mix64(k));
  CHECK(seen.size() == 100000);
}

}  // namespace
}  // namespace atcsim
