#include "server/pool/thread_pool.h"

#include <algorithm>
#include <chrono>

namespace atcsim {
namespace {

// How long the caller spins for the last chunks of late workers before it sleeps. A chunk is a
// few env steps (tens of microseconds); a sleep costs a wake-up, which on a VM takes as long.
constexpr std::chrono::microseconds kSpinBeforeSleep{50};

// Chunks each thread's share is claimed in: enough for a late worker's share to be split between
// it and the caller, few enough that claiming stays cheap.
constexpr int kChunksPerShare = 4;

inline void CpuRelax() {
#if defined(__x86_64__) || defined(__i386__)
  __builtin_ia32_pause();
#elif defined(__aarch64__)
  asm volatile("yield");
#endif
}

}  // namespace

ThreadPool::ThreadPool(int num_threads) {
  const int workers = std::max(1, num_threads) - 1;
  shares_ = std::make_unique<Share[]>(workers + 1);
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

void ThreadPool::RunChunks(const ChunkFn& fn, int own, int shares, int chunk) {
  for (int k = 0; k < shares; ++k) {
    Share& share = shares_[(own + k) % shares];
    for (;;) {
      const int begin = share.next.fetch_add(chunk, std::memory_order_relaxed);
      if (begin >= share.end) break;
      fn(begin, std::min(begin + chunk, share.end));
    }
  }
}

void ThreadPool::ParallelFor(int n, int min_chunk, ChunkFn fn) {
  if (n <= 0) return;
  min_chunk = std::max(1, min_chunk);
  const int threads = std::max(1, std::min(num_threads(), n / min_chunk));
  if (threads == 1) {
    fn(0, n);
    return;
  }
  const int per_share = (n + threads - 1) / threads;
  const int chunk = std::max(min_chunk, (per_share + kChunksPerShare - 1) / kChunksPerShare);
  {
    std::lock_guard<std::mutex> lock(mutex_);
    for (int t = 0; t < threads; ++t) {
      shares_[t].next.store(static_cast<int>(static_cast<long>(n) * t / threads),
                            std::memory_order_relaxed);
      shares_[t].end = static_cast<int>(static_cast<long>(n) * (t + 1) / threads);
    }
    job_ = &fn;
    job_shares_ = threads;
    job_chunk_ = chunk;
    ++generation_;
  }
  start_.notify_all();
  RunChunks(fn, 0, threads, chunk);
  {
    // From here no worker joins; those already in finish the chunks they claimed.
    std::lock_guard<std::mutex> lock(mutex_);
    job_ = nullptr;
  }
  const auto spin_until = std::chrono::steady_clock::now() + kSpinBeforeSleep;
  for (int k = 0; running_.load(std::memory_order_acquire) > 0; ++k) {
    if (k % 32 == 31 && std::chrono::steady_clock::now() >= spin_until) {
      std::unique_lock<std::mutex> lock(mutex_);
      done_.wait(lock, [this] { return running_.load(std::memory_order_acquire) == 0; });
      break;
    }
    CpuRelax();
  }
}

void ThreadPool::WorkerLoop(int worker) {
  long seen = 0;
  for (;;) {
    const ChunkFn* job;
    int shares, chunk;
    {
      std::unique_lock<std::mutex> lock(mutex_);
      start_.wait(lock, [&] { return stop_ || generation_ != seen; });
      if (stop_) return;
      seen = generation_;
      job = job_;
      shares = job_shares_;
      chunk = job_chunk_;
      // Joins only a job still open (and one with a share for it), under the lock the caller
      // closes it with, so the caller's wait for running_ cannot miss this worker.
      if (job == nullptr || worker + 1 >= shares) continue;
      running_.fetch_add(1, std::memory_order_relaxed);
    }
    RunChunks(*job, worker + 1, shares, chunk);
    if (running_.fetch_sub(1, std::memory_order_acq_rel) == 1) {
      std::lock_guard<std::mutex> lock(mutex_);
      done_.notify_one();
    }
  }
}

}  // namespace atcsim
