# What a user of the package does, offline: install the build tree into a fresh prefix, then
# configure, build and run the outside project against it. Run by ctest (tests/CMakeLists.txt):
#   cmake -DBUILD_DIR=... -DWORK_DIR=... -DOUTSIDE_DIR=... -DBUILD_TYPE=... -DGENERATOR=...
#         -DCXX_COMPILER=... [-DCXX_COMPILER_LAUNCHER=...] -DCXX_FLAGS=... -DLINKER_FLAGS=... -P run_outside.cmake
cmake_minimum_required(VERSION 3.25)

set(prefix ${WORK_DIR}/prefix)
set(outside_build ${WORK_DIR}/outside-build)
# Fresh every time: a header or config left by an earlier run must not hide a missing one.
file(REMOVE_RECURSE ${WORK_DIR})

execute_process(COMMAND ${CMAKE_COMMAND} --install ${BUILD_DIR} --prefix ${prefix}
                OUTPUT_QUIET COMMAND_ERROR_IS_FATAL ANY)

set(launcher "")
if(CXX_COMPILER_LAUNCHER)
  set(launcher -DCMAKE_CXX_COMPILER_LAUNCHER=${CXX_COMPILER_LAUNCHER})
endif()
execute_process(COMMAND ${CMAKE_COMMAND} -S ${OUTSIDE_DIR} -B ${outside_build} -G ${GENERATOR}
                        -DCMAKE_BUILD_TYPE=${BUILD_TYPE} -DCMAKE_PREFIX_PATH=${prefix}
                        -DCMAKE_CXX_COMPILER=${CXX_COMPILER} ${launcher}
                        -DCMAKE_CXX_FLAGS=${CXX_FLAGS} -DCMAKE_EXE_LINKER_FLAGS=${LINKER_FLAGS}
                COMMAND_ERROR_IS_FATAL ANY)
# The package must come from this prefix, not from an earlier system-wide install.
load_cache(${outside_build} READ_WITH_PREFIX outside_ AdviceBlocks_DIR)
cmake_path(IS_PREFIX prefix "${outside_AdviceBlocks_DIR}" from_prefix)
if(NOT from_prefix)
  message(FATAL_ERROR "AdviceBlocks was found in ${outside_AdviceBlocks_DIR}, not under ${prefix}")
endif()

execute_process(COMMAND ${CMAKE_COMMAND} --build ${outside_build} COMMAND_ERROR_IS_FATAL ANY)
execute_process(COMMAND ${outside_build}/outside WORKING_DIRECTORY ${outside_build} COMMAND_ERROR_IS_FATAL ANY)

# The Python package, where it was built, imports from the prefix alone and works there.
if(PYTHON)
  execute_process(COMMAND ${CMAKE_COMMAND} -E env --unset=PYTHONPATH "PYTHONPATH=${prefix}/${PYTHON_DIR}"
                          ${PYTHON} -c "import advice_blocks as ab, numpy as np; assert ab.__file__.startswith('${prefix}/'), ab.__file__; \
img = ab.render(np.array([[0.0, 0.0762, 0.0], [0.3, 0.0762, 0.3]]), size=64); assert img.shape == (64, 64, 3); print('installed advice_blocks: ok')"
                  WORKING_DIRECTORY ${WORK_DIR} COMMAND_ERROR_IS_FATAL ANY)
endif()
