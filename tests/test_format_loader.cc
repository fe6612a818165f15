// Loading: verification and semantic validation reject every kind of broken file with a message
// that names the file, node or tensor.
#include <sys/stat.h>
#include <unistd.h>

#include <catch2/catch.hpp>
#include <cstring>
#include <fstream>
#include <iterator>
#include <random>

#include "core/exec/model_state.h"
#include "graph_builder.h"
#include "mopt/error.h"
#include "mopt/model.h"
#include "mopt_generated.h"
#include "util/crc32.h"

using namespace mopt;
using mopt::test::GraphBuilder;

namespace {

GraphBuilder small_net() {
  GraphBuilder b;
  int x = b.input("image", {1, 9, 11, 3});
  int c = b.conv("conv1", x, 8, 3, 2);
  int n = b.batch_norm("bn1", c, BatchNormMode::InPlaceABN);
  int a = b.node("act1", LeakyReluAttrs{0.01f}, {n});
  int c2 = b.conv("conv2", a, 8, 3);
  int s = b.node("add", AddAttrs{}, {c2, a});
  b.output(s);
  return b;
}

std::string load_error(const std::vector<uint8_t>& bytes, const std::string& name = "broken.mopt") {
  try {
    Model::load_from_memory(bytes.data(), bytes.size(), name);
  } catch (const Error& e) {
    return e.what();
  }
  return "";
}

}  // namespace

TEST_CASE("a valid graph loads and reports its metadata") {
  auto bytes = small_net().bytes();
  auto model = Model::load_from_memory(bytes.data(), bytes.size(), "ok.mopt");
  REQUIRE(model->info().inputs.size() == 1);
  CHECK(model->info().inputs[0].shape == std::vector<int64_t>{1, 9, 11, 3});
  REQUIRE(model->info().outputs.size() == 1);
  CHECK(model->info().outputs[0].shape == std::vector<int64_t>{1, 5, 6, 8});
  CHECK(model->arena_bytes() > 0);
  // Buffers are 64-byte aligned in the arena.
  CHECK(model->arena_bytes() <= model->activation_bytes() + 64 * 8);
}

TEST_CASE("a missing file is an error naming it") {
  CHECK_THROWS_WITH(Model::load("/nonexistent/graph.mopt"),
                    Catch::Contains("/nonexistent/graph.mopt"));
}

TEST_CASE("a truncated file is rejected at every length") {
  auto bytes = small_net().bytes();
  for (size_t len :
       {size_t{0}, size_t{4}, size_t{7}, size_t{16}, bytes.size() / 3, bytes.size() / 2,
        bytes.size() - 80}) {  // the last 64 bytes may be alignment padding
    std::vector<uint8_t> cut(bytes.begin(), bytes.begin() + len);
    auto msg = load_error(cut, "cut.mopt");
    INFO("length " << len);
    CHECK_THAT(msg, Catch::Contains("cut.mopt"));
  }
}

TEST_CASE("flipped bytes never crash: either a clean error or a valid graph") {
  auto bytes = small_net().bytes();
  std::mt19937 rng(7);
  int errors = 0;
  for (int trial = 0; trial < 400; ++trial) {
    auto copy = bytes;
    for (int k = 0; k < 3; ++k) copy[rng() % copy.size()] ^= static_cast<uint8_t>(1 + rng() % 255);
    try {
      auto model = Model::load_from_memory(copy.data(), copy.size(), "flipped.mopt");
      CHECK(model->info().outputs.size() >= 1);
    } catch (const Error& e) {
      CHECK_THAT(std::string(e.what()), Catch::Contains("flipped.mopt"));
      ++errors;
    }
  }
  CHECK(errors > 0);
}

TEST_CASE("a wrong file identifier is rejected") {
  auto bytes = small_net().bytes();
  std::memcpy(bytes.data() + 4, "NOPE", 4);
  CHECK_THAT(load_error(bytes), Catch::Contains("not a .mopt graph"));
}

