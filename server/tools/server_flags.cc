#include "server/tools/server_flags.h"

#include <cstdint>
#include <limits>

#include "server/service/affinity.h"
#include "server/service/curve.h"

namespace atcsim {

void DefineServerFlags(Flags* flags) {
  flags->Define("bind", "tcp://127.0.0.1:5555",
                "ZeroMQ endpoint to bind; port 0 or * picks a free port; ipc://PATH works too");
  flags->Define("threads", "1", "worker threads stepping the envs of a batch");
  flags->Define("max-envs-per-pool", "4096", "cap on envs in one pool");
  flags->Define("max-total-envs", "65536", "cap on envs over all pools");
  flags->Define("max-aircraft", "1000", "cap on aircraft per env");
  flags->Define("max-pools-per-client", "256", "cap on pools one client holds");
  flags->Define("max-request-bytes", "67108864", "larger requests get RESOURCE_EXHAUSTED");
  flags->Define("max-queued-requests", "16",
                "requests of one client queued in the server; further ones wait in the client");
  flags->Define("idle-timeout-s", "600", "pools unused this long are reclaimed");
  flags->Define("max-unsent-reply-bytes", "536870912",
                "a client whose replies the server still holds unsent beyond this (it is not "
                "reading them) gets RESOURCE_EXHAUSTED for steps and resets");
  flags->Define("max-shared-memory-bytes", "1073741824",
                "cap on the shared-memory reply slots of all pools (clients on this machine ask "
                "for them); 0 refuses every request for slots");
  flags->Define("log-lines-per-s", "10",
                "average cap on log lines (a client sending bad input in a loop gets an error "
                "reply each time, a log line only within this budget); 0: no cap");
  flags->Define("log-burst", "50", "log lines allowed at once before the average cap applies");
  flags->Define("curve-secret", "",
                "the server's CURVE key pair (libzmq's key-file format, with its secret-key): "
                "only clients in --authorized-clients are served");
  flags->Define("authorized-clients", "",
                "directory of the public key files of the clients CURVE admits");
  flags->DefineSwitch("insecure",
                      "serve a non-loopback --bind without CURVE keys: anyone who reaches the "
                      "port can make and step pools");
  flags->Define("parent-pid", "0",
                "stop, as on SIGTERM, once this process is no longer the server's parent (it "
                "exited): a private server does not outlive its client; 0: never");
  flags->Define("cpus", "",
                "CPUs every server thread (serve loop, workers, ZeroMQ I/O) runs on, as taskset "
                "lists them (0 or 0-3,6); empty: any. Keeps the server off the learner's cores");
}

namespace {

Status FlagError(const Flags& flags, const char* flag, const std::string& why) {
  return Status(StatusCode::kInvalidArgument,
                std::string("--") + flag + "=" + flags.Get(flag) + ": " + why);
}

}  // namespace

Status ReadServerFlags(const Flags& flags, ServerSettings* out) {
  ServerSettings settings;
  long long threads, max_envs, max_total, max_aircraft, max_pools, max_bytes, max_unsent,
      max_shared, max_queued, log_burst, parent_pid;
  double idle, log_rate;
  for (const Status& parsed :
       {flags.GetInt("threads", &threads), flags.GetInt("max-envs-per-pool", &max_envs),
        flags.GetInt("max-total-envs", &max_total), flags.GetInt("max-aircraft", &max_aircraft),
        flags.GetInt("max-pools-per-client", &max_pools),
        flags.GetInt("max-request-bytes", &max_bytes),
        flags.GetInt("max-unsent-reply-bytes", &max_unsent),
        flags.GetInt("max-shared-memory-bytes", &max_shared),
        flags.GetInt("max-queued-requests", &max_queued), flags.GetDouble("idle-timeout-s", &idle),
        flags.GetDouble("log-lines-per-s", &log_rate), flags.GetInt("log-burst", &log_burst),
        flags.GetInt("parent-pid", &parent_pid)}) {
    if (!parsed.ok()) return parsed;
  }
  // Each out-of-range flag is named with its value and its range, the first one found.
  struct Range {
    const char* flag;
    long long value, min, max;
  };
  constexpr long long kNoMax = std::numeric_limits<long long>::max();
  constexpr long long kU32 = std::numeric_limits<uint32_t>::max();  // caps stored as uint32_t
  for (const Range& r :
       {Range{"threads", threads, 1, 1024}, Range{"max-envs-per-pool", max_envs, 1, kU32},
        Range{"max-total-envs", max_total, 1, kNoMax}, Range{"max-aircraft", max_aircraft, 2, kU32},
        Range{"max-pools-per-client", max_pools, 1, kU32},
        Range{"max-request-bytes", max_bytes, 1024, kNoMax},
        Range{"max-unsent-reply-bytes", max_unsent, 0, kNoMax},
        Range{"max-shared-memory-bytes", max_shared, 0, kNoMax},
        Range{"max-queued-requests", max_queued, 1, 1000000},
        Range{"log-burst", log_burst, 1, 1000000}, Range{"parent-pid", parent_pid, 0, kNoMax}}) {
    if (r.value < r.min || r.value > r.max) {
      return FlagError(flags, r.flag,
                       r.max == kNoMax ? "must be >= " + std::to_string(r.min)
                                       : "must be in [" + std::to_string(r.min) + ", " +
                                             std::to_string(r.max) + "]");
    }
  }
  if (!(idle > 0)) return FlagError(flags, "idle-timeout-s", "must be > 0");
  if (!(log_rate >= 0) || log_rate == std::numeric_limits<double>::infinity()) {
    return FlagError(flags, "log-lines-per-s", "must be a number >= 0");
  }
  Status s = ParseCpuList(flags.Get("cpus"), &settings.cpus);
  if (!s.ok()) return FlagError(flags, "cpus", s.message());
  settings.bind = flags.Get("bind");
  settings.curve_secret = flags.Get("curve-secret");
  settings.authorized_clients = flags.Get("authorized-clients");
  if (settings.curve_secret.empty() != settings.authorized_clients.empty()) {
    return Status(StatusCode::kInvalidArgument,
                  "--curve-secret and --authorized-clients go together: give both, or neither");
  }
  if (settings.curve_secret.empty() && !flags.GetSwitch("insecure") &&
      IsReachableFromOtherMachines(settings.bind)) {
    return Status(StatusCode::kInvalidArgument,
                  "--bind=" + settings.bind +
                      " can be reached from other machines: give CURVE keys (--curve-secret and "
                      "--authorized-clients), or --insecure to serve anyone who reaches it");
  }
  ServiceOptions& options = settings.options;
  options.threads = static_cast<int>(threads);
  options.max_envs_per_pool = static_cast<uint32_t>(max_envs);
  options.max_total_envs = static_cast<uint64_t>(max_total);
  options.max_aircraft = static_cast<uint32_t>(max_aircraft);
  options.max_pools_per_client = static_cast<uint32_t>(max_pools);
  options.max_request_bytes = static_cast<uint64_t>(max_bytes);
  options.max_unsent_reply_bytes = static_cast<uint64_t>(max_unsent);
  options.max_shared_memory_bytes = static_cast<uint64_t>(max_shared);
  options.max_queued_requests = static_cast<int>(max_queued);
  options.idle_timeout_s = idle;
  settings.parent_pid = parent_pid;
  settings.log_lines_per_s = log_rate;
  settings.log_burst = static_cast<double>(log_burst);
  *out = std::move(settings);
  return Status::Ok();
}

}  // namespace atcsim
