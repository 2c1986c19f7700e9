cmake_minimum_required(VERSION 3.25)
project(advice_blocks VERSION 0.1.0 LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

option(BLOCKS_BUILD_TESTS "Build the GoogleTest suite" ON)
option(BLOCKS_SANITIZE "Build with AddressSanitizer and UBSan" OFF)
option(BLOCKS_WERROR "Treat warnings as errors (on in CI)" OFF)
# The training kernels are Eigen GEMMs; AVX2/FMA roughly doubles their speed. Off for portable
# binaries. Results stay deterministic for a given build.
option(BLOCKS_NATIVE "Compile for the build machine's CPU (-march=native)" ON)

add_library(blocks_warnings INTERFACE)
target_compile_options(blocks_warnings INTERFACE -Wall -Wextra -Wpedantic -Wshadow -Wnon-virtual-dtor)
# GCC 12 reports false positives inside libstdc++ and the AVX-512 intrinsics Eigen inlines
# (GCC bugs 105651, 105593); they are not in this project's code.
if(CMAKE_CXX_COMPILER_ID STREQUAL "GNU")
  target_compile_options(blocks_warnings INTERFACE -Wno-restrict -Wno-maybe-uninitialized)
endif()
if(BLOCKS_WERROR)
  target_compile_options(blocks_warnings INTERFACE -Werror)
endif()
if(BLOCKS_NATIVE)
  add_compile_options(-march=native)
endif()
if(BLOCKS_SANITIZE)
  add_compile_options(-fsanitize=address,undefined -fno-omit-frame-pointer)
  add_link_options(-fsanitize=address,undefined)
endif()

find_package(Eigen3 3.4 REQUIRED NO_MODULE)
find_package(nlohmann_json 3.11 REQUIRED)
find_package(CLI11 REQUIRED)
find_package(ZLIB REQUIRED)
find_package(Threads REQUIRED)
find_package(PkgConfig REQUIRED)
# Bullet's installed CMake config carries relative include paths on Debian 12; pkg-config is right.
pkg_check_modules(BULLET REQUIRED IMPORTED_TARGET bullet)

add_subdirectory(learn)
add_subdirectory(render)
add_subdirectory(sim)
add_subdirectory(tools)
add_subdirectory(bench)

if(BLOCKS_BUILD_TESTS)
  enable_testing()
  find_package(GTest REQUIRED)
  include(GoogleTest)
  add_subdirectory(tests)
endif()
