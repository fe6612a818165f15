# docs/architecture.md's module diagram is the one generated from MOPT_MODULES
# (cmake/check_layout.cmake): run with -DSRC=<source tree> -P.
cmake_minimum_required(VERSION 3.22)
include(${SRC}/cmake/check_layout.cmake)
mopt_module_graph(expected)
file(READ ${SRC}/docs/architecture.md doc)
string(REGEX MATCH "<!-- module-graph: begin -->\n```mermaid\n(.*)```\n<!-- module-graph: end -->" _ "${doc}")
if(NOT CMAKE_MATCH_1 STREQUAL expected)
  message(FATAL_ERROR "docs/architecture.md's module graph is out of date; between its "
    "module-graph markers it should read:\n```mermaid\n${expected}```")
endif()
