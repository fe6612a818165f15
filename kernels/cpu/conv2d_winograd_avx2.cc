// The Winograd transforms compiled for AVX2 (see conv2d_winograd_impl.h).
#include "kernels/cpu/conv2d_winograd_impl.h"

namespace mopt::kernels::cpu::detail {

void winograd_input_avx2(const WinogradBlock& b) { winograd_input(b); }
void winograd_output_avx2(const WinogradBlock& b, const float* bias, float* y) {
  winograd_output(b, bias, y);
}

}  // namespace mopt::kernels::cpu::detail
