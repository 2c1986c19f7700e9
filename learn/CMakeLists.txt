# The unity batches are named (UNITY_GROUP), not counted: a file split in two stays in its batch,
# so the code that inlines across files, and with it every figure's last bit, stays as it was.
set(blocks_learn_batch0 src/data.cpp src/data_verify.cpp src/tokenizer.cpp src/metric.cpp src/layers.cpp src/optim.cpp
    src/baseline.cpp src/block_features.cpp src/baseline_names.cpp src/baseline_predictor.cpp src/lstm_engine.cpp)
set(blocks_learn_batch1 src/model_io.cpp src/train.cpp src/advice.cpp src/advice_reader.cpp src/grounding.cpp
    src/grounding_train.cpp src/grounded_advice.cpp src/grounding_io.cpp src/advice_model.cpp src/rng.cpp
    src/region_classifier.cpp)
set(blocks_learn_batch2 src/bootstrap.cpp src/json_strict.cpp)
add_library(blocks_learn ${blocks_learn_batch0} ${blocks_learn_batch1} ${blocks_learn_batch2})
set_target_properties(blocks_learn PROPERTIES UNITY_BUILD_MODE GROUP)
foreach(batch 0 1 2)
  set_source_files_properties(${blocks_learn_batch${batch}} PROPERTIES UNITY_GROUP learn_${batch})
endforeach()
target_include_directories(blocks_learn PUBLIC $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include> PRIVATE src)
target_link_libraries(blocks_learn
  PUBLIC Eigen3::Eigen nlohmann_json::nlohmann_json
  PRIVATE ZLIB::ZLIB OpenSSL::Crypto Threads::Threads $<BUILD_INTERFACE:blocks_warnings>)
# Its headers are C++20 (std::type_identity_t), so users of the installed package need it too.
target_compile_features(blocks_learn PUBLIC cxx_std_20)
# Eigen's own threading stays off: parallelism is across models, which keeps results independent
# of the thread count.
target_compile_definitions(blocks_learn PUBLIC EIGEN_DONT_PARALLELIZE)
# In unity batches (the top CMakeLists says why and what guards the figures); Eigen and
# nlohmann/json also parsed once, precompiled.
if(BLOCKS_PCH)
  target_precompile_headers(blocks_learn PRIVATE <Eigen/Dense> <nlohmann/json.hpp> <algorithm> <filesystem> <string> <vector>)
endif()

# The Eigen alignment these files are compiled with, recorded for the package's users. Eigen derives
# it from the instruction set, and the layout of learn::World and of Eigen's heap arrays follow it
# (abi/eigen_abi.h.in says how), so a user compiled for another -march must get the same values, or
# an error: the installed targets define them (below), and the generated header, which every public
# header holding Eigen types includes, checks them at compile time. The libraries' own files include
# it too, so a probe that read the wrong flags fails this build.
get_directory_property(blocks_abi_options COMPILE_OPTIONS)
separate_arguments(blocks_abi_flags NATIVE_COMMAND "${CMAKE_CXX_FLAGS}")
list(APPEND blocks_abi_flags ${blocks_abi_options})
set(BLOCKS_ARCH "")
foreach(flag IN LISTS blocks_abi_flags)  # the last -march wins, as on the compiler's command line
  if(flag MATCHES "^-march=(.+)$")
    set(BLOCKS_ARCH ${CMAKE_MATCH_1})
  endif()
endforeach()
# GCC names what -march=native (or no -march) means on this machine: "native (znver3)".
if(CMAKE_CXX_COMPILER_ID STREQUAL "GNU" AND (BLOCKS_ARCH STREQUAL "" OR BLOCKS_ARCH STREQUAL "native"))
  execute_process(COMMAND ${CMAKE_CXX_COMPILER} ${blocks_abi_flags} -Q --help=target
                  OUTPUT_VARIABLE blocks_target_help ERROR_QUIET RESULT_VARIABLE blocks_target_rc)
  if(blocks_target_rc EQUAL 0 AND blocks_target_help MATCHES "\n[ \t]*-march=[ \t]*([^ \t\n]+)")
    if(BLOCKS_ARCH STREQUAL "")
      set(BLOCKS_ARCH ${CMAKE_MATCH_1})
    else()
      set(BLOCKS_ARCH "${BLOCKS_ARCH} (${CMAKE_MATCH_1})")
    endif()
  endif()
