// The server's getpid: the pid cached, as glibc did before 2.25. libzmq checks getpid() on
// every mailbox signal and wait to detect a fork (8.5 calls per single-env request, the server's
// most frequent system call), and a system call is dear on a virtual machine with page-table
// isolation. Linking server/service/cached_pid.cc into an executable makes its getpid the one
// every shared library calls (the executable's definition interposes libc's); a fork child's is
// its own, reset by a pthread_atfork handler. Only for executables that never clone(2) directly.
#ifndef ATCSIM_SERVER_SERVICE_CACHED_PID_H_
#define ATCSIM_SERVER_SERVICE_CACHED_PID_H_

#include <sys/types.h>

namespace atcsim {

// The calling process's pid from the kernel, bypassing any cache: what getpid() must equal.
pid_t KernelPid();

// How many times getpid() has asked the kernel in this process: once (or once per thread that
// raced into the first call), however many calls follow; one more in a fork child once it calls
// getpid().
long PidCacheMisses();

// How many times this thread has called getpid(), from any library: a thread-local count, so the
// hot path pays no shared cache line.
long GetpidCallsOnThisThread();

}  // namespace atcsim

#endif  // ATCSIM_SERVER_SERVICE_CACHED_PID_H_
