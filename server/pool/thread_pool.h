// A fixed set of worker threads for data-parallel loops. ParallelFor splits [0, n) into
// contiguous chunks; the calling thread works on one of them, so a pool of 1 spawns no thread.
#ifndef ATCSIM_SERVER_POOL_THREAD_POOL_H_
#define ATCSIM_SERVER_POOL_THREAD_POOL_H_

#include <condition_variable>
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

  // Calls fn(begin, end) on disjoint chunks covering [0, n) and returns when all are done.
  // Ranges smaller than min_chunk per thread run on fewer threads.
  void ParallelFor(int n, int min_chunk, ChunkFn fn);

 private:
  void WorkerLoop(int worker);

  std::vector<std::thread> workers_;
  std::mutex mutex_;
  std::condition_variable start_, done_;
  const ChunkFn* job_ = nullptr;
  std::vector<std::pair<int, int>> chunks_;  // chunk w + 1 belongs to worker w
  int pending_ = 0;
  long generation_ = 0;
  bool stop_ = false;
};

}  // namespace atcsim

#endif  // ATCSIM_SERVER_POOL_THREAD_POOL_H_
