#include "server/pool/thread_pool.h"

#include <algorithm>

namespace atcsim {

ThreadPool::ThreadPool(int num_threads) {
  const int workers = std::max(1, num_threads) - 1;
  chunks_.resize(workers + 1);
  for (int w = 0; w < workers; ++w) workers_.emplace_back([this, w] { WorkerLoop(w); });
}

ThreadPool::~ThreadPool() {
  {
    std::lock_guard<std::mutex> lock(mutex_);
    stop_ = true;
  }
  start_.notify_all();
  for (std::thread& t : workers_) t.join();
}

void ThreadPool::ParallelFor(int n, int min_chunk, ChunkFn fn) {
  if (n <= 0) return;
  const int threads = std::max(1, std::min(num_threads(), n / std::max(1, min_chunk)));
  if (threads == 1) {
    fn(0, n);
    return;
  }
  {
    std::lock_guard<std::mutex> lock(mutex_);
    for (int t = 0; t < num_threads(); ++t) {
      const int begin = static_cast<int>(static_cast<long>(n) * t / threads);
      const int end = static_cast<int>(static_cast<long>(n) * (t + 1) / threads);
      chunks_[t] = t < threads ? std::make_pair(begin, end) : std::make_pair(0, 0);
    }
    job_ = &fn;
    pending_ = threads - 1;
    ++generation_;
  }
  start_.notify_all();
  fn(chunks_[0].first, chunks_[0].second);
  std::unique_lock<std::mutex> lock(mutex_);
  done_.wait(lock, [this] { return pending_ == 0; });
  job_ = nullptr;
}

void ThreadPool::WorkerLoop(int worker) {
  long seen = 0;
  for (;;) {
    std::pair<int, int> chunk;
    const ChunkFn* job;
    {
      std::unique_lock<std::mutex> lock(mutex_);
      start_.wait(lock, [&] { return stop_ || generation_ != seen; });
      if (stop_) return;
      seen = generation_;
      chunk = chunks_[worker + 1];
      job = job_;
    }
    if (chunk.first == chunk.second) continue;
    (*job)(chunk.first, chunk.second);
    {
      std::lock_guard<std::mutex> lock(mutex_);
      if (--pending_ == 0) done_.notify_one();
    }
  }
}

}  // namespace atcsim
