#include "server/service/cached_pid.h"

#include <dlfcn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <catch2/catch.hpp>
#include <zmq.hpp>

namespace atcsim {
namespace {

TEST_CASE("getpid returns the kernel's pid and asks the kernel once", "[cached_pid]") {
  const pid_t first = getpid();
  const long misses = PidCacheMisses();
  CHECK(first == KernelPid());
  CHECK(misses >= 1);
  for (int i = 0; i < 1000; ++i) REQUIRE(getpid() == first);
  CHECK(PidCacheMisses() == misses);
}

TEST_CASE("the dynamic linker binds getpid to this definition for every library", "[cached_pid]") {
  // A shared library's call to getpid resolves through the global scope, as dlsym does here.
  void* bound = dlsym(RTLD_DEFAULT, "getpid");
  CHECK(bound == reinterpret_cast<void*>(&getpid));

  SECTION("libzmq's fork checks land here") {
    zmq::context_t context(1);
    zmq::socket_t sender(context, zmq::socket_type::pair);
    zmq::socket_t receiver(context, zmq::socket_type::pair);
    receiver.bind("inproc://cached-pid");
    sender.connect("inproc://cached-pid");
    const long before = GetpidCallsOnThisThread();
    const long misses = PidCacheMisses();
    REQUIRE(sender.send(zmq::str_buffer("ping")));
    zmq::message_t message;
    REQUIRE(receiver.recv(message));
    CHECK(message.to_string() == "ping");
    CHECK(GetpidCallsOnThisThread() > before);
    CHECK(PidCacheMisses() == misses);
  }
}

TEST_CASE("a fork child's getpid is its own pid, not the parent's", "[cached_pid]") {
  const pid_t parent = getpid();
  const long misses = PidCacheMisses();
  const pid_t child = fork();
  REQUIRE(child >= 0);
  if (child == 0) {
    // Exit codes name what went wrong; Catch2 must not run on in the child.
    const pid_t own = getpid();
    if (own == parent) _exit(1);
    if (own != KernelPid()) _exit(2);
    if (PidCacheMisses() != misses + 1) _exit(3);
    if (getpid() != own || PidCacheMisses() != misses + 1) _exit(4);
    _exit(0);
  }
  int status = 0;
  REQUIRE(waitpid(child, &status, 0) == child);
  REQUIRE(WIFEXITED(status));
  CHECK(WEXITSTATUS(status) == 0);
  CHECK(getpid() == parent);
  CHECK(PidCacheMisses() == misses);
}

}  // namespace
}  // namespace atcsim
