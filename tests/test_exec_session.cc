// Sessions: the memory plan, named inputs and outputs, and two sessions on one model in two
// threads.
#include <catch2/catch.hpp>
#include <cmath>
#include <thread>

#include "core/exec/model_state.h"
#include "core/exec/planner.h"
#include "graph_builder.h"
#include "mopt/error.h"
#include "mopt/model.h"
#include "mopt/session.h"

using namespace mopt;
using mopt::test::GraphBuilder;

namespace {

std::vector<uint8_t> chain_net() {
  GraphBuilder b(11);
  int x = b.input("image", {1, 32, 40, 8});
  int t = x;
  for (int i = 0; i < 6; ++i) {
    t = b.conv("conv" + std::to_string(i), t, 8, 3, 1, 1, 1, {-1, -1, -1, -1},
               {Activation::LeakyRelu, 0.01f});
    t = b.node("relu" + std::to_string(i), ReluAttrs{}, {t});
  }
  b.output(t);
  return b.bytes();
}

std::vector<float> fill_and_run(Session& s, float phase) {
  auto in = s.input("image");
  float* d = s.input_data("image");
  for (int64_t i = 0; i < in.num_elements(); ++i) d[i] = std::cos(phase + 0.01f * i);
  s.run();
  auto out = s.output(s.model().info().outputs[0].name);
  return std::vector<float>(out.f32(), out.f32() + out.num_elements());
}

}  // namespace

TEST_CASE("the arena reuses memory across a chain of layers") {
  auto bytes = chain_net();
  auto model =
      Model::load_from_memory(bytes.data(), bytes.size(), "chain.mopt", {false, false, ""});
  // 13 activations of 40 KB each; a chain needs at most about 3 live at once.
  CHECK(model->activation_bytes() == 13u * 32 * 40 * 8 * 4);
  CHECK(model->arena_bytes() <= 3u * 32 * 40 * 8 * 4 + 3 * 64);
  CHECK(model_state(*model).plan.in_place > 0);  // the ReLUs write in place
}

TEST_CASE("planned buffers never overlap while both are alive") {
  auto bytes = chain_net();
  auto model =
      Model::load_from_memory(bytes.data(), bytes.size(), "chain.mopt", {false, false, ""});
  const auto& g = model_state(*model).graph;
  const auto& plan = model_state(*model).plan;
  // Check pairwise: tensors read or written by the same node must not overlap unless in place.
  for (size_t i = 0; i < g.nodes.size(); ++i) {
    const auto& n = g.nodes[i];
    for (int a : n.inputs)
      for (int o : n.outputs) {
        if (a < 0 || g.tensors[a].is_constant()) continue;
        bool in_place = plan.offsets[a] == plan.offsets[o];
        if (in_place) {
          CHECK(n.op == OpType::Relu);
          continue;
        }
        size_t a0 = plan.offsets[a], a1 = a0 + g.tensors[a].num_bytes();
        size_t o0 = plan.offsets[o], o1 = o0 + g.tensors[o].num_bytes();
        CHECK((a1 <= o0 || o1 <= a0));
      }
  }
}

// With kernel threads on too (each session's OpenMP team inside its own std::thread): the case
// scripts/sanitize.sh runs under ThreadSanitizer.
TEST_CASE("two sessions on one model in two threads give the results of one session") {
  auto bytes = chain_net();
  auto model = Model::load_from_memory(bytes.data(), bytes.size(), "chain.mopt");
  for (int kernel_threads : {1, 2}) {
    INFO(kernel_threads << " kernel threads per session");
    Session single(model, {kernel_threads});
    auto expect_a = fill_and_run(single, 0.1f);
    auto expect_b = fill_and_run(single, 2.3f);
    std::vector<float> got_a, got_b;
    std::thread ta([&] {
      Session s(model, {kernel_threads});
      for (int i = 0; i < 20; ++i) got_a = fill_and_run(s, 0.1f);
    });
    std::thread tb([&] {
      Session s(model, {kernel_threads});
      for (int i = 0; i < 20; ++i) got_b = fill_and_run(s, 2.3f);
    });
    ta.join();
    tb.join();
    CHECK(got_a == expect_a);
    CHECK(got_b == expect_b);
    CHECK(expect_a != expect_b);
  }
}

TEST_CASE("unknown input and output names are errors that name them") {
  auto bytes = chain_net();
  auto model = Model::load_from_memory(bytes.data(), bytes.size(), "chain.mopt");
  Session s(model);
  CHECK_THROWS_WITH(s.input_data("nope"), Catch::Contains("'nope'"));
  CHECK_THROWS_WITH(s.output("conv0"), Catch::Contains("not a graph output"));
  std::vector<float> wrong(5);
  CHECK_THROWS_WITH(s.set_input("image", wrong.data(), wrong.size()), Catch::Contains("takes"));
}

TEST_CASE("a profiled run records every node with its FLOPs") {
  auto bytes = chain_net();
  auto model = Model::load_from_memory(bytes.data(), bytes.size(), "chain.mopt");
  Session s(model);
  std::vector<NodeProfile> profile;
  s.run(&profile);
  REQUIRE(profile.size() == model_state(*model).graph.nodes.size());
  for (const auto& p : profile) {
    CHECK(p.ms >= 0);
    CHECK(p.bytes > 0);
  }
  // 3x3 conv 8->8 on 32x40: 2 * 9 * 8 * 8 * 32 * 40 FLOPs.
  CHECK(profile[0].flops == Approx(2.0 * 9 * 8 * 8 * 32 * 40));
}
