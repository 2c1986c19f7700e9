# The `blocks` program: main.cpp and one file per subcommand, each parsing its options, calling the
# rooms below and printing. Built as build/tools/blocks.
add_executable(blocks
  main.cpp
  data.cpp
  train.cpp
  eval.cpp
  compare.cpp
  bench.cpp
  demo.cpp
  replay.cpp
  render.cpp
  advice.cpp
  episode.cpp
  interactive.cpp
  simulate.cpp
  table.cpp
  cv.cpp
  task.cpp
  view.cpp
  score.cpp
  serve.cpp
  ensemble.cpp
)
set_target_properties(blocks PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR}/tools)
target_compile_definitions(blocks PRIVATE BLOCKS_VERSION="${PROJECT_VERSION}")
target_link_libraries(blocks PRIVATE blocks_serve blocks_experiments blocks_media blocks_common blocks_agent blocks_learn
                      blocks_sim blocks_render nlohmann_json::nlohmann_json CLI11::CLI11 Threads::Threads blocks_warnings)
# No precompiled header here: the unity batches already parse CLI11, nlohmann/json and Eigen once
# each, and one did not pay (docs/RESULTS.md, "Building from nothing"); nor -O2, which moved a
# figure's last bit (a seeds' standard deviation in table1.json).
# Two unity batches of ten subcommands (each batch parses CLI11, nlohmann/json and Eigen once).
set_target_properties(blocks PROPERTIES UNITY_BUILD_BATCH_SIZE 10)
