#include "server/pool/thread_pool.h"

#include <atomic>
#include <catch2/catch.hpp>
#include <vector>

namespace atcsim {
namespace {

TEST_CASE("ParallelFor covers every index exactly once") {
  for (int threads : {1, 2, 3, 8}) {
    ThreadPool pool(threads);
    CHECK(pool.num_threads() == threads);
    for (int n : {0, 1, 5, 17, 1000}) {
      std::vector<std::atomic<int>> hits(n);
      pool.ParallelFor(n, 1, [&](int begin, int end) {
        for (int i = begin; i < end; ++i) hits[i]++;
      });
      for (int i = 0; i < n; ++i) REQUIRE(hits[i] == 1);
    }
  }
}

TEST_CASE("ParallelFor runs many rounds back to back") {
  ThreadPool pool(4);
  std::atomic<long> sum{0};
  for (int round = 0; round < 2000; ++round) {
    pool.ParallelFor(64, 1, [&](int begin, int end) { sum += end - begin; });
  }
  CHECK(sum == 2000 * 64);
}

TEST_CASE("Small ranges run on the calling thread") {
  ThreadPool pool(4);
  std::atomic<int> calls{0};
  pool.ParallelFor(3, 4, [&](int begin, int end) {
    ++calls;
    CHECK(begin == 0);
    CHECK(end == 3);
  });
  CHECK(calls == 1);
}

}  // namespace
}  // namespace atcsim
