# The loader fuzz target runs for a bounded time in a separate clang build (libFuzzer needs clang).
find_program(MOPT_CLANGXX clang++)
if(MOPT_CLANGXX)
  add_test(NAME fuzz_loader_bounded
    COMMAND ${CMAKE_SOURCE_DIR}/scripts/fuzz_loader.sh 60 ${CMAKE_BINARY_DIR}/fuzz
    WORKING_DIRECTORY ${CMAKE_SOURCE_DIR})
  set_tests_properties(fuzz_loader_bounded PROPERTIES TIMEOUT 1500 LABELS "fuzz;slow")
endif()
