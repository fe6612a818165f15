// A loaded, verified, optimised and planned graph. Immutable: share one Model between threads and
// give each thread its own Session.
#pragma once

#include <cstdint>
#include <map>
#include <memory>
#include <string>
#include <variant>
#include <vector>

#include "mopt/tensor.h"

namespace mopt {

enum class Modality { Camera, Lidar };
enum class ChannelOrder { RGB, BGR, Lidar5 };

// How a LiDAR scan becomes the graph's range image (graph metadata; docs/lidar.md): pixel
// column from the azimuth, row from the elevation between fov_down and fov_up (degrees).
struct RangeProjectionInfo {
  int height = 64;
  int width = 2048;
  float fov_up_deg = 3.0f;
  float fov_down_deg = -25.0f;
};

struct InputInfo {
  std::string name;
  std::vector<int64_t> shape;  // NHWC, padded size
  ChannelOrder channel_order = ChannelOrder::RGB;
  std::vector<float> mean, std;    // per channel, on the 0..255 scale for images
  int image_h = 0, image_w = 0;    // unpadded size the graph was built for
  RangeProjectionInfo projection;  // LiDAR graphs (channel order Lidar5) only
};

struct OutputInfo {
  std::string name;
  DType dtype = DType::F32;
  std::vector<int64_t> shape;  // maximum shape
  int variable_dim = -1;       // dimension whose extent is only known after a run, or -1
};

struct ClassInfo {
  std::string name;
  bool is_thing = false;
  uint8_t r = 0, g = 0, b = 0;
};

using ParamValue = std::variant<double, int64_t, std::string>;

struct ModelInfo {
  std::string path;
  std::string name;
  Modality modality = Modality::Camera;
  std::vector<InputInfo> inputs;
  std::vector<OutputInfo> outputs;
  std::vector<ClassInfo> classes;
  std::map<std::string, ParamValue> params;  // post-op parameters (u_s, u_p, u_a, N_T, ...)

  int num_stuff() const;
  int num_thing() const;
  double param_or(const std::string& key, double fallback) const;
};

struct LoadOptions {
  bool optimize = true;  // run the graph passes (BN folding, activation and residual fusion)
  bool reference_kernels = false;  // use the plain reference kernels (the test oracle)
  std::string isa;  // "", "scalar", "avx2", "avx512": cap the kernel ISA ("" = best, or MOPT_ISA)
  // Run the dense stride-1 3x3 convs (RPN, regular FPN, mask head) by Winograd F(4x4, 3x3): about
  // 3x faster there, and off the direct sum by rounding (up to 1.2e-5 of max |y| at 256 input
  // channels in the tests, against 4e-7 direct). false: the direct kernels.
  bool winograd = true;
  // Check every constant buffer's CRC-32 (Buffer.crc32) against its bytes; a mismatch is an error
  // naming the tensor. Buffers without a checksum (older files) load unverified either way.
  bool verify_weights = true;
};

struct ModelState;  // internal (exec/model_state.h)

class Model {
 public:
  // Memory-maps `path`, verifies and validates it, infers shapes, optimises and plans. Throws
  // mopt::Error naming the file, node and problem.
  static std::shared_ptr<const Model> load(const std::string& path,
                                           const LoadOptions& options = {});
  // Same, from bytes in memory (copied). `name` is used in error messages.
  static std::shared_ptr<const Model> load_from_memory(const void* data, size_t size,
                                                       const std::string& name,
                                                       const LoadOptions& options = {});
  ~Model();

  const ModelInfo& info() const;
  // Planned arena bytes, and the sum of all activation bytes without sharing.
  size_t arena_bytes() const;
  size_t activation_bytes() const;

 private:
  Model();
  // The internal state, for the runtime's own code (declared in exec/model_state.h).
  friend const ModelState& model_state(const Model& model);
  friend ModelState& model_state(Model& model);
  std::unique_ptr<ModelState> state_;
};

}  // namespace mopt
