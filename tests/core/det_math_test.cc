#include "server/core/det_math.h"

#include <catch2/catch.hpp>
#include <cmath>
#include <cstring>

#include "server/core/rng.h"

namespace atcsim {
namespace {

TEST_CASE("SinCosDeg matches libm within a few ULP over many angles") {
  Rng rng(42);
  double worst = 0;
  for (int k = 0; k < 200000; ++k) {
    const double deg = rng.Uniform(-1000.0, 1000.0);
    double s, c;
    detmath::SinCosDeg(deg, &s, &c);
    const double r = deg * M_PI / 180.0;
    worst = std::max(worst, std::fabs(s - std::sin(r)));
    worst = std::max(worst, std::fabs(c - std::cos(r)));
  }
  // libm's own argument rad = deg*pi/180 carries ~1e-16 relative error at |r| ~ 17.
  CHECK(worst < 4e-15);
}

TEST_CASE("SinCosDeg is exact at the cardinal angles") {
  double s, c;
  detmath::SinCosDeg(0, &s, &c);
  CHECK(s == 0.0);
  CHECK(c == 1.0);
  detmath::SinCosDeg(90, &s, &c);
  CHECK(s == 1.0);
  CHECK(c == 0.0);
  detmath::SinCosDeg(-90, &s, &c);
  CHECK(s == -1.0);
  detmath::SinCosDeg(180, &s, &c);
  CHECK(c == -1.0);
  detmath::SinCosDeg(360, &s, &c);
  CHECK(c == 1.0);
}

TEST_CASE("Atan2 matches libm over all quadrants") {
  Rng rng(7);
  double worst = 0;
  for (int k = 0; k < 200000; ++k) {
    const double y = rng.Uniform(-100, 100), x = rng.Uniform(-100, 100);
    worst = std::max(worst, std::fabs(detmath::Atan2(y, x) - std::atan2(y, x)));
  }
  CHECK(worst < 1e-15);
  CHECK(detmath::Atan2(0, 0) == 0.0);
  CHECK(detmath::Atan2(0, -1) == Approx(M_PI));
  CHECK(detmath::Atan2(1, 0) == Approx(M_PI / 2));
  CHECK(detmath::Atan2(-1, 0) == Approx(-M_PI / 2));
}

// The branchy fdlibm Atan2 the branch-free one replaced: AbsAtan2 and Atan2 must match it bit for
// bit, or every drift feature and reward would change.
double BranchyAtan2(double y, double x) {
  const double ay = std::fabs(y), ax = std::fabs(x);
  if (ax == 0.0 && ay == 0.0) return 0.0;
  double r;
  if (ay <= ax) {
    r = detmath::AtanNonNegative(ay / ax);
  } else {
    r = detmath::kPi / 2 - detmath::AtanNonNegative(ax / ay);
  }
  if (x < 0) r = detmath::kPi - r;
  return y < 0 ? -r : r;
}

bool SameBits(double a, double b) { return std::memcmp(&a, &b, sizeof a) == 0; }

TEST_CASE("AtanUnit equals AtanNonNegative bit for bit from 0 to 1") {
  Rng rng(7);
  int mismatches = 0;
  for (int k = 0; k < 200000; ++k) {
    const double x = rng.Uniform(0.0, 1.0);
    mismatches += !SameBits(detmath::AtanUnit(x), detmath::AtanNonNegative(x));
  }
  for (double x : {0.0, 1e-300, 0.4375, std::nextafter(0.4375, 0.0), 0.6875,
                   std::nextafter(0.6875, 0.0), 1.0, std::nextafter(1.0, 0.0)}) {
    INFO("x = " << x);
    CHECK(SameBits(detmath::AtanUnit(x), detmath::AtanNonNegative(x)));
  }
  CHECK(mismatches == 0);
}

TEST_CASE("Branch-free Atan2 equals the branchy fdlibm form bit for bit") {
  Rng rng(8);
  int mismatches = 0;
  for (int k = 0; k < 200000; ++k) {
    const double y = rng.Uniform(-2.0, 2.0), x = rng.Uniform(-2.0, 2.0);
    mismatches += !SameBits(detmath::Atan2(y, x), BranchyAtan2(y, x));
    mismatches += !SameBits(detmath::AbsAtan2(y, x), std::fabs(BranchyAtan2(y, x)));
  }
  for (double y : {0.0, -0.0, 1.0, -1.0}) {
    for (double x : {0.0, -0.0, 1.0, -1.0, 1e-300}) {
      INFO("y = " << y << ", x = " << x);
      CHECK(SameBits(detmath::Atan2(y, x), BranchyAtan2(y, x)));
    }
  }
  CHECK(mismatches == 0);
}

TEST_CASE("BearingDeg is clockwise from north") {
  CHECK(detmath::BearingDeg(0, 1) == Approx(0.0));
  CHECK(detmath::BearingDeg(1, 0) == Approx(90.0));
  CHECK(detmath::BearingDeg(0, -1) == Approx(180.0));
  CHECK(detmath::BearingDeg(-1, 0) == Approx(270.0));
  CHECK(detmath::BearingDeg(1, 1) == Approx(45.0));
}

TEST_CASE("WrapDeg180 maps above -180 and up to 180") {
  CHECK(detmath::WrapDeg180(180) == 180.0);
  CHECK(detmath::WrapDeg180(-180) == 180.0);
  CHECK(detmath::WrapDeg180(190) == Approx(-170.0));
  CHECK(detmath::WrapDeg180(-190) == Approx(170.0));
  CHECK(detmath::WrapDeg180(725) == Approx(5.0));
}

}  // namespace
}  // namespace atcsim
