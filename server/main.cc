// atcsim-server: serves atcsim environments over ZeroMQ + Protobuf (proto/atcsim/v2).
#include <malloc.h>
#include <sys/resource.h>
#include <unistd.h>

#include <chrono>
#include <csignal>
#include <cstdio>
#include <exception>
#include <iostream>
#include <limits>
#include <memory>
#include <set>
#include <string>
#include <thread>
#include <vector>

#include "server/service/affinity.h"
#include "server/service/curve.h"
#include "server/service/log.h"
#include "server/service/server.h"
#include "server/tools/flags.h"

namespace {

std::atomic<bool> g_stop{false};

void OnSignal(int) { g_stop.store(true); }

// Raises the soft limit on open files to the hard one and returns the limit in force. Every client
// holds a connection, and the usual soft limit of 1 024 capped the server at about a thousand
// clients, the rest left waiting without an error on either side; the hard limit is usually far
// higher, and raising the soft one needs no privilege.
rlim_t RaiseOpenFileLimit() {
  rlimit limit{};
  if (getrlimit(RLIMIT_NOFILE, &limit) != 0) return 0;
  if (limit.rlim_cur < limit.rlim_max) {
    rlimit raised = limit;
    raised.rlim_cur = limit.rlim_max;
    // An unlimited hard limit is refused for files (the kernel's nr_open caps it): keep the old.
    if (setrlimit(RLIMIT_NOFILE, &raised) == 0) limit = raised;
  }
  return limit.rlim_cur;
}

}  // namespace

