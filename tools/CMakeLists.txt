add_subdirectory(agent)

add_executable(blocks
  blocks_main.cpp
  cmd_data.cpp
  cmd_train.cpp
  cmd_eval.cpp
  cmd_bench.cpp
  cmd_demo.cpp
  cmd_replay.cpp
  cmd_render.cpp
  cmd_advice.cpp
  cmd_episode.cpp
  cmd_interactive.cpp
  cmd_simulate.cpp
  episode_images.cpp
  recipes.cpp
  table.cpp
  run_progress.cpp
  cmd_table.cpp
  cmd_task.cpp
  cmd_view.cpp
  episode_log.cpp
  scene_file.cpp
  cli_util.cpp
)
target_link_libraries(blocks PRIVATE blocks_agent blocks_learn blocks_sim blocks_render nlohmann_json::nlohmann_json CLI11::CLI11 Threads::Threads blocks_warnings)
