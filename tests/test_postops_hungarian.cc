// The Hungarian solver against brute force on random matrices.
#include <algorithm>
#include <catch2/catch.hpp>
#include <functional>
#include <random>
#include <vector>

#include "mopt/error.h"
#include "mopt/postops.h"

namespace {

// Minimum cost over all ways to assign min(rows, cols) rows to distinct columns.
double brute_force(const std::vector<double>& cost, int rows, int cols) {
  double best = 1e300;
  std::vector<char> used(cols, 0);
  std::function<void(int, int, double)> go = [&](int r, int left, double acc) {
    if (left == 0) {
      best = std::min(best, acc);
      return;
    }
    if (rows - r < left) return;
    if (rows - r > left) go(r + 1, left, acc);  // leave row r unassigned
    for (int c = 0; c < cols; ++c) {
      if (used[c]) continue;
      used[c] = 1;
      go(r + 1, left - 1, acc + cost[size_t(r) * cols + c]);
      used[c] = 0;
    }
  };
  go(0, std::min(rows, cols), 0.0);
  return best;
}

}  // namespace

TEST_CASE("hungarian equals brute force on random matrices") {
  std::mt19937 rng(12345);
  std::uniform_real_distribution<double> uni(0.0, 10.0);
  std::uniform_int_distribution<int> small(0, 3);
  for (int trial = 0; trial < 600; ++trial) {
    const int rows = 1 + trial % 6, cols = 1 + (trial / 6) % 6;
    std::vector<double> cost(size_t(rows) * cols);
    // Every third matrix uses small integers, so there are many ties.
    for (double& c : cost) c = trial % 3 == 0 ? small(rng) : uni(rng);
    const std::vector<int> match = mopt::hungarian(cost, rows, cols);
    REQUIRE(match.size() == size_t(rows));
    std::vector<char> used(cols, 0);
    int assigned = 0;
    double total = 0;
    for (int r = 0; r < rows; ++r) {
      if (match[r] < 0) continue;
      REQUIRE(match[r] < cols);
      REQUIRE_FALSE(used[match[r]]);
      used[match[r]] = 1;
      ++assigned;
      total += cost[size_t(r) * cols + match[r]];
    }
    INFO("trial " << trial << " " << rows << "x" << cols);
    CHECK(assigned == std::min(rows, cols));
    CHECK(total == Approx(brute_force(cost, rows, cols)).margin(1e-9));
  }
}

TEST_CASE("hungarian: a case where greedy is wrong, empty and bad matrices") {
  // Greedy takes (0,0)=1 and then (1,1)=10: 11. The optimum is (0,1)+(1,0) = 2+3 = 5.
  const std::vector<int> m = mopt::hungarian({1, 2, 3, 10}, 2, 2);
  CHECK(m == std::vector<int>{1, 0});
  CHECK(mopt::hungarian({}, 0, 3).empty());
  CHECK(mopt::hungarian({}, 2, 0) == std::vector<int>{-1, -1});
  CHECK_THROWS_AS(mopt::hungarian({1, 2, 3}, 2, 2), mopt::Error);
  CHECK_THROWS_AS(mopt::hungarian({1, std::numeric_limits<double>::infinity()}, 1, 2), mopt::Error);
}
