#include "mopt/thread_pool.h"

#include <immintrin.h>
#include <omp.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <condition_variable>
#include <exception>
#include <map>
#include <mutex>
#include <thread>
#include <vector>

namespace mopt {

namespace {

thread_local ThreadPool* tls_pool = nullptr;
thread_local bool tls_in_chunk = false;  // a nested run() goes inline

// Polls `done` for up to spin_us microseconds (pausing, and yielding now and then so that a thread
// this one waits for gets the core if they share it). False if it did not come true.
template <class Done>
bool spin_until(Done done, int spin_us) {
  if (done()) return true;
  if (spin_us <= 0) return false;
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::microseconds(spin_us);
  for (unsigned i = 1;; ++i) {
    _mm_pause();
    if (done()) return true;
    if (i % 64 == 0) {
      if (std::chrono::steady_clock::now() >= deadline) return done();
      std::this_thread::yield();
    }
  }
}

}  // namespace

struct ThreadPool::Impl {
  int threads = 1, spin_us = 0;
  std::vector<std::thread> workers;
  std::mutex busy;  // one run() at a time

  // The job. Written by run() before `generation` moves on; read by a worker after it sees the
  // new generation (and checked again after, so a worker that reads during the next job's set-up
  // retries).
  std::atomic<ChunkFn> fn{nullptr};
  std::atomic<void*> ctx{nullptr};
  std::atomic<int64_t> n{0}, grain{1};
  std::atomic<int> participants{0};  // workers 1 .. participants take part
  std::atomic<int64_t> next_chunk{0};
  std::atomic<int> pending{0};  // participating workers not yet done

  std::atomic<uint64_t> generation{0};
  std::atomic<int> sleepers{0};
  std::atomic<bool> stop{false};
  std::mutex m;
  std::condition_variable work_cv, done_cv;
  std::mutex error_m;
  std::exception_ptr error;

  void do_chunks(int thread) {
    const ChunkFn f = fn.load(std::memory_order_relaxed);
    void* c = ctx.load(std::memory_order_relaxed);
    const int64_t total = n.load(std::memory_order_relaxed),
                  g = grain.load(std::memory_order_relaxed);
    tls_in_chunk = true;
    for (;;) {
      const int64_t begin = next_chunk.fetch_add(1, std::memory_order_relaxed) * g;
      if (begin >= total) break;
      try {
        f(c, begin, std::min(total, begin + g), thread);
      } catch (...) {
        std::lock_guard<std::mutex> lock(error_m);
        if (!error) error = std::current_exception();
      }
    }
    tls_in_chunk = false;
  }

  void worker(int id) {
    uint64_t seen = 0;
    for (;;) {
      auto moved = [&] { return generation.load(std::memory_order_acquire) != seen; };
      if (!spin_until(moved, spin_us)) {
        std::unique_lock<std::mutex> lock(m);
        sleepers.fetch_add(1);
        work_cv.wait(lock, [&] { return generation.load() != seen; });
        sleepers.fetch_sub(1);
      }
      if (stop.load()) return;
      const uint64_t g = generation.load(std::memory_order_acquire);
      const int parts = participants.load(std::memory_order_acquire);
      if (generation.load(std::memory_order_acquire) != g) continue;  // read during a set-up
      seen = g;
      if (id > parts) continue;
      do_chunks(id);
      if (pending.fetch_sub(1, std::memory_order_acq_rel) == 1) {
        std::lock_guard<std::mutex> lock(m);
        done_cv.notify_one();
      }
    }
  }
};

ThreadPool::ThreadPool(int threads, int spin_us) : impl_(std::make_unique<Impl>()) {
  impl_->threads = std::max(1, threads);
  impl_->spin_us = std::max(0, spin_us);
  for (int id = 1; id < impl_->threads; ++id)
    impl_->workers.emplace_back([this, id] { impl_->worker(id); });
}

ThreadPool::~ThreadPool() {
  impl_->stop.store(true);
  {
    std::lock_guard<std::mutex> lock(impl_->m);
    impl_->generation.fetch_add(1);
  }
  impl_->work_cv.notify_all();
  for (std::thread& t : impl_->workers) t.join();
}

int ThreadPool::threads() const { return impl_->threads; }
int ThreadPool::spin_us() const { return impl_->spin_us; }

void ThreadPool::run(int64_t n, int max_threads, int64_t grain, ChunkFn fn, void* ctx) {
  if (n <= 0) return;
  Impl& s = *impl_;
  int64_t threads = std::clamp<int64_t>(max_threads, 1, s.threads);
  if (grain <= 0) grain = std::max<int64_t>(1, (n + 4 * threads - 1) / (4 * threads));
  threads = std::min(threads, (n + grain - 1) / grain);
  std::unique_lock<std::mutex> busy(s.busy, std::defer_lock);
  if (threads == 1 || tls_in_chunk || !busy.try_lock()) {
    for (int64_t begin = 0; begin < n; begin += grain)
      fn(ctx, begin, std::min(n, begin + grain), 0);
    return;
  }
  s.fn.store(fn, std::memory_order_relaxed);
  s.ctx.store(ctx, std::memory_order_relaxed);
  s.n.store(n, std::memory_order_relaxed);
  s.grain.store(grain, std::memory_order_relaxed);
  s.next_chunk.store(0, std::memory_order_relaxed);
  s.pending.store(static_cast<int>(threads - 1), std::memory_order_relaxed);
  s.participants.store(static_cast<int>(threads - 1), std::memory_order_release);
  s.generation.fetch_add(1);  // seq_cst, against a worker's sleepers / generation check
  if (s.sleepers.load() > 0) {
    { std::lock_guard<std::mutex> lock(s.m); }
    s.work_cv.notify_all();
  }
  s.do_chunks(0);
  auto finished = [&] { return s.pending.load(std::memory_order_acquire) == 0; };
  if (!spin_until(finished, s.spin_us)) {
    std::unique_lock<std::mutex> lock(s.m);
    s.done_cv.wait(lock, finished);
  }
  std::exception_ptr error;
  std::swap(error, s.error);
  busy.unlock();
  if (error) std::rethrow_exception(error);
}

std::shared_ptr<ThreadPool> shared_thread_pool(int threads, int spin_us) {
  if (threads <= 0) threads = omp_get_max_threads();
  spin_us = std::max(0, spin_us);
  static std::mutex m;
  static std::map<std::pair<int, int>, std::weak_ptr<ThreadPool>> pools;
  std::lock_guard<std::mutex> lock(m);
  std::weak_ptr<ThreadPool>& slot = pools[{threads, spin_us}];
  std::shared_ptr<ThreadPool> pool = slot.lock();
  if (!pool) {
    pool = std::make_shared<ThreadPool>(threads, spin_us);
    slot = pool;
  }
  return pool;
}

ThreadPool& current_thread_pool() {
  if (tls_pool) return *tls_pool;
  static const std::shared_ptr<ThreadPool> fallback = shared_thread_pool(0);
  return *fallback;
}

ThreadPoolScope::ThreadPoolScope(ThreadPool& pool) : previous_(tls_pool) { tls_pool = &pool; }
ThreadPoolScope::~ThreadPoolScope() { tls_pool = previous_; }

}  // namespace mopt
