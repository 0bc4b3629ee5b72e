#include "server/pool/thread_pool.h"

#include <atomic>
#include <catch2/catch.hpp>
#include <chrono>
#include <mutex>
#include <thread>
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

TEST_CASE("The caller takes over the share of a worker that is held up") {
  ThreadPool pool(2);
  const std::thread::id caller = std::this_thread::get_id();
  constexpr int kN = 64;  // two shares of 32, claimed 8 at a time
  std::vector<std::atomic<int>> hits(kN);
  std::atomic<bool> caller_in_second_share{false};
  std::atomic<bool> worker_waited_out{false};
  pool.ParallelFor(kN, 1, [&](int begin, int end) {
    if (std::this_thread::get_id() == caller) {
      if (begin >= kN / 2) caller_in_second_share = true;
    } else {
      // The worker stalls in its first chunk until the caller has run part of its share: with
      // one fixed share per thread that never happens, and the wait runs out.
      const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(10);
      while (!caller_in_second_share && std::chrono::steady_clock::now() < deadline) {
        std::this_thread::yield();
      }
      if (!caller_in_second_share) worker_waited_out = true;
    }
    for (int i = begin; i < end; ++i) hits[i]++;
  });
  CHECK_FALSE(worker_waited_out);
  CHECK(caller_in_second_share);
  for (int i = 0; i < kN; ++i) REQUIRE(hits[i] == 1);
}

TEST_CASE("Chunks are at least min_chunk long unless they end a share") {
  ThreadPool pool(2);
  std::mutex mutex;
  std::vector<std::pair<int, int>> chunks;
  pool.ParallelFor(40, 6, [&](int begin, int end) {
    std::lock_guard<std::mutex> lock(mutex);
    chunks.emplace_back(begin, end);
  });
  int covered = 0;
  for (const auto& [begin, end] : chunks) {
    covered += end - begin;
    // Shares are [0, 20) and [20, 40); a chunk shorter than 6 must end one of them.
    if (end - begin < 6) CHECK((end == 20 || end == 40));
  }
  CHECK(covered == 40);
}

}  // namespace
}  // namespace atcsim
