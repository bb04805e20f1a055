# psom: the Python package's compiled core (psom._core, nanobind) and the header-only C++17
# library (cpp/include/psom, CMake target psom::psom). Built by scikit-build-core at install
# time (pyproject.toml); CMake, Ninja and nanobind come from the package index then.
cmake_minimum_required(VERSION 3.18...3.31)
# the version of pyproject.toml when scikit-build-core configures, else the fallback
if(DEFINED SKBUILD_PROJECT_VERSION AND NOT SKBUILD_PROJECT_VERSION STREQUAL "")
  set(PSOM_VERSION ${SKBUILD_PROJECT_VERSION})
else()
  set(PSOM_VERSION 0.1.0)
endif()
project(psom LANGUAGES CXX VERSION ${PSOM_VERSION})

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release)
endif()

# The header-only library: usable from C++ without Python.
add_library(psom INTERFACE)
add_library(psom::psom ALIAS psom)
target_include_directories(psom INTERFACE
  $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/cpp/include>
  $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
target_compile_features(psom INTERFACE cxx_std_17)

if(SKBUILD)
  find_package(Python 3.10 COMPONENTS Interpreter Development.Module REQUIRED)
  find_package(nanobind CONFIG REQUIRED)
  find_package(Threads REQUIRED)
  file(GLOB PSOM_CORE_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/psom/_core/*.cpp)
  # NOMINSIZE: optimise for speed (-O3), not size; no -march=native: the wheel must run on
  # any x86-64 / aarch64 CPU, and the results may not depend on the CPU beyond rounding.
  # No -ffast-math either: the search's rules compare costs and must see IEEE arithmetic.
  nanobind_add_module(_core NOMINSIZE ${PSOM_CORE_SOURCES})
  target_link_libraries(_core PRIVATE psom Threads::Threads)
  if(CMAKE_CXX_COMPILER_ID MATCHES "GNU|Clang")
    target_compile_options(_core PRIVATE -O3 -fno-math-errno -ffp-contract=off)
  endif()
  install(TARGETS _core LIBRARY DESTINATION psom)
  # The headers and the CMake package inside the Python package, site-packages/psom/{include,
  # cmake} (psom.get_include(), psom.get_cmake_dir()): the same relative layout as cpp/ in
  # the source tree, so the one relocatable psomConfig.cmake serves both.
  include(CMakePackageConfigHelpers)
  install(DIRECTORY cpp/include/psom DESTINATION psom/include FILES_MATCHING PATTERN "*.hpp")
  write_basic_package_version_file("${CMAKE_CURRENT_BINARY_DIR}/psomConfigVersion.cmake"
    VERSION "${PROJECT_VERSION}" COMPATIBILITY SameMinorVersion ARCH_INDEPENDENT)
  install(FILES cpp/cmake/psomConfig.cmake "${CMAKE_CURRENT_BINARY_DIR}/psomConfigVersion.cmake"
          DESTINATION psom/cmake)
endif()
