# Users whose flags would lay the package's types out otherwise than its libraries get a
# compile-time error naming the value, not a crash: each case compiles uses_world.cpp against the
# installed package (run by run_outside.cmake) and fails the configure when it turns out otherwise.
cmake_minimum_required(VERSION 3.25)
project(layout LANGUAGES CXX)
find_package(AdviceBlocks REQUIRED)
set(CMAKE_TRY_COMPILE_TARGET_TYPE STATIC_LIBRARY)  # compiled only

# An -march whose Eigen alignment is not the package's: SSE4.2's 16 bytes, or AVX2's 32 for a
# package of 16.
if(AdviceBlocks_EIGEN_MAX_STATIC_ALIGN_BYTES EQUAL 16)
  set(other_march -mavx2)
  set(other_static 32)
else()
  set(other_march -march=x86-64-v2)
  set(other_static 16)
endif()
get_target_property(eigen_include Eigen3::Eigen INTERFACE_INCLUDE_DIRECTORIES)
get_target_property(include_dir AdviceBlocks::learn INTERFACE_INCLUDE_DIRECTORIES)  # PREFIX/include

# NAME EXPECT (compiles, or a regex of the error) [LINK target] FLAGS...: FLAGS as the user's
# CMAKE_CXX_FLAGS, which come after the targets' definitions on the compile line.
function(layout_case name expect)
  cmake_parse_arguments(PARSE_ARGV 2 arg "" "LINK" "FLAGS")
  list(JOIN arg_FLAGS " " flags)
  set(use "")
  set(includes "")
  if(arg_LINK)
    set(use LINK_LIBRARIES ${arg_LINK})
  else()  # the headers alone, as a project not using CMake includes them: no definitions
    list(TRANSFORM eigen_include PREPEND -I OUTPUT_VARIABLE includes)
    list(JOIN includes " " includes)
    set(includes "-I${include_dir} ${includes}")
  endif()
  set(CMAKE_CXX_FLAGS "${CMAKE_CXX_FLAGS} ${includes} ${flags}")  # this function's scope; try_compile passes it on
  try_compile(ok ${CMAKE_BINARY_DIR}/${name} SOURCES ${CMAKE_CURRENT_SOURCE_DIR}/uses_world.cpp ${use}
              CXX_STANDARD 20 CXX_STANDARD_REQUIRED ON OUTPUT_VARIABLE out)
  if(expect STREQUAL "compiles")
    if(NOT ok)
      message(FATAL_ERROR "${name}: does not compile with ${flags}:\n${out}")
    endif()
  elseif(ok)
    message(FATAL_ERROR "${name}: compiles with ${flags}, where its types are laid out otherwise than the package's")
  elseif(NOT out MATCHES "${expect}")
    message(FATAL_ERROR "${name}: fails with ${flags}, but not saying \"${expect}\":\n${out}")
  endif()
  message(STATUS "${name}: as expected (${flags})")
endfunction()

set(package_static ${AdviceBlocks_EIGEN_MAX_STATIC_ALIGN_BYTES})
# The targets pin the package's alignment whatever the user's -march up to the package's own
# (x86-64-v2, SSE4.2, is wider only than plain x86-64, whose 16 bytes it shares)...
layout_case(targets_other_march compiles LINK AdviceBlocks::learn FLAGS -march=x86-64-v2)
# ... unless the user redefines it (0: no static alignment; Eigen caps a larger value at the pinned
# EIGEN_MAX_ALIGN_BYTES).
layout_case(targets_redefined
  "compiled with EIGEN_MAX_STATIC_ALIGN_BYTES=0 but the package's libraries with EIGEN_MAX_STATIC_ALIGN_BYTES=${package_static}"
  LINK AdviceBlocks::learn FLAGS -DEIGEN_MAX_STATIC_ALIGN_BYTES=0)
# Without the targets, another -march is named with its value.
layout_case(headers_other_march
  "compiled with EIGEN_MAX_STATIC_ALIGN_BYTES=${other_static} but the package's libraries with EIGEN_MAX_STATIC_ALIGN_BYTES=${package_static} \\(-march="
  FLAGS ${other_march})
# A wider instruction set than the package's raises Eigen's heap alignment, which no definition
# pins: named too (a package built for AVX-512's 64 bytes has no wider one to try).
if(AdviceBlocks_EIGEN_MAX_ALIGN_BYTES LESS 64)
  layout_case(targets_wider_march "instruction set gives EIGEN_DEFAULT_ALIGN_BYTES=64" LINK AdviceBlocks::learn FLAGS -mavx512f)
endif()
