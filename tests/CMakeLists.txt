# One executable per test file, each registered with gtest_discover_tests.
function(blocks_test name)
  add_executable(${name} ${ARGN})
  target_link_libraries(${name} PRIVATE GTest::gtest_main blocks_warnings ${BLOCKS_TEST_LIBS})
  target_compile_definitions(${name} PRIVATE BLOCKS_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
  gtest_discover_tests(${name} DISCOVERY_TIMEOUT 60)
endfunction()

set(BLOCKS_TEST_LIBS blocks_learn)
blocks_test(test_layers_gradcheck learn/test_layers_gradcheck.cpp)
blocks_test(test_baseline learn/test_baseline.cpp)
blocks_test(test_data learn/test_data.cpp)
blocks_test(test_model_io learn/test_model_io.cpp)
blocks_test(test_train_golden learn/test_train_golden.cpp)
blocks_test(test_advice learn/test_advice.cpp)
blocks_test(test_lstm_engine learn/test_lstm_engine.cpp)
blocks_test(test_regions learn/test_regions.cpp)
blocks_test(test_packed_gemm learn/test_packed_gemm.cpp)
blocks_test(test_bootstrap learn/test_bootstrap.cpp)
target_include_directories(test_packed_gemm PRIVATE ${PROJECT_SOURCE_DIR}/learn/src)  # a private header's own test
target_link_libraries(test_train_golden PRIVATE nlohmann_json::nlohmann_json)

set(BLOCKS_TEST_LIBS blocks_sim)
blocks_test(test_simulator sim/test_simulator.cpp)
blocks_test(test_placement sim/test_placement.cpp)

set(BLOCKS_TEST_LIBS blocks_sim blocks_learn)
blocks_test(test_replay_dev sim/test_replay_dev.cpp)

set(BLOCKS_TEST_LIBS blocks_render)
blocks_test(test_renderer render/test_renderer.cpp)
blocks_test(test_gif render/test_gif.cpp)

set(BLOCKS_TEST_LIBS "")
blocks_test(test_cli tools/test_cli.cpp)
add_dependencies(test_cli blocks)
target_link_libraries(test_cli PRIVATE nlohmann_json::nlohmann_json blocks_render blocks_learn)
target_compile_definitions(test_cli PRIVATE BLOCKS_BINARY="$<TARGET_FILE:blocks>")

set(BLOCKS_TEST_LIBS blocks_agent nlohmann_json::nlohmann_json)
blocks_test(test_scenes tools/test_scenes.cpp ${PROJECT_SOURCE_DIR}/tools/scene_file.cpp)

set(BLOCKS_TEST_LIBS Threads::Threads)
blocks_test(test_run_progress tools/test_run_progress.cpp ${PROJECT_SOURCE_DIR}/tools/run_progress.cpp)
target_include_directories(test_run_progress PRIVATE ${PROJECT_SOURCE_DIR}/tools)

set(BLOCKS_TEST_LIBS blocks_agent)
blocks_test(test_agent tools/agent/test_agent.cpp)

set(BLOCKS_TEST_LIBS nlohmann_json::nlohmann_json)
blocks_test(test_ledger tools/test_ledger.cpp ${PROJECT_SOURCE_DIR}/tools/test_ledger.cpp)
target_include_directories(test_ledger PRIVATE ${PROJECT_SOURCE_DIR}/tools ${PROJECT_SOURCE_DIR}/learn/include)
target_link_libraries(test_ledger PRIVATE Eigen3::Eigen)

set(BLOCKS_TEST_LIBS "")
blocks_test(test_fetch_data tools/test_fetch_data.cpp)
blocks_test(test_view tools/test_view.cpp)
add_dependencies(test_view blocks)
target_compile_definitions(test_view PRIVATE BLOCKS_BINARY="$<TARGET_FILE:blocks>")
blocks_test(test_reliability tools/test_reliability.cpp)
add_dependencies(test_reliability blocks)
target_link_libraries(test_reliability PRIVATE nlohmann_json::nlohmann_json)
target_compile_definitions(test_reliability PRIVATE BLOCKS_BINARY="$<TARGET_FILE:blocks>")

add_subdirectory(fuzz)
