// Fuzzes atcsim-server's command line: the input is its arguments, separated by NUL bytes,
// parsed with the server's own flags and read into its settings. Settings that are read must
// lie within the ranges the flags' help promises.
#include <cstddef>
#include <cstdint>
#include <string>
#include <vector>

#include "server/tools/flags.h"
#include "server/tools/server_flags.h"
#include "tests/fuzz/fuzz_util.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  std::vector<std::string> args = {"atcsim-server"};
  std::string arg;
  for (size_t i = 0; i < size; ++i) {
    if (data[i] == 0) {
      args.push_back(arg);
      arg.clear();
    } else {
      arg.push_back(static_cast<char>(data[i]));
    }
  }
  if (!arg.empty()) args.push_back(arg);
  std::vector<char*> argv;
  for (std::string& a : args) argv.push_back(a.data());

  atcsim::Flags flags("atcsim-server");
  atcsim::DefineServerFlags(&flags);
  std::string error;
  if (!flags.Parse(static_cast<int>(argv.size()), argv.data(), &error)) {
    FUZZ_CHECK(!error.empty());
    return 0;
  }
  atcsim::ServerSettings settings;
  const atcsim::Status s = atcsim::ReadServerFlags(flags, &settings);
  if (!s.ok()) {
    FUZZ_CHECK(s.message().rfind("--", 0) == 0);  // every error names its flag first
    return 0;
  }
  const atcsim::ServiceOptions& o = settings.options;
  FUZZ_CHECK(o.threads >= 1 && o.threads <= 1024);
  FUZZ_CHECK(o.max_envs_per_pool >= 1 && o.max_aircraft >= 2 && o.max_pools_per_client >= 1);
  FUZZ_CHECK(o.max_total_envs >= 1 && o.max_request_bytes >= 1024);
  FUZZ_CHECK(o.max_queued_requests >= 1 && o.max_queued_requests <= 1000000);
  FUZZ_CHECK(o.idle_timeout_s > 0 && settings.log_lines_per_s >= 0);
  FUZZ_CHECK(settings.log_burst >= 1 && settings.parent_pid >= 0);
  FUZZ_CHECK(settings.curve_secret.empty() == settings.authorized_clients.empty());
  for (int cpu : settings.cpus) FUZZ_CHECK(cpu >= 0);
  return 0;
}
