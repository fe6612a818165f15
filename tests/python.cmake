# The exporter's pytest suite as one ctest test. It needs python3-torch/torchvision (scripts/setup.sh installs
# them); the generated FlatBuffers Python code comes from this build (target mopt_schema).
find_program(MOPT_PYTHON3 NAMES python3 PATHS /usr/bin NO_DEFAULT_PATH)
if(NOT MOPT_PYTHON3)
  find_program(MOPT_PYTHON3 python3)
endif()
if(MOPT_PYTHON3)
  add_test(NAME pytest_exporter
    COMMAND ${MOPT_PYTHON3} -m pytest -q -p no:cacheprovider ${CMAKE_SOURCE_DIR}/exporter/tests
    WORKING_DIRECTORY ${CMAKE_SOURCE_DIR}/exporter)
  set_tests_properties(pytest_exporter PROPERTIES
    ENVIRONMENT "PYTHONPATH=${CMAKE_SOURCE_DIR}/exporter;MOPT_FB_PYTHON=${CMAKE_BINARY_DIR}/generated/python;MOPT_CLI=$<TARGET_FILE:mopt_cli>"
    TIMEOUT 1200
    LABELS "python")
endif()

# B5 parity at 384x1248: generates its fixtures (~165 MB) when it runs. Hidden from the default Catch2
# discovery ([.] tag); run with `ctest -L slow`.
if(TARGET test_parity_b5)
  add_test(NAME parity_b5 COMMAND test_parity_b5 "[slow]")
  set_tests_properties(parity_b5 PROPERTIES LABELS "slow" TIMEOUT 900)
endif()
