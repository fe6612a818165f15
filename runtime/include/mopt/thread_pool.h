// The runtime's worker threads. Every parallel loop of the kernels and of the per-frame host work
// runs on a ThreadPool: the calling thread plus threads - 1 workers. An idle worker polls for new
// work for a bounded time (the spin budget) and then sleeps, so a pool that waits costs nothing to
// other processes on the machine, and back-to-back loops (one per graph node) start without a
// wake-up. Sessions take their pool from shared_thread_pool(); see SessionOptions.
#pragma once

#include <cstdint>
#include <memory>

namespace mopt {

// How long an idle worker spins before it sleeps, unless set: long enough to bridge the gap
// between two nodes of a graph, short enough not to starve a process beside it.
constexpr int kDefaultSpinMicroseconds = 50;

class ThreadPool {
 public:
  // threads >= 1 (the caller counts as one); spin_us >= 0 (0: sleep at once).
  ThreadPool(int threads, int spin_us = kDefaultSpinMicroseconds);
  ~ThreadPool();
  ThreadPool(const ThreadPool&) = delete;
  ThreadPool& operator=(const ThreadPool&) = delete;

  int threads() const;
  int spin_us() const;

  // Splits [0, n) into chunks of `grain` indices (0: about four per thread) and calls
  // fn(ctx, begin, end, thread) for each, on up to max_threads threads; thread is in
  // [0, max_threads) and unique among the chunks running at one time (a per-thread scratch slot).
  // Chunks are taken in order from a shared counter, so a thread that is descheduled leaves its
  // share to the others. Returns when every chunk is done; an exception thrown by fn is rethrown
  // here. A call from inside a chunk, or while another thread uses the pool, runs on the caller
  // alone.
  using ChunkFn = void (*)(void* ctx, int64_t begin, int64_t end, int thread);
  void run(int64_t n, int max_threads, int64_t grain, ChunkFn fn, void* ctx);

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

// One pool per (threads, spin_us) in the process, shared by the sessions and pipelines that ask
// for it and kept while one of them holds it. threads 0: every core (OMP_NUM_THREADS caps it).
std::shared_ptr<ThreadPool> shared_thread_pool(int threads, int spin_us = kDefaultSpinMicroseconds);

// The pool parallel_for() uses on this thread: the innermost ThreadPoolScope's, else
// shared_thread_pool(0).
ThreadPool& current_thread_pool();

class ThreadPoolScope {
 public:
  explicit ThreadPoolScope(ThreadPool& pool);
  ~ThreadPoolScope();
  ThreadPoolScope(const ThreadPoolScope&) = delete;
  ThreadPoolScope& operator=(const ThreadPoolScope&) = delete;

 private:
  ThreadPool* previous_;
};

// fn(i) for i in [0, n), on up to num_threads threads of the current pool, in contiguous chunks.
template <class F>
void parallel_for(int64_t n, int num_threads, F&& fn) {
  auto chunk = [](void* ctx, int64_t begin, int64_t end, int) {
    for (int64_t i = begin; i < end; ++i) (*static_cast<F*>(ctx))(i);
  };
  current_thread_pool().run(n, num_threads, 0, chunk, &fn);
}

// fn(i, thread) for i in [0, n), one index at a time (for uneven work items), with the thread's
// slot for per-thread scratch.
template <class F>
void parallel_for_each_item(int64_t n, int num_threads, F&& fn) {
  auto chunk = [](void* ctx, int64_t begin, int64_t end, int thread) {
    for (int64_t i = begin; i < end; ++i) (*static_cast<F*>(ctx))(i, thread);
  };
  current_thread_pool().run(n, num_threads, 1, chunk, &fn);
}

// fn(begin, end, thread) over contiguous chunks of [0, n) (0 grain: about four per thread).
template <class F>
void parallel_chunks(int64_t n, int num_threads, int64_t grain, F&& fn) {
  auto chunk = [](void* ctx, int64_t begin, int64_t end, int thread) {
    (*static_cast<F*>(ctx))(begin, end, thread);
  };
  current_thread_pool().run(n, num_threads, grain, chunk, &fn);
}

}  // namespace mopt
