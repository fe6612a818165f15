# The source layout (cmake/check_layout.cmake, also run at configure time) and the formatting
# (.clang-format; scripts/setup.sh installs clang-format) as ctest tests.
add_test(NAME layout_check
  COMMAND ${CMAKE_COMMAND} -DSRC=${CMAKE_SOURCE_DIR} -DWORK=${CMAKE_CURRENT_BINARY_DIR}/layout_check
          -P ${CMAKE_CURRENT_SOURCE_DIR}/layout/layout_check_test.cmake)
find_program(MOPT_CLANG_FORMAT NAMES clang-format clang-format-14)
if(MOPT_CLANG_FORMAT)
  file(GLOB_RECURSE MOPT_FORMATTED_SOURCES CONFIGURE_DEPENDS
    ${CMAKE_SOURCE_DIR}/runtime/*.cc ${CMAKE_SOURCE_DIR}/runtime/*.h
    ${CMAKE_SOURCE_DIR}/kernels/*.cc ${CMAKE_SOURCE_DIR}/kernels/*.h
    ${CMAKE_SOURCE_DIR}/tests/*.cc ${CMAKE_SOURCE_DIR}/tests/*.h
    ${CMAKE_SOURCE_DIR}/benchmarks/*.cc ${CMAKE_SOURCE_DIR}/benchmarks/*.h
    ${CMAKE_SOURCE_DIR}/examples/*.cc ${CMAKE_SOURCE_DIR}/examples/*.h)
  add_test(NAME format_check
    COMMAND ${MOPT_CLANG_FORMAT} --dry-run --Werror --style=file ${MOPT_FORMATTED_SOURCES}
    WORKING_DIRECTORY ${CMAKE_SOURCE_DIR})
endif()
add_test(NAME module_graph_doc
  COMMAND ${CMAKE_COMMAND} -DSRC=${CMAKE_SOURCE_DIR} -P ${CMAKE_CURRENT_SOURCE_DIR}/layout/module_graph_doc.cmake)
