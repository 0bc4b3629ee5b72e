// atcsim-server: serves atcsim environments over ZeroMQ + Protobuf (proto/atcsim/v2).
#include <malloc.h>
#include <sys/resource.h>
#include <unistd.h>

#include <chrono>
#include <csignal>
#include <cstdio>
#include <exception>
#include <iostream>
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
#include "server/tools/server_flags.h"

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
  atcsim::DefineServerFlags(&flags);
  if (const std::optional<int> exit = flags.ParseForMain("atcsim-server", argc, argv)) return *exit;
  atcsim::ServerSettings settings;
  Status s = atcsim::ReadServerFlags(flags, &settings);
  if (!s.ok()) {
    std::cerr << "atcsim-server: " << s.message() << "\n";
    return 2;
  }
  const auto flag_error = [&flags](const char* flag, const Status& why) {
    std::cerr << "atcsim-server: --" << flag << "=" << flags.Get(flag) << ": " << why.message()
              << "\n";
    return 2;
  };
  s = atcsim::PinThisThreadAndItsChildren(settings.cpus);  // validates; before any thread
  if (!s.ok()) return flag_error("cpus", s);
  atcsim::ServerLog().SetLimits(settings.log_lines_per_s, settings.log_burst);
  atcsim::RouteProtobufLogsToServerLog();
  const atcsim::ServiceOptions& options = settings.options;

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
  if (!settings.curve_secret.empty()) {
    atcsim::CurveKeys keys;
    std::set<std::string> clients;
    s = atcsim::ReadCurveKeyFile(settings.curve_secret, /*need_secret=*/true, &keys);
    if (!s.ok()) return flag_error("curve-secret", s);
    s = atcsim::ReadAuthorizedClients(settings.authorized_clients, &clients);
    if (!s.ok()) return flag_error("authorized-clients", s);
    s = server->EnableCurve(keys, std::move(clients));
    if (!s.ok()) return flag_error("curve-secret", s);
  }
  std::string bound;
  s = server->Bind(settings.bind, &bound);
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
  if (settings.parent_pid > 0) {
    parent_watch = std::thread([parent = static_cast<pid_t>(settings.parent_pid)] {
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
