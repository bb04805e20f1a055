# The C++ control-loop example: a program that uses psom from C++ without Python.
#
#   python examples/cpp/make_model.py puma_pose.npz           # train and save (Python)
#   cmake -S examples/cpp -B build-example -DCMAKE_BUILD_TYPE=Release \
#         -Dpsom_DIR="$(python -c 'import psom; print(psom.get_cmake_dir())')"
#   cmake --build build-example
#   build-example/psom_control_loop puma_pose.npz
cmake_minimum_required(VERSION 3.15)
project(psom_control_loop LANGUAGES CXX)

if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release)
endif()

find_package(psom CONFIG REQUIRED)

add_executable(psom_control_loop control_loop.cpp)
target_link_libraries(psom_control_loop PRIVATE psom::psom)
# IEEE arithmetic as psom's Python extension is built (no FMA contraction, no fast-math),
# so the answers agree with Python's to rounding
if(CMAKE_CXX_COMPILER_ID MATCHES "GNU|Clang")
  target_compile_options(psom_control_loop PRIVATE -ffp-contract=off)
endif()
# The evaluation picks its AVX2/FMA kernels at run time, so a portable build is already
# vectorised; -march=native (off by default) measured slower here: completion p50 14.3-14.5 us
# against 11.0-11.1 us portable (3^6 Puma model, 2-core AMD EPYC, same session). It changes
# no result beyond rounding, only the speed.
option(PSOM_EXAMPLE_NATIVE "compile for this machine's CPU (-march=native)" OFF)
if(PSOM_EXAMPLE_NATIVE)
  include(CheckCXXCompilerFlag)
  check_cxx_compiler_flag(-march=native PSOM_HAS_MARCH_NATIVE)
  if(PSOM_HAS_MARCH_NATIVE)
    target_compile_options(psom_control_loop PRIVATE -march=native)
  endif()
endif()
