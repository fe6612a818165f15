# The fuzz targets run for a bounded time in a separate clang build (libFuzzer needs clang); the two
# share that build folder, so they never run at once.
find_program(MOPT_CLANGXX clang++)
if(MOPT_CLANGXX)
  foreach(target loader execute)
    add_test(NAME fuzz_${target}_bounded
      COMMAND ${CMAKE_SOURCE_DIR}/scripts/fuzz.sh ${target} 60 ${CMAKE_BINARY_DIR}/fuzz
      WORKING_DIRECTORY ${CMAKE_SOURCE_DIR})
    set_tests_properties(fuzz_${target}_bounded PROPERTIES TIMEOUT 1500 LABELS "fuzz;slow"
      RESOURCE_LOCK fuzz_build)
  endforeach()
endif()
