# The Python module `mopt` (docs/python.md): the pybind11 extension mopt._mopt and the package
# runtime/python/mopt/, assembled in <build>/python/mopt/ (put <build>/python on PYTHONPATH to use it from
# the build) and installed by `cmake --install` into MOPT_PYTHON_INSTALL_DIR (or by
# `pip install --no-build-isolation .`, see setup.py).
#
# For Debian's /usr/bin/python3 (a pyenv or other python3 earlier on PATH is not used): set
# MOPT_PYTHON to build for another interpreter. Without pybind11 (Debian pybind11-dev) the module is
# left out and the rest of the project builds as before.
option(MOPT_BUILD_PYTHON "Build the Python module (needs pybind11-dev and python3-dev)" ON)
if(NOT MOPT_BUILD_PYTHON)
  return()
endif()

set(MOPT_PYTHON /usr/bin/python3 CACHE FILEPATH "the Python interpreter the module is built for")
if(NOT EXISTS ${MOPT_PYTHON})
  message(STATUS "mopt python module: ${MOPT_PYTHON} not found, module not built")
  return()
endif()
set(Python_EXECUTABLE ${MOPT_PYTHON})
find_package(Python 3.8 COMPONENTS Interpreter Development.Module QUIET)
if(NOT Python_FOUND)
  message(STATUS "mopt python module: no Python development headers (python3-dev), module not built")
  return()
endif()
set(PYBIND11_FINDPYTHON ON)
find_package(pybind11 2.6 CONFIG QUIET)
if(NOT pybind11_FOUND)
  message(STATUS "mopt python module: pybind11 not found (apt-get install pybind11-dev), module not built")
  return()
endif()
message(STATUS "mopt python module: for ${Python_EXECUTABLE} (${Python_VERSION}), pybind11 ${pybind11_VERSION}")

set(MOPT_PY_DIR ${CMAKE_BINARY_DIR}/python/mopt)
file(GLOB MOPT_PY_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/*.cc)
# The module calls the same library code as the command (inspect_json, eval_job, mopt::Runner), so
# that it gives what the command gives.
pybind11_add_module(mopt_python MODULE NO_EXTRAS ${MOPT_PY_SOURCES})
set_target_properties(mopt_python PROPERTIES
  OUTPUT_NAME _mopt
  LIBRARY_OUTPUT_DIRECTORY ${MOPT_PY_DIR}
  CXX_VISIBILITY_PRESET hidden
  VISIBILITY_INLINES_HIDDEN ON)
add_dependencies(mopt_python mopt_schema)
target_include_directories(mopt_python PRIVATE
  ${CMAKE_SOURCE_DIR}/runtime/src ${CMAKE_SOURCE_DIR} ${MOPT_GEN_DIR})
target_link_libraries(mopt_python PRIVATE mopt mopt_synth nlohmann_json::nlohmann_json Eigen3::Eigen
  flatbuffers::flatbuffers)

# The pure-Python part, the stubs and the generated FlatBuffers code (mopt.fb, which the exporter
# imports from <build>/generated/python) next to the extension.
file(GLOB MOPT_PY_FILES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/mopt/*.py
  ${CMAKE_CURRENT_SOURCE_DIR}/mopt/*.pyi ${CMAKE_CURRENT_SOURCE_DIR}/mopt/py.typed)
set(MOPT_PY_COPIED)
foreach(f ${MOPT_PY_FILES})
  get_filename_component(n ${f} NAME)
  add_custom_command(OUTPUT ${MOPT_PY_DIR}/${n}
    COMMAND ${CMAKE_COMMAND} -E copy_if_different ${f} ${MOPT_PY_DIR}/${n}
    DEPENDS ${f})
  list(APPEND MOPT_PY_COPIED ${MOPT_PY_DIR}/${n})
endforeach()
add_custom_command(OUTPUT ${MOPT_PY_DIR}/fb/Graph.py
  COMMAND ${CMAKE_COMMAND} -E copy_directory ${MOPT_GEN_DIR}/python/mopt/fb ${MOPT_PY_DIR}/fb
  DEPENDS ${MOPT_GEN_DIR}/python/mopt/fb/Graph.py)
add_custom_target(mopt_python_files ALL DEPENDS ${MOPT_PY_COPIED} ${MOPT_PY_DIR}/fb/Graph.py)
add_dependencies(mopt_python_files mopt_schema)
add_dependencies(mopt_python mopt_python_files)

# cmake --install: into <prefix>/lib/python3.X/dist-packages (Debian's site directory for
# /usr/local; `cmake --install build --prefix /usr/local` makes `import mopt` work for
# /usr/bin/python3).
set(MOPT_PYTHON_INSTALL_DIR
  lib/python${Python_VERSION_MAJOR}.${Python_VERSION_MINOR}/dist-packages
  CACHE STRING "where `cmake --install` puts the mopt package (relative to the prefix)")
install(TARGETS mopt_python LIBRARY DESTINATION ${MOPT_PYTHON_INSTALL_DIR}/mopt)
install(FILES ${MOPT_PY_FILES} DESTINATION ${MOPT_PYTHON_INSTALL_DIR}/mopt)
install(DIRECTORY ${MOPT_GEN_DIR}/python/mopt/fb DESTINATION ${MOPT_PYTHON_INSTALL_DIR}/mopt
  PATTERN "__pycache__" EXCLUDE)

# The C++ side of python/benchmarks/bench_step.py (not built by default).
add_executable(mopt_bench_step EXCLUDE_FROM_ALL ${CMAKE_CURRENT_SOURCE_DIR}/benchmarks/step_cpp.cc)
set_target_properties(mopt_bench_step PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/python)
target_link_libraries(mopt_bench_step PRIVATE mopt)
