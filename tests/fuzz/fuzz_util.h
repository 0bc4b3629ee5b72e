// What the fuzz targets share: a check that stops the process the way libFuzzer reports a crash,
// whatever the build (NDEBUG does not turn it off), and a quiet log.
#ifndef ATCSIM_TESTS_FUZZ_FUZZ_UTIL_H_
#define ATCSIM_TESTS_FUZZ_FUZZ_UTIL_H_

#include <cstdio>
#include <cstdlib>
#include <string>

#include "server/service/log.h"

// Aborts with the failed condition and where it is.
#define FUZZ_CHECK(condition)                                                                 \
  do {                                                                                        \
    if (!(condition)) {                                                                       \
      std::fprintf(stderr, "%s:%d: FUZZ_CHECK failed: %s\n", __FILE__, __LINE__, #condition); \
      std::abort();                                                                           \
    }                                                                                         \
  } while (0)

// Sends the server's log, and protobuf's own lines (invalid UTF-8 in a string field, which a
// fuzzer makes all the time), nowhere. Idempotent.
inline void QuietLogs() {
  static const bool quiet = [] {
    atcsim::ServerLog().SetSink([](const std::string&) {});
    atcsim::RouteProtobufLogsToServerLog();
    return true;
  }();
  (void)quiet;
}

#endif  // ATCSIM_TESTS_FUZZ_FUZZ_UTIL_H_
