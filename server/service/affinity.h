// CPU affinity of the server's threads (--cpus): a learner sharing a small machine with its
// server does better when each keeps to its own cores (README, "Python client over loopback").
#ifndef ATCSIM_SERVER_SERVICE_AFFINITY_H_
#define ATCSIM_SERVER_SERVICE_AFFINITY_H_

#include <string>
#include <vector>

#include "server/core/status.h"

namespace atcsim {

// Parses a CPU list as taskset and /proc write it ("0", "0,2", "0-3,6"): ascending, no
// duplicates. An empty text is an empty list (any CPU); anything else malformed is an error that
// quotes it.
Status ParseCpuList(const std::string& text, std::vector<int>* cpus);

// Formats a list the way ParseCpuList reads it, with runs as ranges ("0-3,6"); "" for none.
std::string FormatCpuList(const std::vector<int>& cpus);

// The CPUs this thread may run on now.
std::vector<int> AllowedCpus();

// OK when every CPU of `cpus` is one this process may run on (in AllowedCpus()); else an error
// naming the first that is not.
Status ValidateCpus(const std::vector<int>& cpus);

// Restricts the calling thread, and every thread it starts from now on, to `cpus` (ValidateCpus
// first: nothing changes when it fails). Call it before any other thread starts (ZeroMQ's, the
// pool's workers) so that all of them inherit it. An empty list changes nothing.
Status PinThisThreadAndItsChildren(const std::vector<int>& cpus);

}  // namespace atcsim

#endif  // ATCSIM_SERVER_SERVICE_AFFINITY_H_
