#include "format/fb_attributes.h"

#include <string>

#include "mopt/error.h"

namespace mopt::format {

namespace {

FusedActivation act(fb::Activation a, float slope) {
  auto v = static_cast<int>(a);
  if (v < 0 || v > static_cast<int>(Activation::Sigmoid))
    throw Error("unknown activation " + std::to_string(v));
  return {static_cast<Activation>(v), slope};
}

Padding pad(int t, int l, int b, int r) { return {t, l, b, r}; }

template <typename T>
std::vector<T> vec(const flatbuffers::Vector<T>* v) {
  check_aligned(v, "attribute vector");
  return v ? std::vector<T>(v->begin(), v->end()) : std::vector<T>{};
}

BoxConvention convention(int8_t v) {
  if (v < 0 || v > 2) throw Error("unknown box convention " + std::to_string(v));
  return static_cast<BoxConvention>(v);
}

}  // namespace

Attributes attributes_from_fb(const fb::Node& node) {
  using T = fb::OpAttributes;
  switch (node.attributes_type()) {
    case T::Conv2d: {
      auto* a = node.attributes_as_Conv2d();
      Conv2dAttrs r;
      r.stride_h = a->stride_h();
      r.stride_w = a->stride_w();
      r.dilation_h = a->dilation_h();
      r.dilation_w = a->dilation_w();
      r.pad = pad(a->pad_top(), a->pad_left(), a->pad_bottom(), a->pad_right());
      r.groups = a->groups();
      r.act = act(a->activation(), a->leaky_slope());
      return r;
    }
    case T::ConvTranspose2d: {
      auto* a = node.attributes_as_ConvTranspose2d();
      ConvTranspose2dAttrs r;
      r.stride_h = a->stride_h();
      r.stride_w = a->stride_w();
      r.pad = pad(a->pad_top(), a->pad_left(), a->pad_bottom(), a->pad_right());
      r.act = act(a->activation(), a->leaky_slope());
      return r;
    }
    case T::BatchNorm: {
      auto* a = node.attributes_as_BatchNorm();
      BatchNormAttrs r;
      auto mode = static_cast<int>(a->mode());
      if (mode < 0 || mode > 1) throw Error("unknown BatchNorm mode " + std::to_string(mode));
      r.mode = static_cast<BatchNormMode>(mode);
      r.epsilon = a->epsilon();
      r.act = act(a->activation(), a->leaky_slope());
      return r;
    }
    case T::Relu:
      return ReluAttrs{};
    case T::LeakyRelu:
      return LeakyReluAttrs{node.attributes_as_LeakyRelu()->slope()};
    case T::Sigmoid:
      return SigmoidAttrs{};
    case T::Add: {
      auto* a = node.attributes_as_Add();
      return AddAttrs{act(a->activation(), a->leaky_slope())};
    }
    case T::Concat:
      return ConcatAttrs{node.attributes_as_Concat()->axis()};
    case T::ResizeNearest: {
      auto* a = node.attributes_as_ResizeNearest();
      return Attributes(std::in_place_index<static_cast<size_t>(OpType::ResizeNearest)>,
                        ResizeAttrs{a->out_h(), a->out_w()});
    }
    case T::ResizeBilinear: {
      auto* a = node.attributes_as_ResizeBilinear();
      return Attributes(std::in_place_index<static_cast<size_t>(OpType::ResizeBilinear)>,
                        ResizeAttrs{a->out_h(), a->out_w()});
    }
    case T::MaxPool2d: {
      auto* a = node.attributes_as_MaxPool2d();
      MaxPool2dAttrs r;
      r.kernel_h = a->kernel_h();
      r.kernel_w = a->kernel_w();
      r.stride_h = a->stride_h();
      r.stride_w = a->stride_w();
      r.pad = pad(a->pad_top(), a->pad_left(), a->pad_bottom(), a->pad_right());
      return r;
    }
    case T::Linear: {
      auto* a = node.attributes_as_Linear();
      return LinearAttrs{act(a->activation(), a->leaky_slope())};
    }
    case T::Softmax:
      return SoftmaxAttrs{node.attributes_as_Softmax()->axis()};
    case T::ArgMax:
      return ArgMaxAttrs{};
    case T::Slice: {
      auto* a = node.attributes_as_Slice();
      SliceAttrs r;
      r.begin = vec(a->begin());
      r.end = vec(a->end());
      return r;
    }
    case T::AnchorProposals: {
      auto* a = node.attributes_as_AnchorProposals();
      AnchorProposalsAttrs r;
      r.strides = vec(a->strides());
      r.anchor_sizes = vec(a->anchor_sizes());
      r.ratios = vec(a->ratios());
      r.pre_nms_top_k = a->pre_nms_top_k();
      r.post_nms_top_k = a->post_nms_top_k();
      r.max_proposals = a->max_proposals();
      r.nms_iou = a->nms_iou();
      r.nms_strict = a->nms_strict();
      r.delta_clamp = a->delta_clamp();
      r.convention = convention(static_cast<int8_t>(a->convention()));
      r.image_h = a->image_h();
      r.image_w = a->image_w();
      return r;
    }
    case T::MultiLevelRoIAlign: {
      auto* a = node.attributes_as_MultiLevelRoIAlign();
      MultiLevelRoIAlignAttrs r;
      r.strides = vec(a->strides());
      r.output_h = a->output_h();
      r.output_w = a->output_w();
      r.sampling_ratio = a->sampling_ratio();
      r.canonical_size = a->canonical_size();
      r.canonical_level = a->canonical_level();
      r.min_level = a->min_level();
      r.convention = convention(static_cast<int8_t>(a->convention()));
      return r;
    }
    case T::DetectionOutput: {
      auto* a = node.attributes_as_DetectionOutput();
      DetectionOutputAttrs r;
      r.num_classes = a->num_classes();
      r.score_threshold = a->score_threshold();
      r.nms_iou = a->nms_iou();
      r.nms_strict = a->nms_strict();
      r.max_detections = a->max_detections();
      if (a->box_weights()) r.box_weights = vec(a->box_weights());
      r.delta_clamp = a->delta_clamp();
      r.convention = convention(static_cast<int8_t>(a->convention()));
      r.image_h = a->image_h();
      r.image_w = a->image_w();
      return r;
    }
    case T::MaskSelect:
      return MaskSelectAttrs{};
    case T::MaskPool:
      return MaskPoolAttrs{node.attributes_as_MaskPool()->epsilon()};
    case T::ClassSlice:
      return ClassSliceAttrs{node.attributes_as_ClassSlice()->slice_size()};
    default:
      break;
  }
  throw Error("unknown op type (union tag " +
              std::to_string(static_cast<int>(node.attributes_type())) + ")");
}

flatbuffers::Offset<void> attributes_to_fb(flatbuffers::FlatBufferBuilder& fbb,
                                           const Attributes& attrs, fb::OpAttributes& type) {
  using T = fb::OpAttributes;
  auto fa = [](const FusedActivation& a) { return static_cast<fb::Activation>(a.kind); };
  switch (op_type_of(attrs)) {
    case OpType::Conv2d: {
      const auto& a = std::get<Conv2dAttrs>(attrs);
      type = T::Conv2d;
      return fb::CreateConv2d(fbb, a.stride_h, a.stride_w, a.dilation_h, a.dilation_w, a.pad.top,
                              a.pad.left, a.pad.bottom, a.pad.right, a.groups, fa(a.act),
                              a.act.leaky_slope)
          .Union();
    }
    case OpType::ConvTranspose2d: {
      const auto& a = std::get<ConvTranspose2dAttrs>(attrs);
      type = T::ConvTranspose2d;
      return fb::CreateConvTranspose2d(fbb, a.stride_h, a.stride_w, a.pad.top, a.pad.left,
                                       a.pad.bottom, a.pad.right, fa(a.act), a.act.leaky_slope)
          .Union();
    }
    case OpType::BatchNorm: {
      const auto& a = std::get<BatchNormAttrs>(attrs);
      type = T::BatchNorm;
      return fb::CreateBatchNorm(fbb, static_cast<fb::BatchNormMode>(a.mode), a.epsilon, fa(a.act),
                                 a.act.leaky_slope)
          .Union();
    }
    case OpType::Relu:
      type = T::Relu;
      return fb::CreateRelu(fbb).Union();
    case OpType::LeakyRelu:
      type = T::LeakyRelu;
      return fb::CreateLeakyRelu(fbb, std::get<LeakyReluAttrs>(attrs).slope).Union();
    case OpType::Sigmoid:
      type = T::Sigmoid;
      return fb::CreateSigmoid(fbb).Union();
    case OpType::Add: {
      const auto& a = std::get<AddAttrs>(attrs);
      type = T::Add;
      return fb::CreateAdd(fbb, fa(a.act), a.act.leaky_slope).Union();
    }
    case OpType::Concat:
      type = T::Concat;
      return fb::CreateConcat(fbb, std::get<ConcatAttrs>(attrs).axis).Union();
    case OpType::ResizeNearest: {
      const auto& a = std::get<static_cast<size_t>(OpType::ResizeNearest)>(attrs);
      type = T::ResizeNearest;
      return fb::CreateResizeNearest(fbb, a.out_h, a.out_w).Union();
    }
    case OpType::ResizeBilinear: {
      const auto& a = std::get<static_cast<size_t>(OpType::ResizeBilinear)>(attrs);
      type = T::ResizeBilinear;
      return fb::CreateResizeBilinear(fbb, a.out_h, a.out_w).Union();
    }
    case OpType::MaxPool2d: {
      const auto& a = std::get<MaxPool2dAttrs>(attrs);
      type = T::MaxPool2d;
      return fb::CreateMaxPool2d(fbb, a.kernel_h, a.kernel_w, a.stride_h, a.stride_w, a.pad.top,
                                 a.pad.left, a.pad.bottom, a.pad.right)
          .Union();
    }
    case OpType::Linear: {
      const auto& a = std::get<LinearAttrs>(attrs);
      type = T::Linear;
      return fb::CreateLinear(fbb, fa(a.act), a.act.leaky_slope).Union();
    }
    case OpType::Softmax:
      type = T::Softmax;
      return fb::CreateSoftmax(fbb, std::get<SoftmaxAttrs>(attrs).axis).Union();
    case OpType::ArgMax:
      type = T::ArgMax;
      return fb::CreateArgMax(fbb).Union();
    case OpType::Slice: {
      const auto& a = std::get<SliceAttrs>(attrs);
      type = T::Slice;
      return fb::CreateSlice(fbb, fbb.CreateVector(a.begin), fbb.CreateVector(a.end)).Union();
    }
    case OpType::AnchorProposals: {
      const auto& a = std::get<AnchorProposalsAttrs>(attrs);
      type = T::AnchorProposals;
      return fb::CreateAnchorProposals(
                 fbb, fbb.CreateVector(a.strides), fbb.CreateVector(a.anchor_sizes),
                 fbb.CreateVector(a.ratios), a.pre_nms_top_k, a.post_nms_top_k, a.max_proposals,
                 a.nms_iou, a.nms_strict, a.delta_clamp,
                 static_cast<fb::BoxConvention>(a.convention), a.image_h, a.image_w)
          .Union();
    }
    case OpType::MultiLevelRoIAlign: {
      const auto& a = std::get<MultiLevelRoIAlignAttrs>(attrs);
      type = T::MultiLevelRoIAlign;
      return fb::CreateMultiLevelRoIAlign(fbb, fbb.CreateVector(a.strides), a.output_h, a.output_w,
                                          a.sampling_ratio, a.canonical_size, a.canonical_level,
                                          a.min_level, static_cast<fb::BoxConvention>(a.convention))
          .Union();
    }
    case OpType::DetectionOutput: {
      const auto& a = std::get<DetectionOutputAttrs>(attrs);
      type = T::DetectionOutput;
      return fb::CreateDetectionOutput(
                 fbb, a.num_classes, a.score_threshold, a.nms_iou, a.nms_strict, a.max_detections,
                 fbb.CreateVector(a.box_weights), a.delta_clamp,
                 static_cast<fb::BoxConvention>(a.convention), a.image_h, a.image_w)
          .Union();
    }
    case OpType::MaskSelect:
      type = T::MaskSelect;
      return fb::CreateMaskSelect(fbb).Union();
    case OpType::MaskPool:
      type = T::MaskPool;
      return fb::CreateMaskPool(fbb, std::get<MaskPoolAttrs>(attrs).epsilon).Union();
    case OpType::ClassSlice:
      type = T::ClassSlice;
      return fb::CreateClassSlice(fbb, std::get<ClassSliceAttrs>(attrs).slice_size).Union();
    case OpType::Count:
      break;
  }
  throw Error("attributes_to_fb: bad op type");
}

}  // namespace mopt::format
