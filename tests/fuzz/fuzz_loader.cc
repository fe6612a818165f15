// libFuzzer target: any byte string either loads as a graph or throws mopt::Error. Crashes, hangs,
// leaks and sanitizer reports are bugs. Built with -DMOPT_FUZZ=ON and clang
// (scripts/fuzz_loader.sh).
#include <cstddef>
#include <cstdint>

#include "mopt/error.h"
#include "mopt/model.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  try {
    auto model = mopt::Model::load_from_memory(data, size, "fuzz.mopt");
    (void)model->arena_bytes();
  } catch (const mopt::Error&) {
  }
  return 0;
}
