# psom's CMake package: the header-only C++17 library as the imported target psom::psom.
#
#   find_package(psom CONFIG REQUIRED)    # psom_DIR: python -c "import psom; print(psom.get_cmake_dir())"
#   target_link_libraries(app PRIVATE psom::psom)
#
# Relocatable and the same file in both places it is found: a source checkout
# (cpp/cmake next to cpp/include) and an installed psom (site-packages/psom/cmake
# next to site-packages/psom/include): the headers are always ../include from here.
get_filename_component(_psom_include "${CMAKE_CURRENT_LIST_DIR}/../include" ABSOLUTE)
if(NOT EXISTS "${_psom_include}/psom/psom.hpp")
  set(psom_FOUND FALSE)
  set(psom_NOT_FOUND_MESSAGE
      "psom's headers are not at ${_psom_include}/psom (expected next to ${CMAKE_CURRENT_LIST_DIR}); "
      "reinstall psom, or point psom_DIR at the output of: python -c \"import psom; print(psom.get_cmake_dir())\"")
  return()
endif()

include(CMakeFindDependencyMacro)
find_dependency(Threads)  # the batch drivers run over std::thread

if(NOT TARGET psom::psom)
  add_library(psom::psom INTERFACE IMPORTED)
  set_target_properties(psom::psom PROPERTIES
    INTERFACE_INCLUDE_DIRECTORIES "${_psom_include}"
    INTERFACE_COMPILE_FEATURES cxx_std_17
    INTERFACE_LINK_LIBRARIES Threads::Threads)
endif()
set(psom_INCLUDE_DIR "${_psom_include}")
unset(_psom_include)
