// Fast MaxPool2d (NHWC): per output pixel, a channel-vectorised max over the window's valid taps;
// parallel over output rows. Portable (the compiler vectorises the channel loop at baseline SSE2).
#pragma once

#include "kernels/reference/max_pool2d.h"

namespace mopt::kernels::cpu {

// p.n is the actual batch.
void max_pool2d(const reference::MaxPool2dParams& p, const float* x, float* y, int num_threads);

}  // namespace mopt::kernels::cpu
