#include "server/service/affinity.h"

#include <sched.h>

#include <algorithm>
#include <cerrno>
#include <cstring>

namespace atcsim {
namespace {

Status BadList(const std::string& text, const std::string& why) {
  return Status(StatusCode::kInvalidArgument, "CPU list \"" + text + "\": " + why);
}

// A CPU number: decimal digits only, below CPU_SETSIZE.
bool ParseCpu(const std::string& digits, int* cpu) {
  if (digits.empty() || digits.size() > 6 ||
      !std::all_of(digits.begin(), digits.end(), [](char c) { return c >= '0' && c <= '9'; })) {
    return false;
  }
  *cpu = std::stoi(digits);
  return *cpu < CPU_SETSIZE;
}

}  // namespace

Status ParseCpuList(const std::string& text, std::vector<int>* cpus) {
  cpus->clear();
  if (text.empty()) return Status::Ok();
  size_t start = 0;
  while (start <= text.size()) {
    const size_t comma = std::min(text.find(',', start), text.size());
    const std::string item = text.substr(start, comma - start);
    const size_t dash = item.find('-');
    int first, last;
    if (!ParseCpu(item.substr(0, dash), &first) ||
        !ParseCpu(dash == std::string::npos ? item : item.substr(dash + 1), &last)) {
      return BadList(text, "\"" + item + "\" is not a CPU number below " +
                               std::to_string(CPU_SETSIZE) + " or a range of two");
    }
    if (last < first) return BadList(text, "range \"" + item + "\" runs backwards");
    if (!cpus->empty() && first <= cpus->back()) {
      return BadList(text, "CPUs must be ascending without repeats, \"" + item + "\" is not");
    }
    for (int cpu = first; cpu <= last; ++cpu) cpus->push_back(cpu);
    start = comma + 1;
  }
  return Status::Ok();
}

std::string FormatCpuList(const std::vector<int>& cpus) {
  std::string out;
  for (size_t k = 0; k < cpus.size();) {
    size_t end = k;
    while (end + 1 < cpus.size() && cpus[end + 1] == cpus[end] + 1) ++end;
    if (!out.empty()) out += ',';
    out += std::to_string(cpus[k]);
    if (end > k) out += '-' + std::to_string(cpus[end]);
    k = end + 1;
  }
  return out;
}

std::vector<int> AllowedCpus() {
  cpu_set_t set;
  CPU_ZERO(&set);
  std::vector<int> cpus;
  if (sched_getaffinity(0, sizeof(set), &set) != 0) return cpus;
  for (int cpu = 0; cpu < CPU_SETSIZE; ++cpu) {
    if (CPU_ISSET(cpu, &set)) cpus.push_back(cpu);
  }
  return cpus;
}

Status ValidateCpus(const std::vector<int>& cpus) {
  const std::vector<int> allowed = AllowedCpus();
  for (int cpu : cpus) {
    if (!std::binary_search(allowed.begin(), allowed.end(), cpu)) {
      return Status(StatusCode::kInvalidArgument, "CPU " + std::to_string(cpu) +
                                                      " is not one this process may run on (" +
                                                      FormatCpuList(allowed) + ")");
    }
  }
  return Status::Ok();
}

Status PinThisThreadAndItsChildren(const std::vector<int>& cpus) {
  if (cpus.empty()) return Status::Ok();
  ATCSIM_RETURN_IF_ERROR(ValidateCpus(cpus));
  cpu_set_t set;
  CPU_ZERO(&set);
  for (int cpu : cpus) CPU_SET(cpu, &set);
  // pid 0: the calling thread; threads it creates later start with its mask.
  if (sched_setaffinity(0, sizeof(set), &set) != 0) {
    return Status(StatusCode::kInternal,
                  std::string("sched_setaffinity failed: ") + std::strerror(errno));
  }
  return Status::Ok();
}

}  // namespace atcsim
