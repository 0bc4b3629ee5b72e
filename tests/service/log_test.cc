#include "server/service/log.h"

#include <google/protobuf/stubs/logging.h>

#include <catch2/catch.hpp>
#include <string>
#include <vector>

#include "atcsim/v2/atcsim.pb.h"

namespace atcsim {
namespace {

// A log whose lines land in `lines`.
struct CapturedLog {
  std::vector<std::string> lines;
  RateLimitedLog log;
  CapturedLog(double lines_per_s, double burst)
      : log(lines_per_s, burst, [this](const std::string& line) { lines.push_back(line); }) {}
};

// The count N of an "N log line(s) suppressed" summary, or -1 for any other line.
long long SuppressedCount(const std::string& line) {
  const std::string prefix = "atcsim-server: ";
  if (line.rfind(prefix, 0) != 0 || line.find("log line(s) suppressed") == std::string::npos) {
    return -1;
  }
  return std::stoll(line.substr(prefix.size()));
}

TEST_CASE("A burst passes, the rest is counted and summarised once the budget refills") {
  CapturedLog c(/*lines_per_s=*/2.0, /*burst=*/3.0);
  for (int k = 0; k < 10; ++k) c.log.Write("line " + std::to_string(k), 100.0);
  REQUIRE(c.lines == std::vector<std::string>{"line 0", "line 1", "line 2"});
  CHECK(c.log.written() == 3);
  CHECK(c.log.suppressed() == 7);

  SECTION("Flush writes the summary when a token is back, and only once") {
    c.log.Flush(100.2);  // 0.4 tokens: not yet
    CHECK(c.lines.size() == 3);
    c.log.Flush(100.5);
    REQUIRE(c.lines.size() == 4);
    CHECK(SuppressedCount(c.lines[3]) == 7);
    c.log.Flush(200.0);
    CHECK(c.lines.size() == 4);
  }
  SECTION("The next line written comes after the summary, which takes a token too") {
    c.log.Write("after", 101.0);  // two tokens back: one for each
    REQUIRE(c.lines.size() == 5);
    CHECK(SuppressedCount(c.lines[3]) == 7);
    CHECK(c.lines[4] == "after");
  }
  SECTION("The bucket refills at the rate and holds at most the burst") {
    c.log.Flush(1000.0);  // the summary takes one of the three tokens
    for (int k = 0; k < 5; ++k) c.log.Write("late", 1000.0);
    CHECK(c.log.written() == 3 + 2);
    CHECK(c.log.suppressed() == 7 + 3);
  }
  SECTION("A clock that steps back refills nothing") {
    for (int k = 0; k < 5; ++k) c.log.Write("back", 50.0);
    CHECK(c.log.written() == 3);
  }
}

TEST_CASE("Written lines plus the summaries' counts account for every line") {
  CapturedLog c(/*lines_per_s=*/10.0, /*burst=*/5.0);
  const int kLines = 10000;
  for (int k = 0; k < kLines; ++k) {
    const double now = k * 1e-3;  // 1000 lines/s against a cap of 10
    c.log.Write("x", now);
    c.log.Flush(now);
  }
  c.log.Flush(10.0 + 1.0);
  long long plain = 0, summarised = 0;
  for (const std::string& line : c.lines) {
    const long long n = SuppressedCount(line);
    if (n < 0) {
      ++plain;
    } else {
      summarised += n;
    }
  }
  CHECK(plain == c.log.written());
  CHECK(plain + summarised == kLines);
  // 5 at once and 10 per second over the 11 s, summaries included.
  CHECK(c.lines.size() <= 5 + 10 * 11 + 1);
  CHECK(c.lines.size() >= 10 * 10 - 2);
}

TEST_CASE("Unlimited lines and flushes ignore the budget but keep the order") {
  CapturedLog c(/*lines_per_s=*/1.0, /*burst=*/1.0);
  c.log.Write("first", 0.0);
  c.log.Write("dropped", 0.0);
  c.log.WriteUnlimited("stopping");
  REQUIRE(c.lines.size() == 3);
  CHECK(SuppressedCount(c.lines[1]) == 1);
  CHECK(c.lines[2] == "stopping");
  c.log.Write("dropped again", 0.0);
  c.log.FlushUnlimited();
  REQUIRE(c.lines.size() == 4);
  CHECK(SuppressedCount(c.lines[3]) == 1);
  c.log.FlushUnlimited();  // nothing pending
  CHECK(c.lines.size() == 4);
}

TEST_CASE("A rate of zero writes every line") {
  CapturedLog c(/*lines_per_s=*/0.0, /*burst=*/1.0);
  for (int k = 0; k < 1000; ++k) c.log.Write("y", 0.0);
  CHECK(c.lines.size() == 1000);
  CHECK(c.log.suppressed() == 0);
}

TEST_CASE("protobuf's own log lines go through the server's log and its budget") {
  std::vector<std::string> lines;
  ServerLog().SetSink([&lines](const std::string& line) { lines.push_back(line); });
  ServerLog().SetLimits(/*lines_per_s=*/1.0, /*burst=*/2.0);
  RouteProtobufLogsToServerLog();
  // A HelloRequest whose client_name (field 1) is not UTF-8: protobuf logs one error per parse.
  const std::string bad = std::string("\x0a\x02\xff\xfe", 4);
  for (int k = 0; k < 20; ++k) {
    v2::HelloRequest hello;
    CHECK_FALSE(hello.ParseFromString(bad));
  }
  ServerLog().SetSink(nullptr);
  ServerLog().SetLimits(10.0, 50.0);
  google::protobuf::SetLogHandler(nullptr);
  REQUIRE(lines.size() == 2);  // the 20 parses took well under the second a third one needs
  CHECK(lines[0].rfind("atcsim-server: protobuf error (", 0) == 0);
  CHECK(lines[0].find("invalid UTF-8") != std::string::npos);
  CHECK(lines[0].back() != ' ');
}

}  // namespace
}  // namespace atcsim
