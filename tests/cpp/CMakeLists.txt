# The C++ programs the tests run, as the targets of one build: tests/conftest.py configures it
# once per checkout and compiler (under build/tests-cpp, with Ninja where the test extra put
# it) and builds every target in one parallel `cmake --build`, in the background from the
# end of the collection on, while the Python tests run; a test that needs a program waits for
# the build (tests/conftest.py: the cpp_build fixture). Ninja tracks the headers each program
# includes, so a later run rebuilds exactly what a change in cpp/include or here touched.
#
# Each program keeps the flags its test states: the bit checks build one source at several
# optimisation levels and with the portable kernels only (PSOM_NO_AVX2), as separate targets
# here (one build, compiled in parallel, none twice).
cmake_minimum_required(VERSION 3.15...3.31)  # policies up to 3.31: -std=c++17 itself, not the default gnu++17
project(psom_test_programs LANGUAGES CXX)

set(PSOM_INCLUDE "" CACHE PATH "psom's public headers (python -c 'import psom; print(psom.get_include())')")
if(NOT EXISTS "${PSOM_INCLUDE}/psom/psom.hpp")
  message(FATAL_ERROR "PSOM_INCLUDE=${PSOM_INCLUDE} holds no psom/psom.hpp")
endif()
find_package(Threads REQUIRED)

# psom_test_program(NAME SOURCE FLAGS...): one program, C++17 without extensions, the headers
# as a plain include directory (not a system one: -Werror sees their warnings)
function(psom_test_program name source)
  add_executable(${name} ${source})
  target_include_directories(${name} PRIVATE "${PSOM_INCLUDE}")
  target_compile_features(${name} PRIVATE cxx_std_17)
  set_target_properties(${name} PROPERTIES CXX_EXTENSIONS OFF)
  target_compile_options(${name} PRIVATE ${ARGN})
  target_link_libraries(${name} PRIVATE Threads::Threads)
endfunction()

if(CMAKE_CXX_COMPILER_ID MATCHES "GNU|Clang")
  set(strict -Wall -Wextra -Werror)
  set(ieee -ffp-contract=off)  # IEEE arithmetic as psom's extension is built: no FMA contraction
endif()

# tests/test_cpp_api.py, tests/test_cpp_kernel.py: the loader (psom::load_model), its answers
# compared byte for byte; -O1 costs 0.5 s more to compile than -O0 and runs the kernel
# loader's LU of 650 samples several times faster
psom_test_program(model_probe model_probe.cpp -O1 ${strict})
# tests/test_core.py (Local-PSOM), tests/test_cpp_kernel.py (KernelPSOM): completions compared
# with Python's (statuses and iterations equal, values to rounding)
psom_test_program(completion_probe completion_probe.cpp -O1 ${strict} ${ieee})
# tests/test_core.py: the evaluation's bits at two optimisation levels and with the portable
# kernels only
psom_test_program(evaluation_bits_O2 evaluation_bits.cpp -O2 ${ieee})
psom_test_program(evaluation_bits_O1 evaluation_bits.cpp -O1 ${ieee})
psom_test_program(evaluation_bits_O1_portable evaluation_bits.cpp -O1 -DPSOM_NO_AVX2 ${ieee})
# tests/test_kernel.py: the kernel evaluation's bits with and without AVX2, at two levels
psom_test_program(kernel_bits_O2 kernel_bits.cpp -O2 ${ieee})
psom_test_program(kernel_bits_O1_portable kernel_bits.cpp -O1 -DPSOM_NO_AVX2 ${ieee})

# tests/test_cpp_api.py: the control-loop example (examples/cpp) as a user builds it, with its
# own CMakeLists.txt (psom's CMake package through find_package, its default Release build)
set(PSOM_EXAMPLE_DIR "" CACHE PATH "examples/cpp, built too when set")
if(PSOM_EXAMPLE_DIR)
  add_subdirectory("${PSOM_EXAMPLE_DIR}" example)
endif()
