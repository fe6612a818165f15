# The kernel families whose AVX2 and AVX-512 translation units are generated: each has
# kernels/cpu/<family>_impl.h, which defines the family's entry points once as
# MOPT_ISA_SUFFIX(<name>)(...) over the vector traits MOPT_VEC (kernels/isa.h). A unit per family
# and ISA, <build>/generated/kernels/<family>_<isa>.cc, includes the ISA's traits and the impl; its
# name gives it the ISA's compile flags. The GEMM micro-kernels are written per ISA by hand
# (gemm_avx2.cc, gemm_avx512.cc).
set(MOPT_ISA_FAMILIES
  activations
  add
  batch_norm
  conv2d_winograd
  depthwise_conv2d
  gemm_eigen
  multi_level_roi_align
  range_projection
  resize)

# The generated units, into `out`.
function(mopt_isa_sources gen_dir out)
  set(files "")
  foreach(family ${MOPT_ISA_FAMILIES})
    foreach(isa_vec "avx2:V8" "avx512:V16")
      string(REGEX REPLACE ":.*" "" isa "${isa_vec}")
      string(REGEX REPLACE ".*:" "" vec "${isa_vec}")
      set(f ${gen_dir}/kernels/${family}_${isa}.cc)
      file(CONFIGURE OUTPUT ${f} CONTENT
"// Generated from kernels/cpu/isa_families.cmake: the ${isa} variants of kernels/cpu/${family}_impl.h.
#include \"kernels/cpu/vec_${isa}.h\"
#define MOPT_VEC ${vec}
#define MOPT_ISA_SUFFIX(name) name##_${isa}
#include \"kernels/cpu/${family}_impl.h\"
")
      list(APPEND files ${f})
    endforeach()
  endforeach()
  set(${out} ${files} PARENT_SCOPE)
endfunction()
