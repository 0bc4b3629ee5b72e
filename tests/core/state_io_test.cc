#include "server/core/state_io.h"

#include <catch2/catch.hpp>
#include <cmath>
#include <cstdint>
#include <string>
#include <vector>

namespace atcsim {
namespace {

TEST_CASE("What a StateWriter writes a StateReader reads back, bit for bit") {
  StateWriter w;
  w.Put<uint8_t>(7);
  w.Put(-0.0);
  w.Put<int64_t>(-5);
  w.PutVector(std::vector<int32_t>{1, -2, 3});
  w.PutString("SA");
  StateReader r(w.bytes());
  CHECK(r.Get<uint8_t>() == 7);
  const double zero = r.Get<double>();
  CHECK((zero == 0.0 && std::signbit(zero)));
  CHECK(r.Get<int64_t>() == -5);
  std::vector<int32_t> v;
  CHECK(r.GetVector(3, &v));
  CHECK(v == std::vector<int32_t>{1, -2, 3});
  std::string text;
  CHECK(r.GetString(2, &text));
  CHECK(text == "SA");
  CHECK(r.ok());
  CHECK(r.remaining() == 0);
}

TEST_CASE("A StateReader stops at the end and at lengths it was not told to expect") {
  StateWriter w;
  w.PutVector(std::vector<double>{1, 2, 3});
  SECTION("a read past the end gives zeros and marks the stream bad") {
    StateReader r(std::string_view(w.bytes()).substr(0, 12));
    std::vector<double> v;
    CHECK_FALSE(r.GetVector(3, &v));
    CHECK_FALSE(r.ok());
    CHECK(r.Get<uint32_t>() == 0);
  }
  SECTION("a vector longer than allowed, or an array of another length, is refused") {
    std::vector<double> v;
    StateReader too_long(w.bytes());
    CHECK_FALSE(too_long.GetVector(2, &v));
    double a[4];
    StateReader other_length(w.bytes());
    CHECK_FALSE(other_length.GetArray(4, a));
    CHECK_FALSE(other_length.ok());
  }
  SECTION("a length larger than the bytes cannot make the reader allocate it") {
    StateWriter huge;
    huge.Put<uint64_t>(uint64_t{1} << 60);
    StateReader r(huge.bytes());
    std::vector<double> v;
    CHECK_FALSE(r.GetVector(SIZE_MAX / 8, &v));
    CHECK(v.empty());
  }
}

}  // namespace
}  // namespace atcsim
