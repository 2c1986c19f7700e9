cmake_minimum_required(VERSION 3.25)
project(advice_blocks VERSION 0.1.0 LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
# Position-independent code: the libraries are static and also link into the Python module (a
# shared object). No semantic interposition, so a function still inlines within its own file as it
# would in an executable.
set(CMAKE_POSITION_INDEPENDENT_CODE ON)
if(CMAKE_CXX_COMPILER_ID STREQUAL "GNU")
  add_compile_options(-fno-semantic-interposition)
endif()
include(GNUInstallDirs)
# ccache when installed, unless a launcher was chosen (-DCMAKE_CXX_COMPILER_LAUNCHER=...; an empty
# one turns it off; CCACHE_DISABLE=1 bypasses it for one build).
if(NOT DEFINED CMAKE_CXX_COMPILER_LAUNCHER AND NOT DEFINED ENV{CMAKE_CXX_COMPILER_LAUNCHER})
  find_program(BLOCKS_CCACHE ccache)
  if(BLOCKS_CCACHE)
    set(CMAKE_CXX_COMPILER_LAUNCHER ${BLOCKS_CCACHE})
  endif()
endif()
# A build from nothing in minutes (docs/RESULTS.md, "Building from nothing"). Unity build: the
# files of the program, the tests, learn and agent compile in batches, so the heavy headers (CLI11,
# nlohmann/json, Eigen) are parsed and their templates instantiated and optimized once a batch
# rather than once a file (-DCMAKE_UNITY_BUILD=OFF: one file at a time). GCC contracts a*b+c to an
# FMA even in ISO C++, so what inlines across files can move a number's last bit, and every figure
# is reproduced byte for byte: learn's and agent's batches were checked to train and evaluate every
# family to the same bytes (RESULTS), and the golden tests guard it when a batch's files change.
# sim and render stay one file at a time (little to gain). Precompiled headers change no code.
if(NOT DEFINED CMAKE_UNITY_BUILD)
  set(CMAKE_UNITY_BUILD ON)
endif()
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

option(BLOCKS_BUILD_TESTS "Build the GoogleTest suite" ON)
option(BLOCKS_PCH "Precompile the heavy third-party headers (Eigen, nlohmann/json, GoogleTest)" ON)
option(BLOCKS_SANITIZE "Build with AddressSanitizer and UBSan" OFF)
option(BLOCKS_SANITIZE_THREAD "Build with ThreadSanitizer (the LSTM engine, simulate --jobs)" OFF)
option(BLOCKS_WERROR "Treat warnings as errors (on in CI)" OFF)
option(BLOCKS_FUZZ "Build the libFuzzer targets (clang; tools/scripts/fuzz.sh)" OFF)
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
# With a precompiled header GCC 12 no longer treats the inlined libstdc++ code as a system header's
# and reports its known false positives there (std::string's memcpy bounds; none in this project's
# code: a file compiled without the header gives none). That family is off where the header is
# used; -DBLOCKS_PCH=OFF keeps it, and the ASan runs check bounds at run time.
if(BLOCKS_PCH AND CMAKE_CXX_COMPILER_ID STREQUAL "GNU")
  target_compile_options(blocks_warnings INTERFACE -Wno-stringop-overflow -Wno-stringop-overread -Wno-array-bounds)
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
if(BLOCKS_FUZZ)
  if(NOT CMAKE_CXX_COMPILER_ID STREQUAL "Clang")
    message(FATAL_ERROR "BLOCKS_FUZZ needs clang (CXX=clang++)")
  endif()
  add_compile_options(-fsanitize=fuzzer-no-link,address,undefined -fno-omit-frame-pointer)
  add_link_options(-fsanitize=address,undefined)
endif()
if(BLOCKS_SANITIZE_THREAD)
  add_compile_options(-fsanitize=thread)
  add_link_options(-fsanitize=thread)
endif()

find_package(Eigen3 3.4 REQUIRED NO_MODULE)
find_package(nlohmann_json 3.11 REQUIRED)
find_package(CLI11 REQUIRED)
find_package(ZLIB REQUIRED)
# SHA-256 of the corpus files against SHA256SUMS (libssl-dev's libcrypto).
find_package(OpenSSL REQUIRED COMPONENTS Crypto)
find_package(Threads REQUIRED)
find_package(PkgConfig REQUIRED)
# Bullet's installed CMake config carries relative include paths on Debian 12; pkg-config is right.
pkg_check_modules(BULLET REQUIRED IMPORTED_TARGET bullet)

add_subdirectory(learn)
add_subdirectory(render)
add_subdirectory(sim)
add_subdirectory(tools)
add_subdirectory(bench)

# The installable package: `cmake --install build --prefix P`, then find_package(AdviceBlocks) gives
# AdviceBlocks::learn, ::sim, ::render, ::render_scene, ::agent (tests/package/ checks it).
foreach(lib learn sim render render_scene agent)
  set_target_properties(blocks_${lib} PROPERTIES EXPORT_NAME ${lib})
endforeach()
# The targets add no -march to their users' compile lines (their "native" would be the user's
# machine): the Eigen alignment the libraries were built with is pinned and checked instead
# (learn/CMakeLists.txt). The libraries themselves run only where their instruction set does:
# -DBLOCKS_NATIVE=OFF for a package other machines use (docs/API.md, "Building against the package").
install(TARGETS blocks_learn blocks_sim blocks_render blocks_render_scene blocks_agent
  EXPORT AdviceBlocksTargets INCLUDES DESTINATION ${CMAKE_INSTALL_INCLUDEDIR})
install(DIRECTORY learn/include/ sim/include/ render/include/ tools/agent/include/ TYPE INCLUDE)
install(TARGETS blocks)
set(BLOCKS_PACKAGE_DIR ${CMAKE_INSTALL_LIBDIR}/cmake/AdviceBlocks)
install(EXPORT AdviceBlocksTargets NAMESPACE AdviceBlocks:: DESTINATION ${BLOCKS_PACKAGE_DIR})
include(CMakePackageConfigHelpers)
configure_package_config_file(cmake/AdviceBlocksConfig.cmake.in ${PROJECT_BINARY_DIR}/AdviceBlocksConfig.cmake
  INSTALL_DESTINATION ${BLOCKS_PACKAGE_DIR})
# Before 1.0 a minor version may change the API.
write_basic_package_version_file(${PROJECT_BINARY_DIR}/AdviceBlocksConfigVersion.cmake
  COMPATIBILITY SameMinorVersion)
install(FILES ${PROJECT_BINARY_DIR}/AdviceBlocksConfig.cmake ${PROJECT_BINARY_DIR}/AdviceBlocksConfigVersion.cmake
  DESTINATION ${BLOCKS_PACKAGE_DIR})

if(BLOCKS_BUILD_TESTS)
  enable_testing()
  find_package(GTest REQUIRED)
  include(GoogleTest)
  add_subdirectory(tests)
endif()
