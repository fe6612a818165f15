# scripts/mopt_dask.py on a local Dask cluster (python3-distributed, installed by scripts/setup.sh).
find_program(MOPT_PYTHON3 NAMES python3 PATHS /usr/bin NO_DEFAULT_PATH)
if(MOPT_PYTHON3)
  add_test(NAME dask_local_cluster
    COMMAND ${MOPT_PYTHON3} -m pytest -q -p no:cacheprovider ${CMAKE_CURRENT_SOURCE_DIR}/dask
    WORKING_DIRECTORY ${CMAKE_SOURCE_DIR})
  set_tests_properties(dask_local_cluster PROPERTIES
    ENVIRONMENT "MOPT_CLI=$<TARGET_FILE:mopt_cli>;PYTHONPATH=${CMAKE_BINARY_DIR}/python"
    TIMEOUT 900 LABELS "python")
endif()