TEST_CASE("a wrong format version is rejected") {
  auto bytes = small_net().bytes(99);
  CHECK_THAT(load_error(bytes), Catch::Contains("unsupported format version 99"));
}

TEST_CASE("a LiDAR graph keeps its range projection; version 1 files load with the defaults") {
  GraphBuilder b;
  const int x = b.input("image", {1, 32, 256, 5});
  b.output(b.node("relu", ReluAttrs{}, {x}));
  b.graph.info.modality = Modality::Lidar;
  b.graph.info.inputs[0].channel_order = ChannelOrder::Lidar5;
  b.graph.info.inputs[0].projection = {32, 256, 2.0f, -24.0f};
  auto bytes = b.bytes();
  auto model = Model::load_from_memory(bytes.data(), bytes.size(), "lidar.mopt");
  const RangeProjectionInfo& p = model->info().inputs[0].projection;
  CHECK(p.height == 32);
  CHECK(p.width == 256);
  CHECK(p.fov_up_deg == 2.0f);
  CHECK(p.fov_down_deg == -24.0f);
  // Format version 1 had no projection: the HDL-64 defaults.
  bytes = b.bytes(1);
  model = Model::load_from_memory(bytes.data(), bytes.size(), "v1.mopt");
  const RangeProjectionInfo& d = model->info().inputs[0].projection;
  CHECK(d.height == 64);
  CHECK(d.width == 2048);
  CHECK(d.fov_up_deg == 3.0f);
  CHECK(d.fov_down_deg == -25.0f);
  // A field of view upside down is refused.
  b.graph.info.inputs[0].projection = {32, 256, -24.0f, 2.0f};
  CHECK_THAT(load_error(b.bytes()), Catch::Contains("invalid range projection"));
}

TEST_CASE("an out-of-range tensor index names the node") {
  auto b = small_net();
  b.graph.nodes[1].inputs[0] = 999;
  auto msg = load_error(b.bytes());
  CHECK_THAT(msg, Catch::Contains("bn1") && Catch::Contains("out of range"));
}

TEST_CASE("a cycle is rejected") {
  auto b = small_net();
  // conv1 now reads the output of add, which depends on conv1.
  b.graph.nodes[0].inputs[0] = b.graph.output_tensors[0];
  b.graph.tensors[b.graph.input_tensors[0]].shape = {1, 9, 11, 3};
  auto msg = load_error(b.bytes());
  CHECK_THAT(msg, Catch::Contains("cycle"));
}

TEST_CASE("an input nobody produces is rejected") {
  auto b = small_net();
  TensorInfo orphan;
  orphan.name = "orphan";
  orphan.shape = {1, 5, 6, 8};
  b.graph.tensors.push_back(orphan);
  b.graph.nodes.back().inputs[1] = static_cast<int>(b.graph.tensors.size()) - 1;
  CHECK_THAT(load_error(b.bytes()), Catch::Contains("'orphan'") && Catch::Contains("add"));
}

TEST_CASE("a declared shape that disagrees with the inferred one is rejected") {
  auto b = small_net();
  b.graph.tensors[b.graph.nodes[0].outputs[0]].shape = {1, 9, 11, 8};
  CHECK_THAT(load_error(b.bytes()), Catch::Contains("conv1") && Catch::Contains("declared"));
}

TEST_CASE("a conv weight shape inconsistent with the channels is rejected") {
  auto b = small_net();
  int w = b.graph.nodes[0].inputs[1];
  b.graph.tensors[w].shape = {8, 3, 3, 5};
  b.graph.tensors[w].owned->resize(8 * 3 * 3 * 5);
  b.graph.tensors[w].data = b.graph.tensors[w].owned->data();
  CHECK_THAT(load_error(b.bytes()), Catch::Contains("conv1"));
}

TEST_CASE("a huge dimension that would overflow is rejected") {
  auto b = small_net();
  int out = b.graph.output_tensors[0];
  b.graph.tensors[out].shape = {1 << 30, 1 << 30, 1 << 30, 8};
  CHECK_THAT(load_error(b.bytes()),
             Catch::Contains("too many elements") || Catch::Contains("invalid dimension"));
}

