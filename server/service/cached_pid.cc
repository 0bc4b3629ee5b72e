#include "server/service/cached_pid.h"

#include <pthread.h>
#include <sys/syscall.h>
#include <unistd.h>

#include <atomic>

namespace atcsim {
namespace {

// 0: not known yet (no process has pid 0).
std::atomic<pid_t> cached_pid{0};
std::atomic<long> misses{0};
thread_local long calls_on_this_thread = 0;

// Runs in a fork child before fork() returns there: its pid is not the parent's.
void ForgetPid() { cached_pid.store(0, std::memory_order_relaxed); }

}  // namespace

pid_t KernelPid() { return static_cast<pid_t>(syscall(SYS_getpid)); }

long PidCacheMisses() { return misses.load(std::memory_order_relaxed); }

long GetpidCallsOnThisThread() { return calls_on_this_thread; }

}  // namespace atcsim

// Declared by <unistd.h> with C linkage; this definition replaces libc's for every caller
// outside libc itself (libc calls its own internally).
extern "C" pid_t getpid() noexcept {
  ++atcsim::calls_on_this_thread;
  pid_t pid = atcsim::cached_pid.load(std::memory_order_relaxed);
  if (pid != 0) return pid;
  // Registered on first use, from whichever thread gets here first; a fork before it has no
  // stale pid to forget.
  static const int registered = pthread_atfork(nullptr, nullptr, &atcsim::ForgetPid);
  (void)registered;
  pid = atcsim::KernelPid();
  atcsim::misses.fetch_add(1, std::memory_order_relaxed);
  atcsim::cached_pid.store(pid, std::memory_order_relaxed);
  return pid;
}
