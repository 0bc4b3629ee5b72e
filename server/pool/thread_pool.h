// A fixed set of worker threads for data-parallel loops. ParallelFor splits [0, n) into one
// contiguous share per thread, the calling thread's included, so a pool of 1 spawns no thread.
#ifndef ATCSIM_SERVER_POOL_THREAD_POOL_H_
#define ATCSIM_SERVER_POOL_THREAD_POOL_H_

#include <atomic>
#include <condition_variable>
#include <memory>
#include <mutex>
#include <thread>
#include <type_traits>
#include <vector>

namespace atcsim {

// A non-owning reference to a callable fn(begin, end), valid while the callable lives. Stands in
// for std::function, which heap-allocates a closure of more than two pointers on every call.
class ChunkFn {
 public:
  // Refers to `fn` (a lambda passed straight to ParallelFor lives until it returns).
  template <typename F, typename = std::enable_if_t<!std::is_same_v<std::decay_t<F>, ChunkFn>>>
  ChunkFn(F&& fn)  // NOLINT(google-explicit-constructor): called with lambdas
      : callable_(const_cast<void*>(static_cast<const void*>(&fn))),
        call_([](void* callable, int begin, int end) {
          (*static_cast<std::remove_reference_t<F>*>(callable))(begin, end);
        }) {}

  // Calls the callable on [begin, end).
  void operator()(int begin, int end) const { call_(callable_, begin, end); }

 private:
  void* callable_;
  void (*call_)(void*, int, int);
};

// Runs chunks of index ranges on its threads. Not re-entrant: one ParallelFor at a time.
//
// Each thread owns a contiguous share of the range, so a batch's envs keep to the same core from
// call to call while every thread is on time. It claims its share a few indices at a time and,
// once it is done, steals what another thread has not claimed yet: a worker that wakes late (its
// core busy with the client, on a small machine) no longer holds the caller up for its whole
// share.
class ThreadPool {
 public:
  // Starts num_threads - 1 workers (the caller is the last one); num_threads >= 1.
  explicit ThreadPool(int num_threads);
  // Joins the workers.
  ~ThreadPool();
  ThreadPool(const ThreadPool&) = delete;
  ThreadPool& operator=(const ThreadPool&) = delete;

  // Threads that take part in a ParallelFor, the caller included.
  int num_threads() const { return static_cast<int>(workers_.size()) + 1; }

  // Calls fn(begin, end) on disjoint chunks covering [0, n) and returns when all are done; which
  // thread runs a chunk varies from call to call. Ranges smaller than min_chunk per thread run
  // on fewer threads, and no chunk is smaller than min_chunk unless it ends a share.
  void ParallelFor(int n, int min_chunk, ChunkFn fn);

 private:
  // One thread's share: [next, end) is still unclaimed. A cache line each, so claims on one
  // share do not slow the other thread's.
  struct alignas(64) Share {
    std::atomic<int> next{0};
    int end = 0;
  };

  void WorkerLoop(int worker);
  // Claims and runs chunks of `shares` shares, starting with share `own`, until none is left.
  void RunChunks(const ChunkFn& fn, int own, int shares, int chunk);

  std::vector<std::thread> workers_;
  std::unique_ptr<Share[]> shares_;
  std::mutex mutex_;
  std::condition_variable start_, done_;
  // The job being run, its share count and chunk size; guarded by mutex_, and job_ is null
  // between jobs so that a worker waking late joins nothing.
  const ChunkFn* job_ = nullptr;
  int job_shares_ = 0;
  int job_chunk_ = 0;
  std::atomic<int> running_{0};  // workers inside the current job
  long generation_ = 0;
  bool stop_ = false;
};

}  // namespace atcsim

#endif  // ATCSIM_SERVER_POOL_THREAD_POOL_H_
