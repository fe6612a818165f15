// The runtime's thread pool: every index exactly once, per-thread slots, nesting, exceptions, many
// short jobs with sleeping workers (spin 0) and with spinning ones, two callers at once, and a
// Session that sets its spin budget.
#include <atomic>
#include <catch2/catch.hpp>
#include <stdexcept>
#include <thread>
#include <vector>

#include "core/format/loader.h"
#include "graph_builder.h"
#include "mopt/model.h"
#include "mopt/session.h"
#include "mopt/thread_pool.h"

using namespace mopt;

namespace {

// Runs parallel_for over n indices and checks that each came exactly once.
void check_once(ThreadPool& pool, int64_t n, int threads) {
  ThreadPoolScope scope(pool);
  std::vector<std::atomic<int>> seen(static_cast<size_t>(n));
  for (auto& s : seen) s = 0;
  parallel_for(n, threads, [&](int64_t i) { seen[static_cast<size_t>(i)]++; });
  for (int64_t i = 0; i < n; ++i) REQUIRE(seen[static_cast<size_t>(i)] == 1);
}

}  // namespace

TEST_CASE("thread pool: every index once, for any size and thread count") {
  for (int spin : {0, 50}) {
    ThreadPool pool(4, spin);
    CHECK(pool.threads() == 4);
    CHECK(pool.spin_us() == spin);
    for (int64_t n : {0, 1, 2, 3, 7, 64, 1000, 100003})
      for (int threads : {1, 2, 3, 4, 9}) {
        INFO("spin " << spin << " n " << n << " threads " << threads);
        check_once(pool, n, threads);
      }
  }
}

TEST_CASE("thread pool: thread slots are unique among running chunks and below max_threads") {
  ThreadPool pool(3, 0);
  ThreadPoolScope scope(pool);
  std::vector<std::atomic<int>> in_use(3);
  for (auto& u : in_use) u = 0;
  std::atomic<bool> clash{false}, out_of_range{false};
  parallel_for_each_item(500, 3, [&](int64_t, int thread) {
    if (thread < 0 || thread >= 3) {
      out_of_range = true;
      return;
    }
    if (in_use[thread].fetch_add(1) != 0) clash = true;
    for (volatile int k = 0; k < 2000; ++k) {
    }
    in_use[thread].fetch_sub(1);
  });
  CHECK_FALSE(clash);
  CHECK_FALSE(out_of_range);
}

TEST_CASE("thread pool: chunks of a given grain, nested loops run inline") {
  ThreadPool pool(2, 10);
  ThreadPoolScope scope(pool);
  std::atomic<int64_t> total{0};
  std::atomic<bool> bad_chunk{false};
  parallel_chunks(1000, 2, 128, [&](int64_t begin, int64_t end, int) {
    if (begin % 128 != 0 || end - begin > 128) bad_chunk = true;
    // A nested loop: must not deadlock, and must still cover its range.
    parallel_for(end - begin, 2, [&](int64_t) { total++; });
  });
  CHECK_FALSE(bad_chunk);
  CHECK(total == 1000);
}

TEST_CASE("thread pool: an exception in a chunk reaches the caller, and the pool goes on") {
  ThreadPool pool(2, 0);
  ThreadPoolScope scope(pool);
  CHECK_THROWS_WITH(parallel_for(100, 2,
                                 [](int64_t i) {
                                   if (i == 77) throw std::runtime_error("chunk 77 failed");
                                 }),
                    "chunk 77 failed");
  check_once(pool, 1000, 2);
}

TEST_CASE("thread pool: 20000 short jobs with sleeping and with spinning workers") {
  for (int spin : {0, 1000}) {
    ThreadPool pool(2, spin);
    ThreadPoolScope scope(pool);
    int64_t sum = 0;
    std::vector<int64_t> part(2);
    for (int job = 0; job < 20000; ++job) {
      part[0] = part[1] = 0;
      parallel_for_each_item(2, 2, [&](int64_t i, int) { part[static_cast<size_t>(i)] = i + 1; });
      sum += part[0] + part[1];
    }
    INFO("spin " << spin);
    CHECK(sum == 3 * 20000);
  }
}

TEST_CASE("thread pool: two callers at once share a pool (the second runs alone)") {
  ThreadPool pool(2, 20);
  std::atomic<int> failures{0};
  auto caller = [&] {
    ThreadPoolScope scope(pool);
    for (int round = 0; round < 300; ++round) {
      std::vector<int> seen(257, 0);
      parallel_for(257, 2, [&](int64_t i) { seen[static_cast<size_t>(i)]++; });
      for (int s : seen)
        if (s != 1) failures++;
    }
  };
  std::thread a(caller), b(caller);
  a.join();
  b.join();
  CHECK(failures == 0);
}

TEST_CASE("shared_thread_pool: one pool per (threads, spin) while held; scopes nest") {
  auto a = shared_thread_pool(2, 30), b = shared_thread_pool(2, 30), c = shared_thread_pool(2, 0);
  CHECK(a == b);
  CHECK(a != c);
  CHECK(shared_thread_pool(0)->threads() >= 1);
  ThreadPool& outside = current_thread_pool();
  {
    ThreadPoolScope s1(*a);
    CHECK(&current_thread_pool() == a.get());
    {
      ThreadPoolScope s2(*c);
      CHECK(&current_thread_pool() == c.get());
    }
    CHECK(&current_thread_pool() == a.get());
  }
  CHECK(&current_thread_pool() == &outside);
}

TEST_CASE("Session: the spin budget changes nothing in the results; a negative one is refused") {
  mopt::test::GraphBuilder b(5);
  int x = b.input("image", {1, 9, 14, 16});
  b.output(b.conv("conv", b.conv("stem", x, 24, 3, 2), 32, 3, 1));
  const std::string path = std::string(MOPT_BINARY_DIR) + "/thread_pool_session.mopt";
  format::save_graph(b.graph, path);
  auto model = Model::load(path);
  std::vector<float> input(9 * 14 * 16);
  for (size_t i = 0; i < input.size(); ++i) input[i] = float(i % 17) * 0.1f - 0.8f;
  std::vector<std::vector<float>> outputs;
  for (int spin : {0, 1000}) {
    SessionOptions so;
    so.num_threads = 2;
    so.spin_us = spin;
    Session s(model, so);
    s.set_input("image", input.data(), input.size());
    s.run();
    const TensorView y = s.output("conv");
    const float* p = static_cast<const float*>(y.data);
    outputs.emplace_back(p, p + y.num_elements());
  }
  CHECK(outputs[0] == outputs[1]);
  SessionOptions bad;
  bad.spin_us = -1;
  CHECK_THROWS_WITH(Session(model, bad), Catch::Contains("spin_us"));
}
