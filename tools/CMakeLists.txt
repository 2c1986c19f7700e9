add_subdirectory(agent)

# What the program and the Python module share: drawing an episode's scene (the agent layer fills
# it, the renderer draws it), output folders written whole, locks; and what the program and the tests
# share: the work plan, progress lines, the test ledger, scene files (each compiled once).
add_library(blocks_tool_support episode_images.cpp cli_util.cpp work_plan.cpp step_scheduler.cpp run_progress.cpp training_progress.cpp
            test_ledger.cpp scene_file.cpp error_rows.cpp gate.cpp)
target_include_directories(blocks_tool_support PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(blocks_tool_support PUBLIC blocks_agent blocks_render nlohmann_json::nlohmann_json Threads::Threads
                      PRIVATE blocks_warnings)

# The results viewer's page (tools/view/: plain HTML, CSS and JavaScript) compiled in as text.
set(view_dir ${CMAKE_CURRENT_SOURCE_DIR}/view)
set(view_assets ${CMAKE_CURRENT_BINARY_DIR}/view_assets.cpp)
add_custom_command(OUTPUT ${view_assets}
  COMMAND ${CMAKE_COMMAND} "-DOUT=${view_assets}"
    "-DPAIRS=kViewHtml=${view_dir}/index.html,kViewCss=${view_dir}/viewer.css,kViewJs=${view_dir}/viewer.js"
    -P ${PROJECT_SOURCE_DIR}/cmake/embed_text.cmake
  DEPENDS ${view_dir}/index.html ${view_dir}/viewer.css ${view_dir}/viewer.js ${PROJECT_SOURCE_DIR}/cmake/embed_text.cmake
  VERBATIM)

add_subdirectory(serve)

add_executable(blocks
  blocks_main.cpp
  cmd_data.cpp
  cmd_train.cpp
  cmd_eval.cpp
  cmd_compare.cpp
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
  table_plan.cpp
  cmd_table.cpp
  cv.cpp
  cmd_cv.cpp
  cmd_task.cpp
  cmd_view.cpp
  view_site.cpp
  ${view_assets}
  cmd_score.cpp
  episode_batch.cpp
  episode_log.cpp
  physics_rows.cpp
  cmd_serve.cpp
  cmd_ensemble.cpp
)
target_link_libraries(blocks PRIVATE blocks_serve blocks_tool_support blocks_agent blocks_learn blocks_sim blocks_render nlohmann_json::nlohmann_json CLI11::CLI11 Threads::Threads blocks_warnings)
# No precompiled header here: the unity batches already parse CLI11, nlohmann/json and Eigen once
# each, and one did not pay (docs/RESULTS.md, "Building from nothing"); nor -O2, which moved a
# figure's last bit (a seeds' standard deviation in table1.json).

add_subdirectory(python)
