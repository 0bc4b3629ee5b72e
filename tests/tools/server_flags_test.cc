#include "server/tools/server_flags.h"

#include <catch2/catch.hpp>
#include <string>
#include <vector>

namespace atcsim {
namespace {

// Parses `args` (without the program name) with the server's flags and reads them.
Status Read(std::vector<std::string> args, ServerSettings* settings) {
  Flags flags("atcsim-server");
  DefineServerFlags(&flags);
  args.insert(args.begin(), "atcsim-server");
  std::vector<char*> argv;
  for (std::string& a : args) argv.push_back(a.data());
  std::string error;
  if (!flags.Parse(static_cast<int>(argv.size()), argv.data(), &error)) {
    return Status(StatusCode::kInvalidArgument, error);
  }
  return ReadServerFlags(flags, settings);
}

TEST_CASE("The server's defaults are a loopback server with the service's caps") {
  ServerSettings settings;
  REQUIRE(Read({}, &settings).ok());
  CHECK(settings.bind == "tcp://127.0.0.1:5555");
  CHECK(settings.options.threads == 1);
  CHECK(settings.options.max_envs_per_pool == ServiceOptions().max_envs_per_pool);
  CHECK(settings.options.max_request_bytes == ServiceOptions().max_request_bytes);
  CHECK(settings.options.idle_timeout_s == ServiceOptions().idle_timeout_s);
  CHECK(settings.curve_secret.empty());
  CHECK(settings.cpus.empty());
  CHECK(settings.parent_pid == 0);
}

TEST_CASE("The server's flags reach its settings") {
  ServerSettings settings;
  REQUIRE(Read({"--threads", "3", "--max-aircraft=50", "--idle-timeout-s", "2.5", "--cpus", "0",
                "--parent-pid", "77", "--log-burst", "5"},
               &settings)
              .ok());
  CHECK(settings.options.threads == 3);
  CHECK(settings.options.max_aircraft == 50);
  CHECK(settings.options.idle_timeout_s == 2.5);
  CHECK(settings.cpus == std::vector<int>{0});
  CHECK(settings.parent_pid == 77);
  CHECK(settings.log_burst == 5);
}

TEST_CASE("A bad server flag is named with its value and what it must be") {
  ServerSettings settings;
  const std::vector<std::pair<std::vector<std::string>, std::string>> cases = {
      {{"--threads", "0"}, "--threads=0: must be in [1, 1024]"},
      {{"--max-aircraft", "1"}, "--max-aircraft=1: must be in [2, 4294967295]"},
      {{"--max-request-bytes", "10"}, "--max-request-bytes=10: must be >= 1024"},
      {{"--parent-pid", "-1"}, "--parent-pid=-1: must be >= 0"},
      {{"--idle-timeout-s", "nan"}, "--idle-timeout-s=nan: must be > 0"},
      {{"--log-lines-per-s", "inf"}, "--log-lines-per-s=inf: must be a number >= 0"},
      {{"--cpus", "1-0"}, "--cpus=1-0: CPU list \"1-0\": range \"1-0\" runs backwards"},
      {{"--curve-secret", "k"}, "--curve-secret and --authorized-clients go together"},
  };
  for (const auto& [args, message] : cases) {
    INFO(args[0]);
    const Status s = Read(args, &settings);
    CHECK(s.code() == StatusCode::kInvalidArgument);
    CHECK(s.message().rfind(message, 0) == 0);
  }
  SECTION("and the settings are left as they were") {
    settings.bind = "kept";
    CHECK_FALSE(Read({"--threads", "0"}, &settings).ok());
    CHECK(settings.bind == "kept");
  }
}

TEST_CASE("A --bind other machines can reach needs CURVE keys or --insecure") {
  ServerSettings settings;
  const Status s = Read({"--bind", "tcp://0.0.0.0:5555"}, &settings);
  CHECK(s.code() == StatusCode::kInvalidArgument);
  CHECK(s.message().find("can be reached from other machines") != std::string::npos);
  CHECK(Read({"--bind", "tcp://0.0.0.0:5555", "--insecure"}, &settings).ok());
  CHECK(Read({"--bind", "tcp://0.0.0.0:5555", "--curve-secret", "s", "--authorized-clients", "d"},
             &settings)
            .ok());
  CHECK(settings.curve_secret == "s");
  CHECK(Read({"--bind", "ipc:///tmp/x.sock"}, &settings).ok());
}

}  // namespace
}  // namespace atcsim
