#include "kernels/reference/activations.h"

namespace mopt::kernels::reference {

void relu(const float* x, float* y, int64_t count) {
  for (int64_t i = 0; i < count; ++i) y[i] = activate(x[i], Activation::Relu, 0.f);
}

void leaky_relu(const float* x, float* y, int64_t count, float slope) {
  for (int64_t i = 0; i < count; ++i) y[i] = activate(x[i], Activation::LeakyRelu, slope);
}

void sigmoid(const float* x, float* y, int64_t count) {
  for (int64_t i = 0; i < count; ++i) y[i] = activate(x[i], Activation::Sigmoid, 0.f);
}

}  // namespace mopt::kernels::reference
