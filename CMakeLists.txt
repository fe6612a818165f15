cmake_minimum_required(VERSION 3.22)
project(mopt VERSION 0.1.0 LANGUAGES C CXX)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_POSITION_INDEPENDENT_CODE ON)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release)
endif()
find_program(CCACHE_PROGRAM ccache)
if(CCACHE_PROGRAM)
  set(CMAKE_CXX_COMPILER_LAUNCHER ${CCACHE_PROGRAM})
endif()

option(MOPT_BUILD_TESTS "Build the Catch2 tests" ON)
option(MOPT_BUILD_BENCHMARKS "Build the micro-benchmarks" ON)
option(MOPT_FUZZ "Build the libFuzzer targets for the loader and for execution (needs clang)" OFF)

add_compile_options(-Wall -Wextra)
if(MOPT_FUZZ)
  if(NOT CMAKE_CXX_COMPILER_ID MATCHES "Clang")
    message(FATAL_ERROR "MOPT_FUZZ needs clang (configure with -DCMAKE_CXX_COMPILER=clang++)")
  endif()
  # UBSan stops at the first report, so the fuzzer sees it as a crash.
  add_compile_options(-fsanitize=fuzzer-no-link,address,undefined -fno-sanitize-recover=undefined
    -fno-omit-frame-pointer)
  add_link_options(-fsanitize=address,undefined)
endif()

find_package(Eigen3 3.3 REQUIRED NO_MODULE)
find_package(OpenMP REQUIRED)
find_package(FlatBuffers REQUIRED)
find_package(OpenCV REQUIRED COMPONENTS core imgproc imgcodecs videoio)
find_package(CLI11 REQUIRED)
find_package(nlohmann_json REQUIRED)
find_package(JPEG REQUIRED)
find_program(FLATC flatc REQUIRED)

# Generated FlatBuffers code: C++ for the runtime, Python for the exporter.
set(MOPT_SCHEMA ${CMAKE_SOURCE_DIR}/graphs/schema/mopt.fbs)
set(MOPT_GEN_DIR ${CMAKE_BINARY_DIR}/generated)
add_custom_command(
  OUTPUT ${MOPT_GEN_DIR}/mopt_generated.h ${MOPT_GEN_DIR}/python/mopt/fb/Graph.py
  COMMAND ${CMAKE_COMMAND} -E make_directory ${MOPT_GEN_DIR}/python
  COMMAND ${FLATC} --cpp --scoped-enums -o ${MOPT_GEN_DIR} ${MOPT_SCHEMA}
  COMMAND ${FLATC} --python -o ${MOPT_GEN_DIR}/python ${MOPT_SCHEMA}
  DEPENDS ${MOPT_SCHEMA}
  COMMENT "flatc: generating C++ and Python code from mopt.fbs")
# The op attribute structs, OpType and their FlatBuffers mapping, from the same schema.
# Debian's python3 first: a pyenv shim on PATH may have no interpreter selected (stdlib only here).
find_program(MOPT_GEN_PYTHON NAMES python3 PATHS /usr/bin NO_DEFAULT_PATH)
if(NOT MOPT_GEN_PYTHON)
  find_program(MOPT_GEN_PYTHON python3 REQUIRED)
endif()
set(MOPT_ATTR_GEN ${CMAKE_SOURCE_DIR}/graphs/schema/gen_attributes.py)
add_custom_command(
  OUTPUT ${MOPT_GEN_DIR}/op_attributes.h ${MOPT_GEN_DIR}/op_types.h ${MOPT_GEN_DIR}/fb_attributes.inc
  COMMAND ${MOPT_GEN_PYTHON} ${MOPT_ATTR_GEN} ${MOPT_SCHEMA} ${MOPT_GEN_DIR}
  DEPENDS ${MOPT_SCHEMA} ${MOPT_ATTR_GEN} ${CMAKE_SOURCE_DIR}/graphs/schema/fbs_schema.py
  COMMENT "gen_attributes.py: op attribute structs and their mapping from mopt.fbs")
