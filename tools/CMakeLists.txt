add_subdirectory(agent)

# What the program and the Python module share: drawing an episode's scene (the agent layer fills
# it, the renderer draws it), output folders written whole, locks.
add_library(blocks_tool_support episode_images.cpp cli_util.cpp)
target_include_directories(blocks_tool_support PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(blocks_tool_support PUBLIC blocks_agent blocks_render PRIVATE blocks_warnings)

add_subdirectory(serve)

add_executable(blocks
  blocks_main.cpp
  cmd_data.cpp
  cmd_train.cpp
  cmd_eval.cpp
  cmd_compare.cpp
  error_rows.cpp
  test_ledger.cpp
  cmd_bench.cpp
  cmd_demo.cpp
  cmd_replay.cpp
  cmd_render.cpp
  cmd_advice.cpp
  cmd_episode.cpp
  cmd_interactive.cpp
  cmd_simulate.cpp
  recipes.cpp
  table.cpp
  run_progress.cpp
  cmd_table.cpp
  cmd_task.cpp
  cmd_view.cpp
  cmd_score.cpp
  episode_batch.cpp
  episode_log.cpp
  scene_file.cpp
  cmd_serve.cpp
)
target_link_libraries(blocks PRIVATE blocks_serve blocks_tool_support blocks_agent blocks_learn blocks_sim blocks_render nlohmann_json::nlohmann_json CLI11::CLI11 Threads::Threads blocks_warnings)

add_subdirectory(python)
