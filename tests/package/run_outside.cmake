# What a user of the package does, offline: install the build tree into a fresh prefix, then
# configure, build and run the outside project against it. Run by ctest (tests/CMakeLists.txt):
#   cmake -DBUILD_DIR=... -DWORK_DIR=... -DOUTSIDE_DIR=... -DBUILD_TYPE=... -DGENERATOR=...
#         -DCXX_COMPILER=... [-DCXX_COMPILER_LAUNCHER=...] -DCXX_FLAGS=... -DLINKER_FLAGS=...
#         [-DUSER_FLAGS=...] [-DBLOCKS=... -DMODELS=... -DSOURCE_DIR=...] [-DPYTHON=... -DPYTHON_DIR=...]
#         -P run_outside.cmake
# CXX_FLAGS are this build's (its sanitizers), USER_FLAGS the user's own choice (-march=x86-64-v2):
# the package's targets must add no -m flag of their own to either. With BLOCKS and MODELS, the
# example's episode is run beside `blocks episode` on the same instruction, both from SOURCE_DIR
# (so both find the corpus as a user there does), and their records must be the same.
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
string(STRIP "${CXX_FLAGS} ${USER_FLAGS}" flags)
execute_process(COMMAND ${CMAKE_COMMAND} -S ${OUTSIDE_DIR} -B ${outside_build} -G ${GENERATOR}
                        -DCMAKE_BUILD_TYPE=${BUILD_TYPE} -DCMAKE_PREFIX_PATH=${prefix}
                        -DCMAKE_CXX_COMPILER=${CXX_COMPILER} ${launcher} -DCMAKE_EXPORT_COMPILE_COMMANDS=ON
                        -DCMAKE_CXX_FLAGS=${flags} -DCMAKE_EXE_LINKER_FLAGS=${LINKER_FLAGS}
                COMMAND_ERROR_IS_FATAL ANY)
# The package must come from this prefix, not from an earlier system-wide install.
load_cache(${outside_build} READ_WITH_PREFIX outside_ AdviceBlocks_DIR)
cmake_path(IS_PREFIX prefix "${outside_AdviceBlocks_DIR}" from_prefix)
if(NOT from_prefix)
  message(FATAL_ERROR "AdviceBlocks was found in ${outside_AdviceBlocks_DIR}, not under ${prefix}")
endif()

# Every -m flag on the outside project's compile lines is one it chose itself: the package's
# targets bring none ("native" would be the user's machine, not the package's).
if(EXISTS ${outside_build}/compile_commands.json)
  file(READ ${outside_build}/compile_commands.json commands)
  string(REGEX MATCHALL "[ \"]-m[^ \"]+" used "${commands}")
  separate_arguments(chosen UNIX_COMMAND "${flags}")
  foreach(flag IN LISTS used)
    string(SUBSTRING "${flag}" 1 -1 flag)
    if(NOT flag IN_LIST chosen)
      message(FATAL_ERROR "the outside project's compile lines have ${flag}, which it did not ask for (its flags: ${flags})")
    endif()
  endforeach()
endif()

execute_process(COMMAND ${CMAKE_COMMAND} --build ${outside_build} COMMAND_ERROR_IS_FATAL ANY)
if(EXISTS ${outside_build}/outside)
  execute_process(COMMAND ${outside_build}/outside WORKING_DIRECTORY ${outside_build} COMMAND_ERROR_IS_FATAL ANY)
endif()

# The example's episode and the program's, on the same instruction with the same advice: the same
# record, every number to the last bit, but the seconds it took and the program's image list.
if(BLOCKS AND MODELS)
  set(episode_args --models ${MODELS} --split test --index 5 --advice "the target is in the lower left" --allow-unfinished)
  execute_process(COMMAND ${outside_build}/episode/episode ${episode_args} --out ${WORK_DIR}/example-episode
                  WORKING_DIRECTORY ${SOURCE_DIR} COMMAND_ERROR_IS_FATAL ANY)
  execute_process(COMMAND ${BLOCKS} episode ${episode_args} --size 64 --out ${WORK_DIR}/program-episode
                  WORKING_DIRECTORY ${SOURCE_DIR} OUTPUT_QUIET COMMAND_ERROR_IS_FATAL ANY)
  foreach(who example program)
    file(READ ${WORK_DIR}/${who}-episode/episode.json ${who})
    string(JSON ${who} REMOVE "${${who}}" physics wall_seconds)
    string(JSON ${who} REMOVE "${${who}}" images)
  endforeach()
  if(NOT example STREQUAL program)
    message(FATAL_ERROR "the example's episode differs from the program's:\n${example}\n---\n${program}")
  endif()
  string(JSON error GET "${example}" physics placement)
  message(STATUS "the example's episode is the program's (the block put down at ${error})")
endif()

# The Python package, where it was built, imports from the prefix alone and works there.
if(PYTHON)
  execute_process(COMMAND ${CMAKE_COMMAND} -E env --unset=PYTHONPATH "PYTHONPATH=${prefix}/${PYTHON_DIR}"
                          ${PYTHON} -c "import advice_blocks as ab, numpy as np; assert ab.__file__.startswith('${prefix}/'), ab.__file__; \
img = ab.render(np.array([[0.0, 0.0762, 0.0], [0.3, 0.0762, 0.3]]), size=64); assert img.shape == (64, 64, 3); print('installed advice_blocks: ok')"
                  WORKING_DIRECTORY ${WORK_DIR} COMMAND_ERROR_IS_FATAL ANY)
endif()