add_custom_target(mopt_schema ALL DEPENDS ${MOPT_GEN_DIR}/mopt_generated.h ${MOPT_GEN_DIR}/python/mopt/fb/Graph.py
  ${MOPT_GEN_DIR}/op_attributes.h ${MOPT_GEN_DIR}/op_types.h ${MOPT_GEN_DIR}/fb_attributes.inc)

# ISA-specific translation units are named *_avx512.cc and *_avx2.cc; everything else is portable.
# GCC 12 flags its own _mm512_undefined_ps as maybe-uninitialized (GCC bug 105593).
set(MOPT_AVX512_FLAGS -mavx512f -mavx512bw -mavx512dq -mavx512vl -mavx2 -mfma -mf16c
  $<$<CXX_COMPILER_ID:GNU>:-Wno-maybe-uninitialized>)
set(MOPT_AVX2_FLAGS -mavx2 -mfma -mf16c)

# Module libraries. Each links only what it needs, so a test of one module builds without the others.
# One library per folder of runtime/src (MOPT_MODULES in cmake/check_layout.cmake; docs/architecture.md
# draws the graph):
#   mopt_util:     atomic file writes, CRC-32, the thread pool: below every other module
#   mopt_core:     core/{format,graph,exec,ops} and kernels/
#   mopt_io:       image decoding with its size checks, atomic image writes
#   mopt_datasets: one file per dataset format: layout, reader, writer, classes
#   mopt_sources:  what `mopt run` reads: image folders, videos, cameras, scans
#   mopt_postops:  fusion and tracking
#   mopt_pipeline: Session + post-ops + tracker
#   mopt_run:      the sequence runner (mopt::Runner): sources -> Pipeline -> writers
#   mopt_eval:     metrics
#   mopt_synth:    the synthetic-data generator (not part of libmopt)
function(mopt_module name)
  cmake_parse_arguments(M "" "" "DIRS;DEPS;GENERATED" ${ARGN})
  set(srcs ${M_GENERATED})
  foreach(d ${M_DIRS})
    file(GLOB_RECURSE found CONFIGURE_DEPENDS ${CMAKE_SOURCE_DIR}/${d}/*.cc)
    list(APPEND srcs ${found})
  endforeach()
  if(NOT srcs)
    set(srcs ${CMAKE_SOURCE_DIR}/runtime/src/empty.cc)
  endif()
  # The fuzz build leaves the SIMD kernels uninstrumented (their unrolled micro-kernels take clang
  # minutes per file under ASan); the execution target runs the portable, instrumented ones.
  set(isa_extra)
  if(MOPT_FUZZ)
    set(isa_extra -fno-sanitize=address,undefined,fuzzer-no-link)
  endif()
  # Nor do the dense compute loops feed the fuzzer comparisons: tracing their loop compares took
  # 70 % of an executed graph's time. They keep ASan and UBSan.
  set(dense_extra)
  if(MOPT_FUZZ)
    set(dense_extra -fno-sanitize-coverage=trace-cmp)
  endif()
  foreach(src ${srcs})
    if(src MATCHES "kernels/(cpu|reference)/(gemm|gemm_eigen|conv2d|conv_transpose2d|depthwise_conv2d|batch_norm|activations|add|resize|softmax|max_pool2d|linear|multi_level_roi_align)\\.cc$")
      set_source_files_properties(${src} PROPERTIES COMPILE_OPTIONS "${dense_extra}")
    endif()
    if(src MATCHES "_avx512\\.cc$")
      set_source_files_properties(${src} PROPERTIES COMPILE_OPTIONS "${MOPT_AVX512_FLAGS};${isa_extra}")
    elseif(src MATCHES "_avx2\\.cc$")
      set_source_files_properties(${src} PROPERTIES COMPILE_OPTIONS "${MOPT_AVX2_FLAGS};${isa_extra}")
    endif()
  endforeach()
  add_library(${name} STATIC ${srcs})
  add_dependencies(${name} mopt_schema)
  target_include_directories(${name}
    PUBLIC
      $<BUILD_INTERFACE:${CMAKE_SOURCE_DIR}/runtime/include>
      $<INSTALL_INTERFACE:include>
    PRIVATE
      ${CMAKE_SOURCE_DIR}/runtime/src
      ${CMAKE_SOURCE_DIR}
      ${MOPT_GEN_DIR})
  target_include_directories(${name} SYSTEM PUBLIC ${OpenCV_INCLUDE_DIRS})
  target_link_libraries(${name}
    PUBLIC ${M_DEPS} ${OpenCV_LIBS} OpenMP::OpenMP_CXX
    PRIVATE Eigen3::Eigen flatbuffers::flatbuffers nlohmann_json::nlohmann_json)
endfunction()

# Op file names and the kernels' includes follow cmake/check_layout.cmake's rules.
include(cmake/check_layout.cmake)
mopt_check_layout(${CMAKE_SOURCE_DIR})
include(kernels/cpu/isa_families.cmake)

# Every runtime/src/core/ops/<file>.cc (but registry.cc) defines `void register_ops_<file>(OpTable&)`;
# ops/registry.cc calls the list generated here.
file(GLOB MOPT_OP_FILES CONFIGURE_DEPENDS ${CMAKE_SOURCE_DIR}/runtime/src/core/ops/*.cc)
set(MOPT_OPS_LIST "")
foreach(f ${MOPT_OP_FILES})
  get_filename_component(op_file ${f} NAME_WE)
  if(NOT op_file STREQUAL "registry")
    string(APPEND MOPT_OPS_LIST "MOPT_OP_FILE(${op_file})\n")
  endif()
endforeach()
file(CONFIGURE OUTPUT ${MOPT_GEN_DIR}/ops_list.inc CONTENT "${MOPT_OPS_LIST}")

# One library per entry of MOPT_MODULES (cmake/check_layout.cmake), with its dependencies.
mopt_module_names(MOPT_MODULE_NAMES)
foreach(module ${MOPT_MODULE_NAMES})
  mopt_module_deps(${module} deps)
  list(TRANSFORM deps PREPEND mopt_)
  set(dirs runtime/src/${module})
  set(generated "")
  if(module STREQUAL "core")
    list(APPEND dirs kernels)
    mopt_isa_sources(${MOPT_GEN_DIR} generated)
  endif()
  mopt_module(mopt_${module} DIRS ${dirs} DEPS ${deps} GENERATED ${generated})
endforeach()
# The projection's square roots must vectorise; nothing reads errno after them.
file(GLOB MOPT_PROJECTION_SRCS ${CMAKE_SOURCE_DIR}/kernels/cpu/range_projection*.cc
  ${MOPT_GEN_DIR}/kernels/range_projection*.cc)
set_property(SOURCE ${MOPT_PROJECTION_SRCS} APPEND PROPERTY COMPILE_OPTIONS -fno-math-errno)
# libjpeg directly: OpenCV hides its warnings about corrupt JPEG data (see io/image_file.cc).
target_link_libraries(mopt_io PRIVATE JPEG::JPEG)
# mopt_synth, the synthetic-data generator, is linked by the mopt program and the tests, not part
# of libmopt.
add_library(mopt INTERFACE)
target_link_libraries(mopt INTERFACE mopt_run mopt_eval mopt_pipeline mopt_postops mopt_sources mopt_datasets
  mopt_io mopt_core mopt_util)

# `mopt --version`: the project version, the git revision at configure time (with -dirty when
# tracked files differed), the compiler and the build type.
set(MOPT_GIT_REVISION unknown)
find_package(Git QUIET)
if(GIT_FOUND)
  execute_process(COMMAND ${GIT_EXECUTABLE} rev-parse --short=12 HEAD
    WORKING_DIRECTORY ${CMAKE_SOURCE_DIR} OUTPUT_VARIABLE rev RESULT_VARIABLE rc
    OUTPUT_STRIP_TRAILING_WHITESPACE ERROR_QUIET)
  if(rc EQUAL 0 AND rev)
    set(MOPT_GIT_REVISION ${rev})
    execute_process(COMMAND ${GIT_EXECUTABLE} status --porcelain --untracked-files=no
      WORKING_DIRECTORY ${CMAKE_SOURCE_DIR} OUTPUT_VARIABLE dirty RESULT_VARIABLE rc ERROR_QUIET)
    if(rc EQUAL 0 AND dirty)
      string(APPEND MOPT_GIT_REVISION "-dirty")
    endif()
  endif()
endif()
configure_file(${CMAKE_SOURCE_DIR}/cmake/version.h.in ${MOPT_GEN_DIR}/mopt_version.h @ONLY)

file(GLOB MOPT_TOOL_SOURCES CONFIGURE_DEPENDS ${CMAKE_SOURCE_DIR}/runtime/tools/*.cc)
add_executable(mopt_cli ${MOPT_TOOL_SOURCES})
set_target_properties(mopt_cli PROPERTIES OUTPUT_NAME mopt)
target_include_directories(mopt_cli PRIVATE ${CMAKE_SOURCE_DIR}/runtime/src ${CMAKE_SOURCE_DIR} ${MOPT_GEN_DIR})
add_dependencies(mopt_cli mopt_schema)
target_link_libraries(mopt_cli PRIVATE mopt mopt_synth CLI11::CLI11 nlohmann_json::nlohmann_json Eigen3::Eigen flatbuffers::flatbuffers)

if(MOPT_FUZZ)
  foreach(target fuzz_loader fuzz_execute)
    add_executable(${target} tests/fuzz/${target}.cc)
    target_link_libraries(${target} PRIVATE mopt_core)
    target_include_directories(${target} PRIVATE ${CMAKE_SOURCE_DIR}/runtime/src ${CMAKE_SOURCE_DIR}
      ${MOPT_GEN_DIR})
    target_link_options(${target} PRIVATE -fsanitize=fuzzer)
    add_dependencies(${target} mopt_schema)
  endforeach()
endif()

# Build-time graphs from the exporter (targets mopt_graph_tiny, mopt_graph_b5; not built by default).
add_subdirectory(exporter)

# The Python module `mopt` (pybind11; docs/python.md).
add_subdirectory(runtime/python)

if(MOPT_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()
if(MOPT_BUILD_BENCHMARKS)
  add_subdirectory(benchmarks)
endif()

include(GNUInstallDirs)
install(TARGETS mopt mopt_util mopt_core mopt_io mopt_datasets mopt_sources mopt_postops mopt_pipeline mopt_run
  mopt_eval mopt_cli EXPORT moptTargets
  ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR}
  RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
install(DIRECTORY runtime/include/mopt DESTINATION ${CMAKE_INSTALL_INCLUDEDIR})

# Install and export: `cmake --install <build> --prefix P`, then find_package(mopt) with
# CMAKE_PREFIX_PATH=P and link mopt::mopt (examples/CMakeLists.txt is such a consumer).
install(EXPORT moptTargets NAMESPACE mopt:: DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/mopt)
include(CMakePackageConfigHelpers)
configure_package_config_file(${CMAKE_SOURCE_DIR}/cmake/moptConfig.cmake.in
  ${CMAKE_BINARY_DIR}/moptConfig.cmake INSTALL_DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/mopt)
write_basic_package_version_file(${CMAKE_BINARY_DIR}/moptConfigVersion.cmake
  COMPATIBILITY SameMinorVersion)
install(FILES ${CMAKE_BINARY_DIR}/moptConfig.cmake ${CMAKE_BINARY_DIR}/moptConfigVersion.cmake
  DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/mopt)

option(MOPT_BUILD_EXAMPLES "Build the example program (examples/) in this build" OFF)
if(MOPT_BUILD_EXAMPLES)
  add_subdirectory(examples)
endif()
