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

// A job's chunks are claimed from `state`, which holds the job's generation (high 32 bits) and the
// next chunk (low 32 bits). A claim succeeds only while the generation is the one the claimer read
// the job under, so a worker that wakes late, after its job finished, cannot run a chunk of it, and
// the caller waits for the chunks to be done, never for a worker to wake: a worker that lost its
// core to another program costs nothing unless it holds a chunk.
struct ThreadPool::Impl {
  struct Job {  // two slots, by generation parity: the next job's set-up never overwrites the one a
                // late worker may still be reading (its claims fail anyway)
    std::atomic<ChunkFn> fn{nullptr};
    std::atomic<void*> ctx{nullptr};
    std::atomic<int64_t> n{0}, grain{1}, chunks{0};
    std::atomic<int> threads{1};
  };

  int threads = 1, spin_us = 0;
  std::vector<std::thread> workers;
  std::mutex busy;  // one run() at a time

  Job jobs[2];
  std::atomic<uint64_t> state{0};
  std::atomic<int64_t> done_chunks{0};

  std::atomic<int> sleepers{0};
  std::atomic<bool> stop{false};
  std::mutex m;
  std::condition_variable work_cv, done_cv;
  std::mutex error_m;
  std::exception_ptr error;

  static uint32_t generation_of(uint64_t s) { return static_cast<uint32_t>(s >> 32); }

  // Runs chunks of the job of `generation` until none is left to claim.
  void do_chunks(uint32_t generation, int thread) {
    const Job& job = jobs[generation & 1];
    const ChunkFn f = job.fn.load(std::memory_order_relaxed);
    void* c = job.ctx.load(std::memory_order_relaxed);
    const int64_t total = job.n.load(std::memory_order_relaxed),
                  g = job.grain.load(std::memory_order_relaxed),
                  chunks = job.chunks.load(std::memory_order_relaxed);
    if (thread >= job.threads.load(std::memory_order_relaxed)) return;
    tls_in_chunk = true;
    uint64_t s = state.load(std::memory_order_acquire);
    for (;;) {
      if (generation_of(s) != generation || static_cast<int64_t>(s & 0xffffffffu) >= chunks) break;
      if (!state.compare_exchange_weak(s, s + 1, std::memory_order_acq_rel)) continue;
      const int64_t begin = static_cast<int64_t>(s & 0xffffffffu) * g;
      try {
        f(c, begin, std::min(total, begin + g), thread);
      } catch (...) {
        std::lock_guard<std::mutex> lock(error_m);
        if (!error) error = std::current_exception();
      }
      if (done_chunks.fetch_add(1, std::memory_order_acq_rel) + 1 == chunks) {
        std::lock_guard<std::mutex> lock(m);
        done_cv.notify_one();
      }
      s = state.load(std::memory_order_acquire);
    }
    tls_in_chunk = false;
  }

  void worker(int id) {
    uint32_t seen = 0;
    for (;;) {
      auto moved = [&] { return generation_of(state.load(std::memory_order_acquire)) != seen; };
      if (!spin_until(moved, spin_us)) {
        std::unique_lock<std::mutex> lock(m);
        sleepers.fetch_add(1);
        work_cv.wait(lock, moved);
        sleepers.fetch_sub(1);
      }
      if (stop.load()) return;
      seen = generation_of(state.load(std::memory_order_acquire));
      do_chunks(seen, id);
    }
  }

  void publish(uint64_t next_state) {
    state.store(next_state);  // seq_cst, against a worker's sleepers / state check
    if (sleepers.load() > 0) {
      { std::lock_guard<std::mutex> lock(m); }
      work_cv.notify_all();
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
  impl_->publish((uint64_t{Impl::generation_of(impl_->state.load()) + 1u}) << 32);
  for (std::thread& t : impl_->workers) t.join();
}

int ThreadPool::threads() const { return impl_->threads; }
int ThreadPool::spin_us() const { return impl_->spin_us; }

void ThreadPool::run(int64_t n, int max_threads, int64_t grain, ChunkFn fn, void* ctx) {
  if (n <= 0) return;
  Impl& s = *impl_;
  int64_t threads = std::clamp<int64_t>(max_threads, 1, s.threads);
  if (grain <= 0) grain = std::max<int64_t>(1, (n + 4 * threads - 1) / (4 * threads));
  grain =
      std::max<int64_t>(grain, (n + (int64_t{1} << 30) - 1) >> 30);  // chunk indices fit 32 bits
  const int64_t chunks = (n + grain - 1) / grain;
  threads = std::min(threads, chunks);
  std::unique_lock<std::mutex> busy(s.busy, std::defer_lock);
  if (threads == 1 || tls_in_chunk || !busy.try_lock()) {
    for (int64_t begin = 0; begin < n; begin += grain)
      fn(ctx, begin, std::min(n, begin + grain), 0);
    return;
  }
  const uint32_t generation = Impl::generation_of(s.state.load()) + 1u;
  Impl::Job& job = s.jobs[generation & 1];
  job.fn.store(fn, std::memory_order_relaxed);
  job.ctx.store(ctx, std::memory_order_relaxed);
  job.n.store(n, std::memory_order_relaxed);
  job.grain.store(grain, std::memory_order_relaxed);
  job.chunks.store(chunks, std::memory_order_relaxed);
  job.threads.store(static_cast<int>(threads), std::memory_order_relaxed);
  s.done_chunks.store(0, std::memory_order_relaxed);
  s.publish(uint64_t{generation} << 32);
  s.do_chunks(generation, 0);
  auto finished = [&] { return s.done_chunks.load(std::memory_order_acquire) == chunks; };
  if (!spin_until(finished, s.spin_us)) {
    std::unique_lock<std::mutex> lock(s.m);
    s.done_cv.wait(lock, finished);
  }
  std::exception_ptr error;
  {
    std::lock_guard<std::mutex> lock(s.error_m);
    std::swap(error, s.error);
  }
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
