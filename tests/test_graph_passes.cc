// Each graph pass rewrites what it should and leaves the graph's outputs unchanged within 1e-5
// relative.
#include <catch2/catch.hpp>
#include <cmath>

#include "core/format/loader.h"
#include "core/graph/passes/passes.h"
#include "core/graph/validate.h"
#include "graph_builder.h"
#include "mopt/model.h"
#include "mopt/session.h"

using namespace mopt;
using mopt::test::GraphBuilder;

namespace {

// EfficientNet-like: conv -> iABN -> LeakyReLU, depthwise -> BN(relu fused) , pointwise -> BN -> +
// skip.
GraphBuilder block_net() {
  GraphBuilder b(3);
  int x = b.input("image", {1, 13, 17, 16});
  int c1 = b.conv("expand", x, 32, 1);
  int n1 = b.batch_norm("expand.bn", c1, BatchNormMode::InPlaceABN);
  int a1 = b.node("expand.act", LeakyReluAttrs{0.01f}, {n1});
  int c2 = b.conv("dw", a1, 32, 3, 1, 32);
  int n2 = b.batch_norm("dw.bn", c2, BatchNormMode::Plain, {Activation::Relu, 0});
  int c3 = b.conv("project", n2, 16, 1);
  int n3 = b.batch_norm("project.bn", c3, BatchNormMode::InPlaceABN);
  int s = b.node("skip", AddAttrs{}, {x, n3});
  int c4 = b.conv("head", s, 8, 3, 2);
  int a4 = b.node("head.act", SigmoidAttrs{}, {c4});
  b.output(a4);
  b.output(s);
  return b;
}

std::vector<float> run_graph(const Graph& g, bool optimize, const std::string& output) {
  auto bytes = format::write_graph(g);
  LoadOptions o;
  o.optimize = optimize;
  auto model = Model::load_from_memory(bytes.data(), bytes.size(), "passes.mopt", o);
  Session s(model);
  auto in = s.input("image");
  std::vector<float> data(in.num_elements());
  for (size_t i = 0; i < data.size(); ++i) data[i] = std::sin(0.37f * i);
  s.set_input("image", data.data(), data.size());
  s.run();
  auto out = s.output(output);
  return std::vector<float>(out.f32(), out.f32() + out.num_elements());
}

double rel_diff(const std::vector<float>& a, const std::vector<float>& b) {
  double d = 0, m = 1e-6;
  for (size_t i = 0; i < a.size(); ++i) {
    d = std::max(d, static_cast<double>(std::fabs(a[i] - b[i])));
    m = std::max(m, static_cast<double>(std::fabs(b[i])));
  }
  return d / m;
}

Graph validated(GraphBuilder& b) {
  auto bytes = b.bytes();
  Graph g = format::read_graph(bytes.data(), bytes.size(), "g");
  // Constants point into `bytes`; give them their own storage so the graph outlives it.
  for (auto& t : g.tensors)
    if (t.is_constant()) {
      t.owned = std::make_shared<std::vector<float>>(t.f32(), t.f32() + t.num_elements());
      t.data = t.owned->data();
    }
  validate_graph(g);
  return g;
}

}  // namespace

TEST_CASE("fold_batch_norm folds each conv->BN pair and keeps the outputs") {
  auto b = block_net();
  Graph g = validated(b);
  Graph folded = g;
  CHECK(fold_batch_norm(folded) == 3);
  check_shapes(folded);
  for (const auto& n : folded.nodes) CHECK(n.op != OpType::BatchNorm);
  CHECK(folded.find_tensor("expand.bn") >= 0);
  CHECK(rel_diff(run_graph(folded, false, "head.act"), run_graph(g, false, "head.act")) < 1e-5);
}

TEST_CASE("fuse_activation moves activations into their producer") {
  auto b = block_net();
  Graph g = validated(b);
  Graph fused = g;
  fold_batch_norm(fused);
  CHECK(fuse_activation(fused) == 2);  // expand.act and head.act
  check_shapes(fused);
  for (const auto& n : fused.nodes) {
    CHECK(n.op != OpType::LeakyRelu);
    CHECK(n.op != OpType::Sigmoid);
  }
  CHECK(rel_diff(run_graph(fused, false, "head.act"), run_graph(g, false, "head.act")) < 1e-5);
}

TEST_CASE("fuse_residual turns conv + add into a conv with a residual input") {
  auto b = block_net();
  Graph g = validated(b);
  Graph fused = g;
  fold_batch_norm(fused);
  CHECK(fuse_residual(fused) == 1);
  check_shapes(fused);
  for (const auto& n : fused.nodes) CHECK(n.op != OpType::Add);
  CHECK(rel_diff(run_graph(fused, false, "skip"), run_graph(g, false, "skip")) < 1e-5);
  CHECK(rel_diff(run_graph(fused, false, "head.act"), run_graph(g, false, "head.act")) < 1e-5);
}

TEST_CASE("the full pipeline of passes matches the unoptimised graph") {
  auto b = block_net();
  Graph g = validated(b);
  auto opt = run_graph(g, true, "head.act");
  auto ref = run_graph(g, false, "head.act");
  CHECK(rel_diff(opt, ref) < 1e-5);
  Graph optimized = g;
  optimize_graph(optimized);
  CHECK(optimized.nodes.size() == 4);  // expand, dw, project(+skip), head
}

TEST_CASE("a pass does not fuse through a tensor that is a graph output") {
  GraphBuilder b(5);
  int x = b.input("image", {1, 5, 5, 4});
  int c = b.conv("conv", x, 4, 3);
  int a = b.node("relu", ReluAttrs{}, {c});
  b.output(c);
  b.output(a);
  Graph g = validated(b);
  CHECK(fuse_activation(g) == 0);
}
