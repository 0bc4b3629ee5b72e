// The atcsim-server's flags: declared once, then read and checked into the settings main needs.
// Kept apart from main so that the tests and the flags fuzzer drive the server's own flag set.
#ifndef ATCSIM_SERVER_TOOLS_SERVER_FLAGS_H_
#define ATCSIM_SERVER_TOOLS_SERVER_FLAGS_H_

#include <string>
#include <vector>

#include "server/core/status.h"
#include "server/service/service.h"
#include "server/tools/flags.h"

namespace atcsim {

// What the server's flags say, checked: every value in its range.
struct ServerSettings {
  ServiceOptions options;
  std::string bind;
  std::string curve_secret;        // empty: no CURVE
  std::string authorized_clients;  // given exactly when curve_secret is
  long long parent_pid = 0;        // 0: no parent to watch
  std::vector<int> cpus;           // empty: any
  double log_lines_per_s = 0;
  double log_burst = 0;
};

// Declares every flag of atcsim-server, with its default and help.
void DefineServerFlags(Flags* flags);

// Reads parsed flags into `out`. The first bad flag is an error naming it, its value and what
// it must be ("--threads=0: must be in [1, 1024]"); so is a non-loopback --bind without CURVE
// keys or --insecure. CPU numbers are only parsed here: whether this process may run on them is
// for the pinning to say. Touches no file: key files are read when CURVE is turned on.
Status ReadServerFlags(const Flags& flags, ServerSettings* out);

}  // namespace atcsim

#endif  // ATCSIM_SERVER_TOOLS_SERVER_FLAGS_H_
