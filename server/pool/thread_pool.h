// A fixed set of worker threads for data-parallel loops. ParallelFor splits [0, n) into
// contiguous chunks; the calling thread works on one of them, so a pool of 1 spawns no thread.
#ifndef ATCSIM_SERVER_POOL_THREAD_POOL_H_
#define ATCSIM_SERVER_POOL_THREAD_POOL_H_

#include <condition_variable>
#include <functional>
#include <mutex>
#include <thread>
#include <vector>

namespace atcsim {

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
  void ParallelFor(int n, int min_chunk, const std::function<void(int, int)>& fn);

 private:
  void WorkerLoop(int worker);

  std::vector<std::thread> workers_;
  std::mutex mutex_;
  std::condition_variable start_, done_;
  const std::function<void(int, int)>* job_ = nullptr;
  std::vector<std::pair<int, int>> chunks_;  // chunk w + 1 belongs to worker w
  int pending_ = 0;
  long generation_ = 0;
  bool stop_ = false;
};

}  // namespace atcsim

#endif  // ATCSIM_SERVER_POOL_THREAD_POOL_H_
