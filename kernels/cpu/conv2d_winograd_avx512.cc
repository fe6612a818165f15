// The Winograd transforms compiled for AVX-512 (see conv2d_winograd_impl.h).
#include "kernels/cpu/conv2d_winograd_impl.h"

namespace mopt::kernels::cpu::detail {

void winograd_input_avx512(const WinogradBlock& b) { winograd_input(b); }
void winograd_output_avx512(const WinogradBlock& b, const float* bias, float* y) {
  winograd_output(b, bias, y);
}

}  // namespace mopt::kernels::cpu::detail
