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

}  // namespace mopt::kernels
