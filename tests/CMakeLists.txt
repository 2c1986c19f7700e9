# The headers most test files spend their compile time parsing, precompiled once for all of them
# (an executable like the tests, so that the flags match).
add_library(blocks_test_common INTERFACE)
target_link_libraries(blocks_test_common INTERFACE GTest::gtest_main Eigen3::Eigen nlohmann_json::nlohmann_json blocks_warnings)
target_compile_options(blocks_test_common INTERFACE -O1)  # (why: below, at blocks_test)
# At -O1 GCC 12 reports its AVX-512 intrinsics' false positive (bug 105593, `__Y` used
# uninitialized in avx512fintrin.h, inlined from Eigen) as -Wuninitialized, which -O3 reports as
# the -Wmaybe-uninitialized the warnings already leave out.
if(CMAKE_CXX_COMPILER_ID STREQUAL "GNU")
  target_compile_options(blocks_test_common INTERFACE -Wno-uninitialized)
endif()
target_compile_definitions(blocks_test_common INTERFACE EIGEN_DONT_PARALLELIZE BLOCKS_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
# Tests name the shared helpers by their file ("cli_run.h") and the rooms' headers by their room.
target_include_directories(blocks_test_common INTERFACE ${CMAKE_CURRENT_SOURCE_DIR} ${PROJECT_SOURCE_DIR}/tools)
if(BLOCKS_PCH)
  add_executable(blocks_test_pch test_pch.cpp)
  target_link_libraries(blocks_test_pch PRIVATE blocks_test_common)
  target_precompile_headers(blocks_test_pch PRIVATE <gtest/gtest.h> <Eigen/Dense> <nlohmann/json.hpp> <algorithm>
                            <filesystem> <fstream> <sstream> <string> <vector>)
endif()

# One executable per module's tests, each registered with gtest_discover_tests (ctest still runs
# every test in a process of its own). Their files compile as unity batches and at -O1: the tests'
# own code is GoogleTest's and nlohmann/json's templates and calls into the libraries, which keep
# their -O3; one batch instantiates those templates once instead of once a file (docs/RESULTS.md,
# "Building from nothing"). Each file keeps its helpers in a namespace named after it.
function(blocks_test name)
  add_executable(${name} ${ARGN})
  set_target_properties(${name} PROPERTIES UNITY_BUILD_BATCH_SIZE 7)
  target_link_libraries(${name} PRIVATE blocks_test_common ${BLOCKS_TEST_LIBS})
  if(BLOCKS_PCH)
    target_precompile_headers(${name} REUSE_FROM blocks_test_pch)
  endif()
  gtest_discover_tests(${name} DISCOVERY_TIMEOUT 60)
endfunction()

set(BLOCKS_TEST_LIBS blocks_learn nlohmann_json::nlohmann_json)
blocks_test(test_learn learn/test_layers_gradcheck.cpp learn/test_baseline.cpp learn/test_data.cpp learn/test_model_io.cpp
            learn/test_train_golden.cpp learn/test_advice.cpp learn/test_advice_heldout.cpp learn/test_lstm_engine.cpp
            learn/test_regions.cpp learn/test_packed_gemm.cpp learn/test_bootstrap.cpp learn/test_ensemble.cpp)
target_include_directories(test_learn PRIVATE ${PROJECT_SOURCE_DIR}/learn/src)  # test_packed_gemm: a private header's own test

set(BLOCKS_TEST_LIBS blocks_sim blocks_learn)
blocks_test(test_sim sim/test_simulator.cpp sim/test_placement.cpp sim/test_replay_dev.cpp)

set(BLOCKS_TEST_LIBS blocks_render)
blocks_test(test_render render/test_renderer.cpp render/test_gif.cpp)

# The program's tests: most run the `blocks` binary itself, which a whole build (`cmake --build
# build`) makes too. Not a target dependency: that would hold these files' compilation back until
# the program is linked, the build's longest chain (a build of --target test_tools alone needs
# --target blocks beside it; tools/scripts/sanitize.sh names both).
set(BLOCKS_TEST_LIBS blocks_experiments blocks_media blocks_common blocks_agent blocks_render blocks_learn util Threads::Threads
    nlohmann_json::nlohmann_json)
blocks_test(test_tools tools/cli/test_cli.cpp tools/media/test_scenes.cpp tools/experiments/test_run_progress.cpp
            tools/common/test_progress_log.cpp tools/common/test_folder.cpp tools/agent/test_agent.cpp tools/agent/test_predictions.cpp
            tools/experiments/test_ledger.cpp tools/experiments/test_plan.cpp tools/scripts/test_fetch_data.cpp
            tools/media/test_view.cpp tools/cli/test_score.cpp tools/experiments/test_cv.cpp tools/cli/test_reliability.cpp
            tools/experiments/test_step_scheduler.cpp tools/cli/test_errors.cpp tools/experiments/test_recipes.cpp
            tools/experiments/test_gate.cpp tools/agent/test_success.cpp test_house.cpp regression/test_regression.cpp)
# The house's rules over the source tree (test_house.cpp: layers, rooms, the command reference, no
# work notes) and the project's own regression gate (regression/README.md: a quick model against a
# committed baseline) run here too, sparing two executables' builds.
target_compile_definitions(test_tools PRIVATE BLOCKS_BINARY="$<TARGET_FILE:blocks>"
                           BLOCKS_REGRESSION_DIR="${CMAKE_CURRENT_SOURCE_DIR}/regression")

# `blocks serve`: HTTP through a real client (test_serve), and from Python (Debian's interpreter) the
# browser test (headless Chromium through Selenium) and SIGKILL mid-load (bench/serve_load.py), on
# tiny models that the fixture Serve.Models writes once.
set(BLOCKS_TEST_LIBS blocks_serve blocks_agent PkgConfig::HTTPLIB nlohmann_json::nlohmann_json Threads::Threads)
blocks_test(test_serve tools/serve/test_serve.cpp tools/serve/test_request_reader.cpp)
target_compile_definitions(test_serve PRIVATE BLOCKS_BINARY="$<TARGET_FILE:blocks>")
add_executable(make_test_models tools/serve/make_test_models.cpp)
target_link_libraries(make_test_models PRIVATE blocks_learn GTest::gtest blocks_warnings)
target_compile_definitions(make_test_models PRIVATE BLOCKS_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
target_include_directories(make_test_models PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
find_program(BLOCKS_SYSTEM_PYTHON python3 PATHS /usr/bin NO_DEFAULT_PATH)
option(BLOCKS_REQUIRE_BROWSER "Fail (not skip) the browser tests (serve, view) where Chromium, its driver or Selenium is missing" OFF)
# (also the models of the package's episode tests, below)
set(serve_models ${CMAKE_CURRENT_BINARY_DIR}/serve_models)
add_test(NAME Serve.Models COMMAND make_test_models ${serve_models})
set_tests_properties(Serve.Models PROPERTIES FIXTURES_SETUP serve_models)
if(BLOCKS_SYSTEM_PYTHON)
  set(browser_args --blocks $<TARGET_FILE:blocks> --models ${serve_models} --work ${CMAKE_CURRENT_BINARY_DIR}/serve_browser)
  if(BLOCKS_REQUIRE_BROWSER)
    list(APPEND browser_args --require-browser)
  endif()
  # From the source folder, so the server finds the corpus as a user's run there does (./data, ../shared/…).
  add_test(NAME Serve.Browser COMMAND ${BLOCKS_SYSTEM_PYTHON} ${CMAKE_CURRENT_SOURCE_DIR}/tools/serve/test_browser.py ${browser_args}
           WORKING_DIRECTORY ${PROJECT_SOURCE_DIR})
  set_tests_properties(Serve.Browser PROPERTIES FIXTURES_REQUIRED serve_models SKIP_RETURN_CODE 77 TIMEOUT 600)
  add_test(NAME Serve.SigkillMidLoadLeavesEveryLineWhole
           COMMAND ${BLOCKS_SYSTEM_PYTHON} ${PROJECT_SOURCE_DIR}/bench/serve_load.py --blocks $<TARGET_FILE:blocks>
                   --models ${serve_models} --sessions 8 --moves 4 --kill-after-lines 30 --work ${CMAKE_CURRENT_BINARY_DIR}/serve_kill
                   --server-args=--allow-unfinished  # (hand-made test models)
           WORKING_DIRECTORY ${PROJECT_SOURCE_DIR})
  set_tests_properties(Serve.SigkillMidLoadLeavesEveryLineWhole PROPERTIES FIXTURES_REQUIRED serve_models TIMEOUT 600)
endif()

# The Python package through pytest (Debian's python3-pytest), when it is built.
get_property(blocks_python GLOBAL PROPERTY BLOCKS_PYTHON_EXECUTABLE)
if(TARGET advice_blocks_core AND blocks_python)
  add_test(NAME Python.Pytest
           COMMAND ${blocks_python} -m pytest -q -p no:cacheprovider ${CMAKE_CURRENT_SOURCE_DIR}/tools/python)
  set_tests_properties(Python.Pytest PROPERTIES
    ENVIRONMENT "PYTHONPATH=${PROJECT_BINARY_DIR}/python;BLOCKS_BINARY=$<TARGET_FILE:blocks>;BLOCKS_SOURCE_DIR=${PROJECT_SOURCE_DIR}"
    TIMEOUT 900)
  # `pip install .` into a venv and from a wheel, taking the compiled module from this build.
  add_test(NAME Python.PipInstall
           COMMAND ${blocks_python} ${CMAKE_CURRENT_SOURCE_DIR}/tools/python/check_pip_install.py ${PROJECT_SOURCE_DIR}
                   ${PROJECT_BINARY_DIR} ${CMAKE_CURRENT_BINARY_DIR}/pip_install)
  set_tests_properties(Python.PipInstall PROPERTIES TIMEOUT 600)
endif()

# The results viewer in headless Chromium through Selenium (Debian's chromium, chromium-driver,
# python3-selenium). Without them it is skipped, saying so, unless BLOCKS_REQUIRE_BROWSER (CI; above).
set(blocks_browser_python "${blocks_python}")
if(NOT blocks_browser_python)
  find_program(blocks_browser_python NAMES python3 PATHS /usr/bin NO_DEFAULT_PATH)
endif()
if(blocks_browser_python)
  add_test(NAME View.Browser
           COMMAND ${blocks_browser_python} ${CMAKE_CURRENT_SOURCE_DIR}/tools/media/view_browser_test.py $<TARGET_FILE:blocks>)
  set_tests_properties(View.Browser PROPERTIES SKIP_RETURN_CODE 77 TIMEOUT 600
    ENVIRONMENT "BLOCKS_SOURCE_DIR=${PROJECT_SOURCE_DIR};BLOCKS_REQUIRE_BROWSER=$<BOOL:${BLOCKS_REQUIRE_BROWSER}>")
elseif(BLOCKS_REQUIRE_BROWSER)
  message(FATAL_ERROR "BLOCKS_REQUIRE_BROWSER: no python3 for the viewer's browser test")
endif()

# The installed package used by a project outside this one (tests/package/). The outside build gets
# the global compile and link options too (the sanitizers change the runtime the static libraries
# need), but not -march=native: the package's targets must work without it, and add none.
get_directory_property(global_compile_options DIRECTORY ${PROJECT_SOURCE_DIR} COMPILE_OPTIONS)
get_directory_property(global_link_options DIRECTORY ${PROJECT_SOURCE_DIR} LINK_OPTIONS)
list(REMOVE_ITEM global_compile_options -march=native)
list(JOIN global_compile_options " " global_compile_options)
list(JOIN global_link_options " " global_link_options)
# NAME OUTSIDE_DIR [USER_FLAGS flags] [EPISODE]: run_outside.cmake says what each does.
function(blocks_package_test name outside)
  cmake_parse_arguments(PARSE_ARGV 2 arg "EPISODE" "USER_FLAGS" "")
  set(episode "")
  if(arg_EPISODE)
    set(episode -DBLOCKS=$<TARGET_FILE:blocks> -DMODELS=${serve_models} -DSOURCE_DIR=${PROJECT_SOURCE_DIR})
  endif()
  add_test(NAME ${name}
    COMMAND ${CMAKE_COMMAND} -DBUILD_DIR=${PROJECT_BINARY_DIR} -DWORK_DIR=${CMAKE_CURRENT_BINARY_DIR}/${name}
      -DOUTSIDE_DIR=${outside} -DBUILD_TYPE=$<CONFIG> -DGENERATOR=${CMAKE_GENERATOR}
      -DCXX_COMPILER=${CMAKE_CXX_COMPILER} -DCXX_COMPILER_LAUNCHER=${CMAKE_CXX_COMPILER_LAUNCHER}
      "-DCXX_FLAGS=${CMAKE_CXX_FLAGS} ${global_compile_options}" "-DUSER_FLAGS=${arg_USER_FLAGS}"
      "-DLINKER_FLAGS=${CMAKE_EXE_LINKER_FLAGS} ${global_link_options}" ${episode} ${arg_UNPARSED_ARGUMENTS}
      -P ${CMAKE_CURRENT_SOURCE_DIR}/package/run_outside.cmake)
  if(arg_EPISODE)
    set_tests_properties(${name} PROPERTIES FIXTURES_REQUIRED serve_models)
  endif()
endfunction()
blocks_package_test(Package.OutsideProjectBuildsAgainstTheInstalledPackage ${CMAKE_CURRENT_SOURCE_DIR}/package/outside EPISODE
                    "-DPYTHON=${blocks_python}" "-DPYTHON_DIR=${BLOCKS_PYTHON_INSTALL_DIR}")
# Built for another CPU than the package (x86-64-v2: SSE4.2, Eigen's 16 bytes where the package may
# have AVX's 32 or AVX-512's 64), it runs the program's episode to the last bit.
blocks_package_test(Package.AnOutsideProjectForX86-64-v2RunsTheProgramsEpisode ${CMAKE_CURRENT_SOURCE_DIR}/package/outside
                    USER_FLAGS -march=x86-64-v2 EPISODE)
# Flags that would lay the package's types out another way are a compile-time error naming them.
blocks_package_test(Package.AnotherEigenLayoutIsACompileTimeError ${CMAKE_CURRENT_SOURCE_DIR}/package/layout)

add_subdirectory(fuzz)

