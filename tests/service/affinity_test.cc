#include "server/service/affinity.h"

#include <sched.h>

#include <catch2/catch.hpp>
#include <string>
#include <thread>
#include <vector>

namespace atcsim {
namespace {

std::vector<int> Parsed(const std::string& text) {
  std::vector<int> cpus;
  const Status s = ParseCpuList(text, &cpus);
  INFO(s.message());
  REQUIRE(s.ok());
  return cpus;
}

std::string ParseError(const std::string& text) {
  std::vector<int> cpus{7};
  const Status s = ParseCpuList(text, &cpus);
  REQUIRE_FALSE(s.ok());
  CHECK(s.code() == StatusCode::kInvalidArgument);
  return s.message();
}

TEST_CASE("CPU lists read the way taskset writes them") {
  CHECK(Parsed("").empty());
  CHECK(Parsed("0") == std::vector<int>{0});
  CHECK(Parsed("0,2") == std::vector<int>{0, 2});
  CHECK(Parsed("1-3,6,8-9") == std::vector<int>{1, 2, 3, 6, 8, 9});
  CHECK(Parsed("4-4") == std::vector<int>{4});
}

TEST_CASE("A malformed CPU list is an error quoting the list and the bad item") {
  CHECK_THAT(ParseError("a"), Catch::Contains("\"a\" is not a CPU number"));
  CHECK_THAT(ParseError("0,"), Catch::Contains("CPU list \"0,\""));
  CHECK_THAT(ParseError("0,,1"), Catch::Contains("\"\" is not a CPU number"));
  CHECK_THAT(ParseError("-1"), Catch::Contains("\"-1\""));
  CHECK_THAT(ParseError("1-"), Catch::Contains("\"1-\""));
  CHECK_THAT(ParseError("1-2-3"), Catch::Contains("\"1-2-3\""));
  CHECK_THAT(ParseError(" 1"), Catch::Contains("\" 1\""));
  CHECK_THAT(ParseError("3-1"), Catch::Contains("runs backwards"));
  CHECK_THAT(ParseError("2,1"), Catch::Contains("ascending"));
  CHECK_THAT(ParseError("0-2,2"), Catch::Contains("ascending"));
  CHECK_THAT(ParseError(std::to_string(CPU_SETSIZE)), Catch::Contains("below"));
  CHECK_THAT(ParseError("99999999999"), Catch::Contains("not a CPU number"));
}

TEST_CASE("FormatCpuList writes runs as ranges and reads back") {
  CHECK(FormatCpuList({}).empty());
  CHECK(FormatCpuList({3}) == "3");
  CHECK(FormatCpuList({0, 1, 2, 5, 7, 8}) == "0-2,5,7-8");
  CHECK(Parsed(FormatCpuList({0, 1, 2, 5, 7, 8})) == std::vector<int>{0, 1, 2, 5, 7, 8});
}

TEST_CASE("ValidateCpus accepts the allowed CPUs and names the first foreign one") {
  const std::vector<int> allowed = AllowedCpus();
  CHECK(ValidateCpus({}).ok());
  CHECK(ValidateCpus(allowed).ok());
  const int foreign = CPU_SETSIZE - 1;
  REQUIRE(allowed.back() < foreign);
  const Status s = ValidateCpus({allowed.front(), foreign, foreign - 1});
  CHECK(s.code() == StatusCode::kInvalidArgument);
  CHECK(s.message() == "CPU " + std::to_string(foreign) + " is not one this process may run on (" +
                           FormatCpuList(allowed) + ")");
}

// Runs `body` on a thread of its own, so the test process keeps its mask; Catch's checks stay
// on the test's thread.
template <typename Body>
void OnOwnThread(Body body) {
  std::thread(body).join();
}

TEST_CASE("Pinning restricts this thread and the threads it starts, and refuses foreign CPUs") {
  const std::vector<int> before = AllowedCpus();
  REQUIRE_FALSE(before.empty());
  Status status;
  std::vector<int> after, child;

  SECTION("one allowed CPU: the thread and its children keep to it") {
    const std::vector<int> one{before.back()};
    OnOwnThread([&] {
      status = PinThisThreadAndItsChildren(one);
      after = AllowedCpus();
      std::thread([&] { child = AllowedCpus(); }).join();
    });
    REQUIRE(status.ok());
    CHECK(after == one);
    CHECK(child == one);
  }
  SECTION("an empty list changes nothing") {
    OnOwnThread([&] {
      status = PinThisThreadAndItsChildren({});
      after = AllowedCpus();
    });
    REQUIRE(status.ok());
    CHECK(after == before);
  }
  SECTION("a CPU outside the allowed set is named and nothing changes") {
    const int foreign = CPU_SETSIZE - 1;
    REQUIRE(before.back() < foreign);
    OnOwnThread([&] {
      status = PinThisThreadAndItsChildren({before.front(), foreign});
      after = AllowedCpus();
    });
    CHECK(status.code() == StatusCode::kInvalidArgument);
    CHECK_THAT(status.message(), Catch::Contains("CPU " + std::to_string(foreign)));
    CHECK_THAT(status.message(), Catch::Contains(FormatCpuList(before)));
    CHECK(after == before);
  }
  CHECK(AllowedCpus() == before);
}

}  // namespace
}  // namespace atcsim