int main(int argc, char** argv) {
  using atcsim::Status;
  atcsim::Flags flags(
      "atcsim-server: ATC environments for multi-agent RL over ZeroMQ/Protobuf.\n"
      "Usage: atcsim-server [--bind tcp://127.0.0.1:5555] [--threads 1] ...\n"
      "Prints one line 'atcsim-server ready endpoint=ENDPOINT ...' once it serves.");
  flags.Define("bind", "tcp://127.0.0.1:5555",
               "ZeroMQ endpoint to bind; port 0 or * picks a free port; ipc://PATH works too");
  flags.Define("threads", "1", "worker threads stepping the envs of a batch");
  flags.Define("max-envs-per-pool", "4096", "cap on envs in one pool");
  flags.Define("max-total-envs", "65536", "cap on envs over all pools");
  flags.Define("max-aircraft", "1000", "cap on aircraft per env");
  flags.Define("max-pools-per-client", "256", "cap on pools one client holds");
  flags.Define("max-request-bytes", "67108864", "larger requests get RESOURCE_EXHAUSTED");
  flags.Define("max-queued-requests", "16",
               "requests of one client queued in the server; further ones wait in the client");
  flags.Define("idle-timeout-s", "600", "pools unused this long are reclaimed");
  flags.Define("max-unsent-reply-bytes", "536870912",
               "a client whose replies the server still holds unsent beyond this (it is not "
               "reading them) gets RESOURCE_EXHAUSTED for steps and resets");
  flags.Define("max-shared-memory-bytes", "1073741824",
               "cap on the shared-memory reply slots of all pools (clients on this machine ask "
               "for them); 0 refuses every request for slots");
  flags.Define("log-lines-per-s", "10",
               "average cap on log lines (a client sending bad input in a loop gets an error "
               "reply each time, a log line only within this budget); 0: no cap");
  flags.Define("log-burst", "50", "log lines allowed at once before the average cap applies");
  flags.Define("curve-secret", "",
               "the server's CURVE key pair (libzmq's key-file format, with its secret-key): "
               "only clients in --authorized-clients are served");
  flags.Define("authorized-clients", "",
               "directory of the public key files of the clients CURVE admits");
  flags.DefineSwitch("insecure",
                     "serve a non-loopback --bind without CURVE keys: anyone who reaches the "
                     "port can make and step pools");
  flags.Define("parent-pid", "0",
               "stop, as on SIGTERM, once this process is no longer the server's parent (it "
               "exited): a private server does not outlive its client; 0: never");
  flags.Define("cpus", "",
               "CPUs every server thread (serve loop, workers, ZeroMQ I/O) runs on, as taskset "
               "lists them (0 or 0-3,6); empty: any. Keeps the server off the learner's cores");
  if (const std::optional<int> exit = flags.ParseForMain("atcsim-server", argc, argv)) return *exit;
  Status s;
  atcsim::ServiceOptions options;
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
    if (!parsed.ok()) {
      std::cerr << "atcsim-server: " << parsed.message() << "\n";
      return 2;
    }
  }
  // Each out-of-range flag is named with its value and its range, the first one found.
  struct Range {
    const char* flag;
    double value, min, max;
  };
  const double kNoMax = std::numeric_limits<double>::infinity();
  const double kU32 = std::numeric_limits<uint32_t>::max();  // caps stored as uint32_t
  for (const Range& r : {Range{"threads", double(threads), 1, 1024},
                         Range{"max-envs-per-pool", double(max_envs), 1, kU32},
                         Range{"max-total-envs", double(max_total), 1, kNoMax},
                         Range{"max-aircraft", double(max_aircraft), 2, kU32},
                         Range{"max-pools-per-client", double(max_pools), 1, kU32},
                         Range{"max-request-bytes", double(max_bytes), 1024, kNoMax},
                         Range{"max-unsent-reply-bytes", double(max_unsent), 0, kNoMax},
                         Range{"max-shared-memory-bytes", double(max_shared), 0, kNoMax},
                         Range{"max-queued-requests", double(max_queued), 1, 1000000},
                         Range{"log-burst", double(log_burst), 1, 1000000},
                         Range{"parent-pid", double(parent_pid), 0, kNoMax}}) {
    if (r.value < r.min || r.value > r.max) {
      const auto text = [](double v) { return std::to_string(static_cast<long long>(v)); };
      const std::string range =
          r.max == kNoMax ? ">= " + text(r.min) : "in [" + text(r.min) + ", " + text(r.max) + "]";
      std::cerr << "atcsim-server: --" << r.flag << "=" << flags.Get(r.flag) << ": must be "
                << range << "\n";
      return 2;
    }
  }
  if (!(idle > 0)) {
    std::cerr << "atcsim-server: --idle-timeout-s=" << flags.Get("idle-timeout-s")
              << ": must be > 0\n";
    return 2;
  }
  if (!(log_rate >= 0) || log_rate == std::numeric_limits<double>::infinity()) {
    std::cerr << "atcsim-server: --log-lines-per-s=" << flags.Get("log-lines-per-s")
              << ": must be a number >= 0\n";
    return 2;
  }
  std::vector<int> cpus;
  const auto flag_error = [&flags](const char* flag, const Status& why) {
    std::cerr << "atcsim-server: --" << flag << "=" << flags.Get(flag) << ": " << why.message()
              << "\n";
    return 2;
  };
  s = atcsim::ParseCpuList(flags.Get("cpus"), &cpus);
  if (s.ok()) s = atcsim::PinThisThreadAndItsChildren(cpus);  // validates; before any thread
  if (!s.ok()) return flag_error("cpus", s);
  atcsim::ServerLog().SetLimits(log_rate, static_cast<double>(log_burst));
  atcsim::RouteProtobufLogsToServerLog();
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

  // Responses of a few hundred KB are built every step: keep such blocks in the heap rather than
  // mmap'ing (and page-faulting) fresh ones per request.
  mallopt(M_MMAP_THRESHOLD, 256 << 20);
  mallopt(M_TRIM_THRESHOLD, 512 << 20);
  std::unique_ptr<atcsim::Server> server;
  try {
    server = std::make_unique<atcsim::Server>(options);
  } catch (const std::exception& e) {
    std::cerr << "atcsim-server: " << e.what() << "\n";
    return 2;
  }
  const std::string secret_file = flags.Get("curve-secret");
  const std::string clients_dir = flags.Get("authorized-clients");
  if (secret_file.empty() != clients_dir.empty()) {
    std::cerr << "atcsim-server: --curve-secret and --authorized-clients go together: give "
                 "both, or neither\n";
    return 2;
  }
  if (secret_file.empty() && !flags.GetSwitch("insecure") &&
      atcsim::IsReachableFromOtherMachines(flags.Get("bind"))) {
    std::cerr << "atcsim-server: --bind=" << flags.Get("bind")
              << " can be reached from other machines: give CURVE keys (--curve-secret and "
                 "--authorized-clients), or --insecure to serve anyone who reaches it\n";
    return 2;
  }
  if (!secret_file.empty()) {
    atcsim::CurveKeys keys;
    std::set<std::string> clients;
    s = atcsim::ReadCurveKeyFile(secret_file, /*need_secret=*/true, &keys);
    if (!s.ok()) return flag_error("curve-secret", s);
    s = atcsim::ReadAuthorizedClients(clients_dir, &clients);
    if (!s.ok()) return flag_error("authorized-clients", s);
    s = server->EnableCurve(keys, std::move(clients));
    if (!s.ok()) return flag_error("curve-secret", s);
  }
  std::string bound;
  s = server->Bind(flags.Get("bind"), &bound);
  if (!s.ok()) {
    std::cerr << "atcsim-server: " << s.message() << "\n";
    return 1;
  }
  std::signal(SIGINT, OnSignal);
  std::signal(SIGTERM, OnSignal);
  const rlim_t open_files = RaiseOpenFileLimit();
  const std::vector<int> serve_cpus = atcsim::AllowedCpus();
  std::printf("atcsim-server ready endpoint=%s threads=%d protocol=%u open_files=%llu cpus=%s\n",
              bound.c_str(), options.threads, atcsim::kProtocolVersion,
              static_cast<unsigned long long>(open_files),
              atcsim::FormatCpuList(serve_cpus).c_str());
  std::fflush(stdout);
  // A parent that is killed cannot stop its child; the child notices it was handed to another
  // parent (getppid changes) and stops itself.
  std::thread parent_watch;
  if (parent_pid > 0) {
    parent_watch = std::thread([parent = static_cast<pid_t>(parent_pid)] {
      while (!g_stop.load()) {
        if (getppid() != parent) {
          atcsim::LogUnlimitedF("atcsim-server: parent %d is gone; stopping",
                                static_cast<int>(parent));
          g_stop.store(true);
          break;
        }
        std::this_thread::sleep_for(std::chrono::milliseconds(200));
      }
    });
  }
  server->Run(g_stop, /*poll_ms=*/100);
  if (parent_watch.joinable()) parent_watch.join();
  std::printf("atcsim-server stopped\n");
  return 0;
}
