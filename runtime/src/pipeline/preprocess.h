// Image preprocessing of the Pipeline: channel order, (x - mean) / std, zero padding to the graph's
// padded input shape.
#pragma once

#include <cstddef>
#include <cstdint>

#include "mopt/model.h"

namespace mopt {

// Writes the 8-bit, 3-channel image `src` (height x width, `row_stride` bytes per row, channels in
// `src_order`: RGB or BGR) into the NHWC float input `dst` of shape input.shape = [1, H_pad, W_pad,
// 3]: pixel (y, x) channel c = (src value of the model's channel c - mean[c]) / std[c]; every
// padded pixel is 0. Throws mopt::Error if the image is larger than the padded shape or the input
// is not a 3-channel RGB/BGR input.
void preprocess_image(const uint8_t* src, int height, int width, size_t row_stride,
                      ChannelOrder src_order, const InputInfo& input, float* dst);

}  // namespace mopt