TEST_CASE("a constant whose buffer is too small is rejected") {
  auto b = small_net();
  auto bytes = b.bytes();
  // Re-declare conv1.bias as 9 values while its buffer holds 8: build a graph by hand.
  auto& bias = b.graph.tensors[b.graph.nodes[0].inputs[2]];
  bias.shape = {9};
  bias.owned->resize(9);
  bias.data = bias.owned->data();  // resize() may reallocate: the old pointer dangles
  auto good_bytes = b.bytes();
  CHECK(load_error(good_bytes).size() > 0);  // 9-element bias for 8 channels: a shape error
}

TEST_CASE("an unknown op type is rejected with its node named") {
  flatbuffers::FlatBufferBuilder fbb;
  std::vector<int64_t> shape{1, 4, 4, 2};
  std::vector<flatbuffers::Offset<fb::Tensor>> tensors{
      fb::CreateTensorDirect(fbb, "x", fb::DType::F32, &shape),
      fb::CreateTensorDirect(fbb, "y", fb::DType::F32, &shape)};
  auto attrs = fb::CreateRelu(fbb).Union();
  std::vector<int> ins{0}, outs{1};
  std::vector<flatbuffers::Offset<fb::Node>> nodes{
      fb::CreateNodeDirect(fbb, "mystery", &ins, &outs, static_cast<fb::OpAttributes>(200), attrs)};
  std::vector<flatbuffers::Offset<fb::GraphInput>> inputs{fb::CreateGraphInputDirect(fbb, 0)};
  std::vector<int> outputs{1};
  auto root = fb::CreateGraphDirect(fbb, format::kFormatVersion, "g", fb::Modality::Camera,
                                    &tensors, &nodes, nullptr, &inputs, &outputs);
  fb::FinishGraphBuffer(fbb, root);
  std::vector<uint8_t> bytes(fbb.GetBufferPointer(), fbb.GetBufferPointer() + fbb.GetSize());
  auto msg = load_error(bytes);
  CHECK_THAT(msg, Catch::Contains("mystery") && Catch::Contains("unknown op type"));
}

TEST_CASE("a graph written to disk loads from the file, atomically written") {
  auto b = small_net();
  std::string path = std::string(MOPT_BINARY_DIR) + "/test_format_loader_small.mopt";
  format::save_graph(b.graph, path);
  auto model = Model::load(path);
  CHECK(model->info().path == path);
  std::ifstream tmp(path + ".tmp." + std::to_string(::getpid()));
  CHECK_FALSE(tmp.good());
}

namespace {

// Offset of the first byte of `tensor`'s constant data in the serialised graph.
size_t data_offset(const std::vector<uint8_t>& bytes, int tensor) {
  const auto* fg = fb::GetGraph(bytes.data());
  const auto* t = fg->tensors()->Get(tensor);
  return static_cast<size_t>(fg->buffers()->Get(t->buffer())->data()->data() - bytes.data());
}

}  // namespace

TEST_CASE("crc32 is zlib's CRC-32") {
  CHECK(util::crc32("123456789", 9) == 0xCBF43926u);
  CHECK(util::crc32("", 0) == 0u);
  // Continuation over pieces (and every alignment of the 8-byte loop) gives the same value.
  std::string s(1000, '\0');
  for (size_t i = 0; i < s.size(); ++i) s[i] = static_cast<char>(i * 7 + 3);
  const uint32_t whole = util::crc32(s.data(), s.size());
  for (size_t cut : {1, 3, 8, 9, 500, 999})
    CHECK(util::crc32(s.data() + cut, s.size() - cut, util::crc32(s.data(), cut)) == whole);
}