endif()
if(BLOCKS_ARCH STREQUAL "")
  set(BLOCKS_ARCH "the compiler's default")
endif()
set(blocks_probe_lib ${CMAKE_CURRENT_BINARY_DIR}/abi/eigen_abi_probe.a)
set(CMAKE_TRY_COMPILE_TARGET_TYPE STATIC_LIBRARY)  # compiled only: a sanitizer's runtime need not link
try_compile(blocks_probe_ok ${CMAKE_CURRENT_BINARY_DIR}/abi/probe SOURCES ${CMAKE_CURRENT_SOURCE_DIR}/abi/eigen_abi_probe.cpp
            COMPILE_DEFINITIONS ${blocks_abi_options} LINK_LIBRARIES Eigen3::Eigen
            CXX_STANDARD 20 CXX_STANDARD_REQUIRED ON CXX_EXTENSIONS OFF
            OUTPUT_VARIABLE blocks_probe_output COPY_FILE ${blocks_probe_lib})
unset(CMAKE_TRY_COMPILE_TARGET_TYPE)
if(blocks_probe_ok)
  file(STRINGS ${blocks_probe_lib} blocks_probe REGEX "BLOCKS_EIGEN_ABI:")
endif()
if(NOT blocks_probe MATCHES "BLOCKS_EIGEN_ABI:([0-9]+):([0-9]+):([0-9]+):([01]):")
  message(FATAL_ERROR "Could not read Eigen's alignment from learn/abi/eigen_abi_probe.cpp:\n${blocks_probe_output}")
endif()
set(BLOCKS_EIGEN_MAX_STATIC_ALIGN_BYTES ${CMAKE_MATCH_1})
set(BLOCKS_EIGEN_MAX_ALIGN_BYTES ${CMAKE_MATCH_2})
set(BLOCKS_EIGEN_DEFAULT_ALIGN_BYTES ${CMAKE_MATCH_3})
set(BLOCKS_EIGEN_MALLOC_ALREADY_ALIGNED ${CMAKE_MATCH_4})
# For the package's config file (AdviceBlocks_ARCH, ...).
foreach(var BLOCKS_ARCH BLOCKS_EIGEN_MAX_STATIC_ALIGN_BYTES BLOCKS_EIGEN_MAX_ALIGN_BYTES BLOCKS_EIGEN_DEFAULT_ALIGN_BYTES)
  set(${var} ${${var}} PARENT_SCOPE)
endforeach()
message(STATUS "Eigen alignment of the libraries (${BLOCKS_ARCH}): static ${BLOCKS_EIGEN_MAX_STATIC_ALIGN_BYTES}, "
               "heap ${BLOCKS_EIGEN_DEFAULT_ALIGN_BYTES} bytes")
configure_file(abi/eigen_abi.h.in ${CMAKE_CURRENT_BINARY_DIR}/include/blocks/learn/eigen_abi.h @ONLY)
target_include_directories(blocks_learn PUBLIC $<BUILD_INTERFACE:${CMAKE_CURRENT_BINARY_DIR}/include>)
install(FILES ${CMAKE_CURRENT_BINARY_DIR}/include/blocks/learn/eigen_abi.h DESTINATION ${CMAKE_INSTALL_INCLUDEDIR}/blocks/learn)
# Only the installed targets pin them: this build's own files all have the libraries' flags, and a
# definition here would also change what their precompiled headers were built with.
target_compile_definitions(blocks_learn INTERFACE
  $<INSTALL_INTERFACE:EIGEN_MAX_STATIC_ALIGN_BYTES=${BLOCKS_EIGEN_MAX_STATIC_ALIGN_BYTES}>
  $<INSTALL_INTERFACE:EIGEN_MAX_ALIGN_BYTES=${BLOCKS_EIGEN_MAX_ALIGN_BYTES}>)
