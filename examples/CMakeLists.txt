# The example program, and a tiny consumer project: configure this folder on its own with
# -DCMAKE_PREFIX_PATH=<mopt install prefix> (tests/install.cmake does), or add it to the mopt build
# with -DMOPT_BUILD_EXAMPLES=ON.
cmake_minimum_required(VERSION 3.22)
project(mopt_examples LANGUAGES CXX)
set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)

if(TARGET mopt)
  set(MOPT_LIB mopt)
else()
  find_package(mopt REQUIRED)
  set(MOPT_LIB mopt::mopt)
endif()

add_executable(mopt_embed embed.cc)
target_link_libraries(mopt_embed PRIVATE ${MOPT_LIB})

add_executable(mopt_lidar lidar.cc)
target_link_libraries(mopt_lidar PRIVATE ${MOPT_LIB})

add_executable(mopt_run_sequence run_sequence.cc)
target_link_libraries(mopt_run_sequence PRIVATE ${MOPT_LIB})
