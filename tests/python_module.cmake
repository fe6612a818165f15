# The Python module's pytest suite (runtime/python/tests: every API entry on the shipped models, against the
# `mopt` command) as one ctest test, on the package the build assembles in <build>/python; and the
# module's install by `cmake --install` and by pip (runtime/python/tests/install.cmake).
if(TARGET mopt_python)
  add_test(NAME pytest_module
    COMMAND ${MOPT_PYTHON} -m pytest -q -p no:cacheprovider ${CMAKE_SOURCE_DIR}/runtime/python/tests
    WORKING_DIRECTORY ${CMAKE_SOURCE_DIR})
  set_tests_properties(pytest_module PROPERTIES
    ENVIRONMENT "PYTHONPATH=${CMAKE_BINARY_DIR}/python;MOPT_CLI=$<TARGET_FILE:mopt_cli>"
    TIMEOUT 900
    LABELS "python")
endif()
if(TARGET mopt_python)
  add_test(NAME install_python
    COMMAND ${CMAKE_COMMAND} -DMOPT_BUILD=${CMAKE_BINARY_DIR} -DMOPT_SOURCE=${CMAKE_SOURCE_DIR}
      -DWORK=${CMAKE_BINARY_DIR}/test-data/install-python -DMOPT_PYTHON=${MOPT_PYTHON}
      -P ${CMAKE_SOURCE_DIR}/runtime/python/tests/install.cmake)
  set_tests_properties(install_python PROPERTIES TIMEOUT 900 LABELS "python")
endif()