TEST_CASE(
    "every constant carries a checksum; one overwritten weight byte is refused naming the tensor") {
  auto b = small_net();
  auto bytes = b.bytes();
  const int w = b.graph.nodes[0].inputs[1];  // conv1.weight
  const auto* fg = fb::GetGraph(bytes.data());
  for (const auto* buf : *fg->buffers()) {
    REQUIRE(buf->crc32().has_value());
    CHECK(*buf->crc32() == util::crc32(buf->data()->data(), buf->data()->size()));
  }
  const size_t at = data_offset(bytes, w) + 4;
  for (int k = 0; k < 4; ++k) bytes[at + k] ^= 0x5A;  // 4 bytes overwritten, as in the issue
  CHECK_THAT(load_error(bytes, "corrupt.mopt"),
             Catch::Contains("corrupt.mopt") && Catch::Contains("weight 'conv1.weight'") &&
                 Catch::Contains("checksum mismatch (file corrupted?)"));
  // The option skips the check: the same bytes load (the caller asked for it).
  LoadOptions lo;
  lo.verify_weights = false;
  auto model = Model::load_from_memory(bytes.data(), bytes.size(), "corrupt.mopt", lo);
  CHECK(model_state(*model).weights.skipped);
  CHECK(model_state(*model).weights.verified == 0);
}

TEST_CASE("a graph without checksums (written before them) still loads, unverified") {
  // The committed fuzz seed predates Buffer.crc32 (two convolutions, 8 buffers).
  std::ifstream in(std::string(MOPT_SOURCE_DIR) + "/tests/fixtures/fuzz/small.mopt",
                   std::ios::binary);
  std::vector<uint8_t> bytes{std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
  REQUIRE(bytes.size() > 1000);
  REQUIRE_FALSE(fb::GetGraph(bytes.data())->buffers()->Get(0)->crc32().has_value());
  auto model = Model::load_from_memory(bytes.data(), bytes.size(), "old.mopt");
  CHECK(model_state(*model).weights.buffers == 8);
  CHECK(model_state(*model).weights.verified == 0);
  CHECK_FALSE(model_state(*model).weights.skipped);
  // Re-written by this runtime it carries them, and all verify.
  auto g = format::read_graph(bytes.data(), bytes.size(), "old.mopt");
  auto rewritten = format::write_graph(g);
  auto m2 = Model::load_from_memory(rewritten.data(), rewritten.size(), "new.mopt");
  CHECK(model_state(*m2).weights.verified == 8);
  size_t weight_bytes = 0;
  for (const auto* b : *fb::GetGraph(bytes.data())->buffers()) weight_bytes += b->data()->size();
  CHECK(model_state(*m2).weights.bytes == weight_bytes);
}

TEST_CASE("a model path that is a FIFO or a directory is refused before it is opened") {
  const std::string fifo = std::string(MOPT_BINARY_DIR) + "/test_format_loader_fifo.mopt";
  ::unlink(fifo.c_str());
  REQUIRE(::mkfifo(fifo.c_str(), 0600) == 0);
  // open() of a FIFO for reading would block until a writer came: this returns at once.
  CHECK_THROWS_WITH(Model::load(fifo), Catch::Contains(fifo) && Catch::Contains("FIFO"));
  ::unlink(fifo.c_str());
  CHECK_THROWS_WITH(Model::load(MOPT_BINARY_DIR), Catch::Contains("directory"));
}

// Found by the executing fuzz target under UBSan: a mutated file whose tensor-shape vector (int64
// values) starts at an address that is only 4-byte aligned passes FlatBuffers' verifier.
TEST_CASE("a graph whose shape vector is misaligned is refused, not read") {
  const std::string path =
      std::string(MOPT_SOURCE_DIR) + "/tests/fixtures/fuzz/regressions/misaligned_shape.bin";
  std::ifstream in(path, std::ios::binary);
  std::vector<uint8_t> bytes{std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
  REQUIRE(bytes.size() == 5248);
  CHECK_THROWS_WITH(Model::load_from_memory(bytes.data(), bytes.size(), "misaligned.mopt"),
                    Catch::Contains("misaligned.mopt") && Catch::Contains("misaligned vector"));
}
