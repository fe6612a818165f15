#include "kernels/reference/multi_level_roi_align.h"

#include <algorithm>
#include <cmath>
#include <cstdint>

namespace mopt::kernels::reference {

int roi_level(const MultiLevelRoIAlignAttrs& attrs, int num_levels, const Box& box) {
  float level;
  if (is_legacy(attrs.convention)) {
    // mmdet v1 SingleRoIExtractor: floor(log2(scale / finest_scale + 1e-6)).
    const float scale = std::sqrt((box.x2 - box.x1 + 1.f) * (box.y2 - box.y1 + 1.f));
    const float finest =
        attrs.canonical_size / std::ldexp(1.f, attrs.canonical_level - attrs.min_level);
    level = std::floor(std::log2(scale / finest + 1e-6f));
  } else {
    // torchvision LevelMapper: floor(k0 + log2(sqrt(area) / s0) + 1e-6) - k_min.
    const float s = std::sqrt((box.x2 - box.x1) * (box.y2 - box.y1));
    level = std::floor(static_cast<float>(attrs.canonical_level) +
                       std::log2(s / attrs.canonical_size) + 1e-6f) -
            static_cast<float>(attrs.min_level);
  }
  if (!(level >= 0.f)) return 0;  // also NaN
  if (level >= static_cast<float>(num_levels - 1)) return num_levels - 1;
  return static_cast<int>(level);
}

namespace {

// The adaptive grid ceil(size / out), at most `cap`; 0 for a NaN size. In float before the cast: a
// huge or infinite size must not reach static_cast<int> (undefined behaviour).
int adaptive_grid(float size, int out, int cap) {
  const float g = std::ceil(size / static_cast<float>(out));
  if (!(g > 0.f)) return 0;
  return g >= static_cast<float>(cap) ? cap : static_cast<int>(g);
}

}  // namespace

RoIGeometry roi_geometry(const MultiLevelRoIAlignAttrs& attrs, int stride, const Box& box,
                         int height, int width) {
  RoIGeometry g;
  // A box with a NaN or infinite coordinate (a diverged network) is not sampled: its output is 0.
  if (!(std::isfinite(box.x1) && std::isfinite(box.y1) && std::isfinite(box.x2) &&
        std::isfinite(box.y2))) {
    g.grid_h = g.grid_w = 0;
    return g;
  }
  const float scale = 1.f / static_cast<float>(stride);
  float w, h;
  if (is_legacy(attrs.convention)) {
    g.start_x = box.x1 * scale;
    g.start_y = box.y1 * scale;
    w = std::max((box.x2 + 1.f) * scale - g.start_x, 0.f);
    h = std::max((box.y2 + 1.f) * scale - g.start_y, 0.f);
  } else {
    const float offset = attrs.convention == BoxConvention::Aligned ? 0.5f : 0.f;
    g.start_x = box.x1 * scale - offset;
    g.start_y = box.y1 * scale - offset;
    w = box.x2 * scale - offset - g.start_x;
    h = box.y2 * scale - offset - g.start_y;
    if (attrs.convention == BoxConvention::TorchUnaligned) {
      w = std::max(w, 1.f);
      h = std::max(h, 1.f);
    }
  }
  g.bin_h = h / static_cast<float>(attrs.output_h);
  g.bin_w = w / static_cast<float>(attrs.output_w);
  // The adaptive grid never samples finer than one sample per feature pixel of the bin's extent
  // inside [-1, size]: unchanged for every box within the feature map, and it bounds the work of a
  // huge box (a finite 1e30 would otherwise ask for 1e29 samples per bin).
  const int cap_h = static_cast<int>((int64_t{height} + 1 + attrs.output_h) / attrs.output_h);
  const int cap_w = static_cast<int>((int64_t{width} + 1 + attrs.output_w) / attrs.output_w);
  g.grid_h =
      attrs.sampling_ratio > 0 ? attrs.sampling_ratio : adaptive_grid(h, attrs.output_h, cap_h);
  g.grid_w =
      attrs.sampling_ratio > 0 ? attrs.sampling_ratio : adaptive_grid(w, attrs.output_w, cap_w);
  g.count = static_cast<float>(std::max<int64_t>(int64_t{g.grid_h} * g.grid_w, 1));
  return g;
}

AxisSample axis_sample(float v, int size) {
  AxisSample s;
  // Written so that NaN fails it: `v < -1 || v > size` let NaN through to static_cast<int>(NaN),
  // which indexed far outside the feature map. +-inf fail the range test.
  if (!(v >= -1.f && v <= static_cast<float>(size))) return s;
  s.valid = true;
  if (v <= 0.f) v = 0.f;
  s.low = static_cast<int>(v);
  if (s.low >= size - 1) {
    s.low = s.high = size - 1;
    v = static_cast<float>(s.low);
  } else {
    s.high = s.low + 1;
  }
  s.l = v - static_cast<float>(s.low);
  s.h = 1.f - s.l;
  return s;
}

void multi_level_roi_align(const MultiLevelRoIAlignAttrs& attrs,
                           const std::vector<RoIFeatureLevel>& levels, int channels,
                           const float* boxes, int64_t num_boxes, float* output) {
  const int OH = attrs.output_h, OW = attrs.output_w, C = channels;
  for (int64_t r = 0; r < num_boxes; ++r) {
    const Box box{boxes[r * 4], boxes[r * 4 + 1], boxes[r * 4 + 2], boxes[r * 4 + 3]};
    const int l = roi_level(attrs, static_cast<int>(levels.size()), box);
    const RoIFeatureLevel& f = levels[l];
    const RoIGeometry g = roi_geometry(attrs, attrs.strides[l], box, f.height, f.width);
    for (int ph = 0; ph < OH; ++ph) {
      for (int pw = 0; pw < OW; ++pw) {
        float* out = output + ((r * OH + ph) * OW + pw) * C;
        for (int c = 0; c < C; ++c) {
          float acc = 0.f;
          for (int iy = 0; iy < g.grid_h; ++iy) {
            const float y = g.start_y + ph * g.bin_h +
                            static_cast<float>(iy + .5f) * g.bin_h / static_cast<float>(g.grid_h);
            const AxisSample sy = axis_sample(y, f.height);
            for (int ix = 0; ix < g.grid_w; ++ix) {
              const float x = g.start_x + pw * g.bin_w +
                              static_cast<float>(ix + .5f) * g.bin_w / static_cast<float>(g.grid_w);
              const AxisSample sx = axis_sample(x, f.width);
              if (!sy.valid || !sx.valid) continue;
              auto at = [&](int yy, int xx) {
                return f.data[(static_cast<int64_t>(yy) * f.width + xx) * C + c];
              };
              acc += sy.h * sx.h * at(sy.low, sx.low) + sy.h * sx.l * at(sy.low, sx.high) +
                     sy.l * sx.h * at(sy.high, sx.low) + sy.l * sx.l * at(sy.high, sx.high);
            }
          }
          out[c] = acc / g.count;
        }
      }
    }
  }
}

}  // namespace mopt::kernels::reference
