#include "kernels/reference/box_coding.h"

#include <algorithm>
#include <cmath>

namespace mopt::kernels::reference {

std::vector<Box> base_anchors(BoxConvention convention, int stride, float size,
                              const std::vector<float>& ratios) {
  std::vector<Box> out;
  for (float ratio : ratios) {
    const float h_ratio = std::sqrt(ratio);
    const float w_ratio = 1.f / h_ratio;
    Box b;
    if (is_legacy(convention)) {
      // mmdet v1 AnchorGenerator: base_size = stride, scale = size / stride, centre 0.5 * (base -
      // 1).
      const float base = static_cast<float>(stride);
      const float scale = size / base;
      const float ws = base * w_ratio * scale, hs = base * h_ratio * scale;
      const float c = 0.5f * (base - 1.f);
      b = {c - 0.5f * (ws - 1.f), c - 0.5f * (hs - 1.f), c + 0.5f * (ws - 1.f),
           c + 0.5f * (hs - 1.f)};
    } else {
      // torchvision AnchorGenerator: centred at 0.
      const float ws = w_ratio * size, hs = h_ratio * size;
      b = {-ws / 2.f, -hs / 2.f, ws / 2.f, hs / 2.f};
    }
    // torch.round: half to even (the default rounding mode).
    b = {std::nearbyint(b.x1), std::nearbyint(b.y1), std::nearbyint(b.x2), std::nearbyint(b.y2)};
    out.push_back(b);
  }
  return out;
}

Box decode_box(BoxConvention convention, const Box& ref, const float* delta, const float* weights,
               float clamp) {
  Box r;
  if (is_legacy(convention)) {
    // mmdet v1 delta2bbox: deltas * stds (stds = 1 / weights).
    const float dx = delta[0] * (1.f / weights[0]), dy = delta[1] * (1.f / weights[1]);
    const float dw = std::min(std::max(delta[2] * (1.f / weights[2]), -clamp), clamp);
    const float dh = std::min(std::max(delta[3] * (1.f / weights[3]), -clamp), clamp);
    const float px = (ref.x1 + ref.x2) * 0.5f, py = (ref.y1 + ref.y2) * 0.5f;
    const float pw = ref.x2 - ref.x1 + 1.f, ph = ref.y2 - ref.y1 + 1.f;
    const float gw = pw * std::exp(dw), gh = ph * std::exp(dh);
    const float gx = px + pw * dx, gy = py + ph * dy;
    r = {gx - gw * 0.5f + 0.5f, gy - gh * 0.5f + 0.5f, gx + gw * 0.5f - 0.5f,
         gy + gh * 0.5f - 0.5f};
  } else {
    // torchvision BoxCoder.decode_single.
    const float w = ref.x2 - ref.x1, h = ref.y2 - ref.y1;
    const float cx = ref.x1 + 0.5f * w, cy = ref.y1 + 0.5f * h;
    const float dx = delta[0] / weights[0], dy = delta[1] / weights[1];
    const float dw = std::min(delta[2] / weights[2], clamp);
    const float dh = std::min(delta[3] / weights[3], clamp);
    const float pcx = dx * w + cx, pcy = dy * h + cy;
    const float pw = std::exp(dw) * w, ph = std::exp(dh) * h;
    const float hw = 0.5f * pw, hh = 0.5f * ph;
    r = {pcx - hw, pcy - hh, pcx + hw, pcy + hh};
  }
  return r;
}

Box clip_box(BoxConvention convention, const Box& b, int image_h, int image_w) {
  const float off = is_legacy(convention) ? 1.f : 0.f;
  const float mx = static_cast<float>(image_w) - off, my = static_cast<float>(image_h) - off;
  auto c = [](float v, float hi) { return std::min(std::max(v, 0.f), hi); };
  return {c(b.x1, mx), c(b.y1, my), c(b.x2, mx), c(b.y2, my)};
}

float box_area(BoxConvention convention, const Box& b) {
  const float off = is_legacy(convention) ? 1.f : 0.f;
  return (b.x2 - b.x1 + off) * (b.y2 - b.y1 + off);
}

float box_iou(BoxConvention convention, const Box& a, const Box& b) {
  const float off = is_legacy(convention) ? 1.f : 0.f;
  const float w = std::max(std::min(a.x2, b.x2) - std::max(a.x1, b.x1) + off, 0.f);
  const float h = std::max(std::min(a.y2, b.y2) - std::max(a.y1, b.y1) + off, 0.f);
  const float inter = w * h;
  return inter / (box_area(convention, a) + box_area(convention, b) - inter);
}

}  // namespace mopt::kernels::reference
