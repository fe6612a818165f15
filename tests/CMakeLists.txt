find_package(Catch2 2 REQUIRED)
include(Catch)

add_library(mopt_catch_main OBJECT catch_main.cc)
target_link_libraries(mopt_catch_main PUBLIC Catch2::Catch2)

# Every tests/test_*.cc is one test program; each TEST_CASE is one ctest test.
file(GLOB MOPT_TEST_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/test_*.cc)
foreach(src ${MOPT_TEST_SOURCES})
  get_filename_component(name ${src} NAME_WE)
  add_executable(${name} ${src} $<TARGET_OBJECTS:mopt_catch_main>)
  target_include_directories(${name} PRIVATE
    ${CMAKE_SOURCE_DIR}/runtime/src ${CMAKE_SOURCE_DIR} ${CMAKE_BINARY_DIR}/generated)
  # test_<module>_* links only its module; the rest link everything.
  set(libs mopt mopt_synth)
  if(name MATCHES "^test_synth_")
    set(libs mopt_synth)
  elseif(name MATCHES "^test_datasets_")
    set(libs mopt_datasets)
  elseif(name MATCHES "^test_sources_")
    set(libs mopt_sources)
  elseif(name MATCHES "^test_run_")
    set(libs mopt_run)
  elseif(name MATCHES "^test_eval_")
    set(libs mopt_eval)
  elseif(name MATCHES "^test_postops_")
    set(libs mopt_postops)
  elseif(name MATCHES "^test_io_")
    set(libs mopt_io)
  elseif(name MATCHES "^test_(kernel|op)_")
    set(libs mopt_core)
  endif()
  target_link_libraries(${name} PRIVATE ${libs} Catch2::Catch2 Eigen3::Eigen flatbuffers::flatbuffers
    nlohmann_json::nlohmann_json)
  target_compile_definitions(${name} PRIVATE
    MOPT_SOURCE_DIR="${CMAKE_SOURCE_DIR}"
    MOPT_BINARY_DIR="${CMAKE_BINARY_DIR}"
    MOPT_CLI="$<TARGET_FILE:mopt_cli>")
  add_dependencies(${name} mopt_cli mopt_schema)
  catch_discover_tests(${name} TEST_PREFIX "${name}:" PROPERTIES TIMEOUT 1200)
endforeach()

# Extra test registrations (python tests, CLI tests) live in tests/*.cmake.
file(GLOB MOPT_TEST_CMAKE CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cmake)
foreach(f ${MOPT_TEST_CMAKE})
  include(${f})
endforeach()
