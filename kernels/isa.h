// Instruction-set selection for the fast kernels. One ISA is chosen at start-up from the CPU's
// features; the environment variable MOPT_ISA (scalar | avx2 | avx512) caps it, so every path can
// be tested on one machine.
#pragma once

#include <string>
#include <vector>

namespace mopt::kernels {

enum class Isa { Scalar = 0, Avx2 = 1, Avx512 = 2 };

// The best ISA this CPU supports.
Isa detected_isa();
// detected_isa() capped by MOPT_ISA (read once).
Isa default_isa();
// Every ISA this CPU supports, from Scalar up to detected_isa().
std::vector<Isa> supported_isas();
const char* isa_name(Isa isa);
// Parses "scalar", "avx2" or "avx512"; throws mopt::Error otherwise.
Isa parse_isa(const std::string& name);

// The variants of one kernel family, and the one place that picks among them: the portable one
// and, where written, AVX2 and AVX-512 ones (nullptr if not). at(isa) is the best variant at or
// below `isa`. Ops, tests and benchmarks pass an Isa to the kernel, which looks it up here.
template <typename Fn>
struct IsaVariants {
  Fn scalar;
  Fn avx2 = nullptr;
  Fn avx512 = nullptr;
  Fn at(Isa isa) const {
    if (isa == Isa::Avx512 && avx512) return avx512;
    if (isa != Isa::Scalar && avx2) return avx2;
    return scalar;
  }
};

}  // namespace mopt::kernels

// A kernel family's variants are functions `<name>_scalar`, `<name>_avx2` and `<name>_avx512` of
// one signature. The per-ISA translation units are generated from the list in
// kernels/cpu/isa_families.cmake: each defines MOPT_ISA_SUFFIX and MOPT_VEC (the ISA's vector
// traits, kernels/cpu/vec_<isa>.h) and includes the family's kernels/cpu/<family>_impl.h, which
// defines the entry points once, as MOPT_ISA_SUFFIX(<name>)(...).
//
// Declares the three variants: MOPT_DECLARE_ISA_VARIANTS(void, add_chunk, (const float* a, ...));
#define MOPT_DECLARE_ISA_VARIANTS(ret, name, params) \
  ret name##_scalar params;                          \
  ret name##_avx2 params;                            \
  ret name##_avx512 params
// Their IsaVariants table: MOPT_ISA_VARIANTS(detail::add_chunk).at(isa)(a, ...).
#define MOPT_ISA_VARIANTS(name)                            \
  ::mopt::kernels::IsaVariants<decltype(&name##_scalar)> { \
    name##_scalar, name##_avx2, name##_avx512              \
  }
