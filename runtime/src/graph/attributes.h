// Op types and their typed attributes (the structs are in kernels/op_params.h): the in-memory form
// of graphs/schema/mopt.fbs's OpAttributes union.
#pragma once

#include <cstddef>
#include <cstdint>
#include <variant>

#include "kernels/op_params.h"

namespace mopt {

enum class OpType : uint8_t {
  Conv2d,
  ConvTranspose2d,
  BatchNorm,
  Relu,
  LeakyRelu,
  Sigmoid,
  Add,
  Concat,
  ResizeNearest,
  ResizeBilinear,
  MaxPool2d,
  Linear,
  Softmax,
  ArgMax,
  Slice,
  AnchorProposals,
  MultiLevelRoIAlign,
  DetectionOutput,
  MaskSelect,
  MaskPool,
  ClassSlice,
  Count
};

const char* op_type_name(OpType type);

// Index i of the variant = OpType i.
using Attributes =
    std::variant<Conv2dAttrs, ConvTranspose2dAttrs, BatchNormAttrs, ReluAttrs, LeakyReluAttrs,
                 SigmoidAttrs, AddAttrs, ConcatAttrs, ResizeAttrs /*nearest*/,
                 ResizeAttrs /*bilinear*/, MaxPool2dAttrs, LinearAttrs, SoftmaxAttrs, ArgMaxAttrs,
                 SliceAttrs, AnchorProposalsAttrs, MultiLevelRoIAlignAttrs, DetectionOutputAttrs,
                 MaskSelectAttrs, MaskPoolAttrs, ClassSliceAttrs>;

static_assert(std::variant_size_v<Attributes> == static_cast<size_t>(OpType::Count));

inline OpType op_type_of(const Attributes& a) { return static_cast<OpType>(a.index()); }

}  // namespace mopt
