#include "server/tools/flags.h"

#include <catch2/catch.hpp>
#include <string>
#include <vector>

namespace atcsim {
namespace {

// Parses `args` (without the program name) into `flags`; returns Parse's result.
bool ParseArgs(Flags* flags, std::vector<std::string> args, std::string* error) {
  args.insert(args.begin(), "prog");
  std::vector<char*> argv;
  for (std::string& a : args) argv.push_back(a.data());
  return flags->Parse(static_cast<int>(argv.size()), argv.data(), error);
}

Flags ExampleFlags() {
  Flags flags("prog: an example.\nUsage: prog [--threads 1]");
  flags.Define("threads", "1", "worker threads");
  flags.Define("bind", "tcp://127.0.0.1:5555", "where to listen");
  flags.Define("sizes", "1,16", "batch sizes");
  flags.Define("seconds", "0.3", "cell length");
  return flags;
}

TEST_CASE("Flags keep their defaults until given") {
  Flags flags = ExampleFlags();
  std::string error;
  REQUIRE(ParseArgs(&flags, {}, &error));
  CHECK(flags.Get("bind") == "tcp://127.0.0.1:5555");
  long long threads = 0;
  REQUIRE(flags.GetInt("threads", &threads).ok());
  CHECK(threads == 1);
  CHECK_FALSE(flags.help_requested());
}

TEST_CASE("Flags take a value after a space or an equals sign") {
  Flags flags = ExampleFlags();
  std::string error;
  REQUIRE(ParseArgs(&flags, {"--threads", "4", "--bind=tcp://*:0", "--seconds=0.05"}, &error));
  long long threads = 0;
  double seconds = 0;
  REQUIRE(flags.GetInt("threads", &threads).ok());
  REQUIRE(flags.GetDouble("seconds", &seconds).ok());
  CHECK(threads == 4);
  CHECK(seconds == 0.05);
  CHECK(flags.Get("bind") == "tcp://*:0");
  SECTION("the last of a repeated flag wins") {
    REQUIRE(ParseArgs(&flags, {"--threads", "2", "--threads", "3"}, &error));
    REQUIRE(flags.GetInt("threads", &threads).ok());
    CHECK(threads == 3);
  }
}

TEST_CASE("Flags refuse what they cannot read, by name") {
  Flags flags = ExampleFlags();
  std::string error;
  SECTION("an unknown flag") {
    CHECK_FALSE(ParseArgs(&flags, {"--thread", "4"}, &error));
    CHECK(error == "unknown flag --thread (see --help)");
  }
  SECTION("a flag with no value at the end") {
    CHECK_FALSE(ParseArgs(&flags, {"--threads", "2", "--seconds"}, &error));
    CHECK(error == "flag --seconds needs a value");
  }
  SECTION("a bare argument") {
    CHECK_FALSE(ParseArgs(&flags, {"4"}, &error));
    CHECK(error == "unexpected argument '4' (flags start with --)");
  }
}

TEST_CASE("Flags' typed getters name the flag and the text they could not read") {
  Flags flags = ExampleFlags();
  std::string error;
  long long n = 0;
  double x = 0;
  std::vector<long long> list;
  SECTION("an integer") {
    REQUIRE(ParseArgs(&flags, {"--threads", "2x"}, &error));
    const Status s = flags.GetInt("threads", &n);
    CHECK(s.code() == StatusCode::kInvalidArgument);
    CHECK(s.message() == "--threads=2x: must be an integer");
    CHECK(s.field() == "--threads");
  }
  SECTION("an integer out of range") {
    REQUIRE(ParseArgs(&flags, {"--threads", "99999999999999999999"}, &error));
    CHECK_FALSE(flags.GetInt("threads", &n).ok());
  }
  SECTION("an empty number") {
    REQUIRE(ParseArgs(&flags, {"--seconds="}, &error));
    CHECK(flags.GetDouble("seconds", &x).message() == "--seconds=: must be a number");
  }
  SECTION("a list") {
    REQUIRE(ParseArgs(&flags, {"--sizes", "1,,16"}, &error));
    CHECK(flags.GetIntList("sizes", &list).message() ==
          "--sizes=1,,16: must be comma-separated integers");
    REQUIRE(ParseArgs(&flags, {"--sizes", "1,16,64"}, &error));
    REQUIRE(flags.GetIntList("sizes", &list).ok());
    CHECK(list == std::vector<long long>{1, 16, 64});
  }
}

TEST_CASE("--help is a request, not a flag, and the help lists every flag's default in order") {
  Flags flags = ExampleFlags();
  std::string error;
  REQUIRE(ParseArgs(&flags, {"--threads", "2", "-h"}, &error));
  CHECK(flags.help_requested());
  const std::string help = flags.Help();
  CHECK(help.rfind("prog: an example.\nUsage: prog [--threads 1]\n\nFlags:\n", 0) == 0);
  // The declared default, not the value parsed before the -h.
  CHECK(help.find("--threads (default: 1)") < help.find("--bind (default: tcp://127.0.0.1:5555)"));
  CHECK(help.find("--bind") < help.find("--sizes"));
  CHECK(help.find("worker threads") != std::string::npos);
}

TEST_CASE("ParseForMain says whether a tool's main goes on, and with what it exits if not") {
  std::vector<std::string> help = {"prog", "--help"}, bad = {"prog", "--nope"},
                           good = {"prog", "--threads", "2"};
  const auto parse = [](std::vector<std::string>& args) {
    Flags flags = ExampleFlags();
    std::vector<char*> argv;
    for (std::string& a : args) argv.push_back(a.data());
    return flags.ParseForMain("prog", static_cast<int>(argv.size()), argv.data());
  };
  CHECK(parse(help) == 0);
  CHECK(parse(bad) == 2);
  CHECK_FALSE(parse(good).has_value());
}

TEST_CASE("A switch is true when given bare, or as =true or =false") {
  for (const auto& [args, value] : std::vector<std::pair<std::vector<std::string>, bool>>{
           {{}, false},
           {{"--insecure", "--threads", "2"}, true},
           {{"--insecure=false"}, false},
           {{"--insecure=true"}, true}}) {
    Flags flags = ExampleFlags();
    flags.DefineSwitch("insecure", "serve anyone");
    std::string error;
    REQUIRE(ParseArgs(&flags, args, &error));
    CHECK(flags.GetSwitch("insecure") == value);
  }
  Flags flags = ExampleFlags();
  flags.DefineSwitch("insecure", "serve anyone");
  std::string error;
  CHECK_FALSE(ParseArgs(&flags, {"--insecure=yes"}, &error));
  CHECK(error == "switch --insecure takes no value, or =true or =false, not 'yes'");
}

}  // namespace
}  // namespace atcsim
