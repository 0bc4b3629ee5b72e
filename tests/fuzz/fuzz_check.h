// What the fuzz targets share: a check that stops the process the way libFuzzer reports a crash,
// whatever the build (NDEBUG does not turn it off).
#ifndef ATCSIM_TESTS_FUZZ_FUZZ_CHECK_H_
#define ATCSIM_TESTS_FUZZ_FUZZ_CHECK_H_

#include <cstdio>
#include <cstdlib>

// Aborts with the failed condition and where it is.
#define FUZZ_CHECK(condition)                                                                 \
  do {                                                                                        \
    if (!(condition)) {                                                                       \
      std::fprintf(stderr, "%s:%d: FUZZ_CHECK failed: %s\n", __FILE__, __LINE__, #condition); \
      std::abort();                                                                           \
    }                                                                                         \
  } while (0)

#endif  // ATCSIM_TESTS_FUZZ_FUZZ_CHECK_H_
