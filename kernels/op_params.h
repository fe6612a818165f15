// Parameters of the kernels, one struct per op: what the graph's attributes hold and what the
// reference and fast kernels take. Neutral: no graph types, so kernels/ stands below runtime/src.
#pragma once

#include <cstdint>
#include <vector>

namespace mopt {

enum class Activation : uint8_t { None = 0, Relu = 1, LeakyRelu = 2, Sigmoid = 3 };

struct FusedActivation {
  Activation kind = Activation::None;
  float leaky_slope = 0.01f;
};

// Aligned = torchvision (half-pixel RoIAlign); LegacyPlusOne = mmdetection v1 (+1 widths);
// TorchUnaligned = torchvision with roi_align(aligned=False). graphs/README.md gives the rules.
enum class BoxConvention : uint8_t { Aligned = 0, LegacyPlusOne = 1, TorchUnaligned = 2 };

struct Padding {
  int top = 0, left = 0, bottom = 0, right = 0;
};

struct Conv2dAttrs {
  int stride_h = 1, stride_w = 1, dilation_h = 1, dilation_w = 1;
  Padding pad;
  int groups = 1;
  FusedActivation act;
};
struct ConvTranspose2dAttrs {
  int stride_h = 2, stride_w = 2;
  Padding pad;  // cropped from the full output, like PyTorch's padding
  FusedActivation act;
};
enum class BatchNormMode : uint8_t { Plain = 0, InPlaceABN = 1 };
struct BatchNormAttrs {
  BatchNormMode mode = BatchNormMode::Plain;
  float epsilon = 1e-5f;
  FusedActivation act;
};
struct ReluAttrs {};
struct LeakyReluAttrs {
  float slope = 0.01f;
};
struct SigmoidAttrs {};
struct AddAttrs {
  FusedActivation act;
};
struct ConcatAttrs {
  int axis = -1;
};
struct ResizeAttrs {
  int out_h = 0, out_w = 0;
};
struct MaxPool2dAttrs {
  int kernel_h = 2, kernel_w = 2, stride_h = 2, stride_w = 2;
  Padding pad;
};
struct LinearAttrs {
  FusedActivation act;
};
struct SoftmaxAttrs {
  int axis = -1;
};
struct ArgMaxAttrs {};
struct SliceAttrs {
  std::vector<int64_t> begin, end;
};
struct AnchorProposalsAttrs {
  std::vector<int> strides;
  std::vector<float> anchor_sizes;
  std::vector<float> ratios;
  int pre_nms_top_k = 1000, post_nms_top_k = 1000, max_proposals = 1000;
  float nms_iou = 0.7f;
  bool nms_strict = true;
  float delta_clamp = 4.135166556742356f;
  BoxConvention convention = BoxConvention::Aligned;
  int image_h = 0, image_w = 0;
};
struct MultiLevelRoIAlignAttrs {
  std::vector<int> strides;
  int output_h = 7, output_w = 7;
  int sampling_ratio = 2;
  float canonical_size = 224;
  int canonical_level = 4;
  int min_level = 2;
  BoxConvention convention = BoxConvention::Aligned;
};
struct DetectionOutputAttrs {
  int num_classes = 0;
  float score_threshold = 0.5f;
  float nms_iou = 0.5f;
  bool nms_strict = true;
  int max_detections = 100;
  std::vector<float> box_weights{10, 10, 5, 5};
  float delta_clamp = 4.135166556742356f;
  BoxConvention convention = BoxConvention::Aligned;
  int image_h = 0, image_w = 0;
};
struct MaskSelectAttrs {};
struct MaskPoolAttrs {
  float epsilon = 1e-6f;
};
struct ClassSliceAttrs {
  int slice_size = 32;
};

}  // namespace mopt
