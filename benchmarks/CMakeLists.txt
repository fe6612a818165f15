find_package(benchmark REQUIRED)
# Every benchmarks/bench_*.cc is one Google Benchmark program.
file(GLOB MOPT_BENCH_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/bench_*.cc)
foreach(src ${MOPT_BENCH_SOURCES})
  get_filename_component(name ${src} NAME_WE)
  add_executable(${name} ${src})
  target_include_directories(${name} PRIVATE ${CMAKE_SOURCE_DIR}/runtime/src ${CMAKE_SOURCE_DIR} ${CMAKE_BINARY_DIR}/generated)
  target_link_libraries(${name} PRIVATE mopt benchmark::benchmark Eigen3::Eigen)
endforeach()

# The full-size PanopticTrackNet-B5 graph for a 384x1248 input (random, seeded, ~180 MB): generated on demand,
# never committed. `cmake --build build --target b5_graph`, then benchmarks/run_b5.sh.
set(MOPT_B5_GRAPH ${CMAKE_BINARY_DIR}/graphs/ptn_b5_vkitti2_384x1248.mopt)
add_custom_command(
  OUTPUT ${MOPT_B5_GRAPH}
  COMMAND ${CMAKE_COMMAND} -E make_directory ${CMAKE_BINARY_DIR}/graphs
  COMMAND ${CMAKE_COMMAND} -E env MOPT_FB_PYTHON=${CMAKE_BINARY_DIR}/generated/python
          PYTHONPATH=${CMAKE_SOURCE_DIR}/exporter
          /usr/bin/python3 -m mopt_export --arch b5 --classes vkitti2 --input 384x1248 --random-seed 0
          --out ${MOPT_B5_GRAPH}
  DEPENDS mopt_schema
  COMMENT "exporting the B5 benchmark graph (384x1248)")
add_custom_target(b5_graph DEPENDS ${MOPT_B5_GRAPH})
