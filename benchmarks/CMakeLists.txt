find_package(benchmark REQUIRED)
# Every benchmarks/bench_*.cc is one Google Benchmark program.
file(GLOB MOPT_BENCH_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/bench_*.cc)
foreach(src ${MOPT_BENCH_SOURCES})
  get_filename_component(name ${src} NAME_WE)
  add_executable(${name} ${src})
  target_include_directories(${name} PRIVATE ${CMAKE_SOURCE_DIR}/runtime/src ${CMAKE_SOURCE_DIR} ${CMAKE_BINARY_DIR}/generated)
  target_link_libraries(${name} PRIVATE mopt benchmark::benchmark Eigen3::Eigen)
  add_dependencies(${name} mopt_schema)
endforeach()

