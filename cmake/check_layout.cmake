# The source layout rules, checked at configure time (and by the ctest layout_check_rejects, which
# runs this file with `cmake -DMOPT_LAYOUT_ROOT=<tree> -P` on broken trees):
#  1. every op of graphs/schema/mopt.fbs's OpAttributes union has runtime/src/core/ops/<op>.cc,
#     kernels/reference/<op>.*, kernels/cpu/<op>* and tests/test_op_<op>.cc, where <op> is the op's
#     snake_case name or, for files holding several ops, the file named in MOPT_MULTI_OP_FILES;
#  2. nothing under kernels/ includes a header of runtime/src: kernels take their parameters from
#     kernels/op_params.h (which includes the structs generated from the schema, op_attributes.h)
#     and stand below the graph.
# mopt_check_layout(root) ends the configure step with a message naming every broken rule.

# Files that hold several ops: file stem, then the ops it holds.
cmake_policy(SET CMP0057 NEW)
set(MOPT_MULTI_OP_FILES "activations:Relu,LeakyRelu,Sigmoid" "resize:ResizeNearest,ResizeBilinear")

function(mopt_snake_case name out)
  string(REPLACE "RoI" "Roi" s "${name}")
  string(REGEX REPLACE "([a-z0-9])([A-Z])" "\\1_\\2" s "${s}")
  string(REGEX REPLACE "([A-Z])([A-Z][a-z])" "\\1_\\2" s "${s}")
  string(TOLOWER "${s}" s)
  set(${out} "${s}" PARENT_SCOPE)
endfunction()

function(mopt_check_layout root)
  set(problems "")
  file(READ "${root}/graphs/schema/mopt.fbs" schema)
  string(REGEX MATCH "union OpAttributes[^{]*{([^}]*)}" _ "${schema}")
  string(REGEX REPLACE "[ \n\r]" "" body "${CMAKE_MATCH_1}")
  string(REPLACE "," ";" ops "${body}")
  list(REMOVE_ITEM ops "")
  if(NOT ops)
    list(APPEND problems "graphs/schema/mopt.fbs: no OpAttributes union found")
  endif()
  foreach(op ${ops})
    mopt_snake_case(${op} stem)
    foreach(entry ${MOPT_MULTI_OP_FILES})
      string(REPLACE ":" ";" parts "${entry}")
      list(GET parts 1 members)
      string(REPLACE "," ";" members "${members}")
      if(op IN_LIST members)
        list(GET parts 0 stem)
      endif()
    endforeach()
    foreach(pattern "runtime/src/core/ops/${stem}.cc" "kernels/reference/${stem}.*" "kernels/cpu/${stem}*"
            "tests/test_op_${stem}.cc")
      file(GLOB hits "${root}/${pattern}")
      if(NOT hits)
        list(APPEND problems "op ${op}: no ${pattern}")
      endif()
    endforeach()
  endforeach()
  file(GLOB_RECURSE kernel_files "${root}/kernels/*.h" "${root}/kernels/*.cc")
  foreach(f ${kernel_files})
    file(STRINGS "${f}" includes REGEX "^[ \t]*#[ \t]*include[ \t]*\"")
    foreach(line ${includes})
      string(REGEX MATCH "\"([^\"]+)\"" _ "${line}")
      set(header "${CMAKE_MATCH_1}")
      if(NOT header MATCHES "^(kernels|mopt)/" AND NOT header STREQUAL "op_attributes.h")
        file(RELATIVE_PATH rel "${root}" "${f}")
        list(APPEND problems "${rel}: includes \"${header}\" (kernels/ may include only kernels/ and mopt/)")
      endif()
    endforeach()
  endforeach()
  if(problems)
    string(REPLACE ";" "\n  " text "${problems}")
    message(FATAL_ERROR "source layout (cmake/check_layout.cmake):\n  ${text}")
  endif()
endfunction()

if(CMAKE_SCRIPT_MODE_FILE AND MOPT_LAYOUT_ROOT)
  mopt_check_layout("${MOPT_LAYOUT_ROOT}")
endif()
