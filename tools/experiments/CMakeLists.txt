# The experiment machinery: the training recipes, the tables and cross-validation as work plans,
# the scheduler that runs a plan's steps, their progress, the test ledger, and the rows of figures
# with their seed statistics and intervals, beside the published rows they are compared with; batches of
# episodes in physics (simulate, score --physics) and their logs; the regression gate of compare.
add_library(blocks_experiments recipes.cpp table.cpp table_plan.cpp cv.cpp work_plan.cpp step_scheduler.cpp
            run_progress.cpp training_progress.cpp test_ledger.cpp error_rows.cpp paper_rows.cpp quick_models.cpp
            table_assembly.cpp episode_batch.cpp episode_log.cpp physics_rows.cpp gate.cpp)
target_link_libraries(blocks_experiments PUBLIC blocks_media blocks_agent blocks_common nlohmann_json::nlohmann_json
                      Threads::Threads PRIVATE blocks_warnings)
# The heavy headers (Eigen, nlohmann/json) precompiled once, as learn's (the same flags).
if(BLOCKS_PCH)
  target_precompile_headers(blocks_experiments REUSE_FROM blocks_learn)
endif()
# Two unity batches rather than two and a file alone (each batch parses the heavy headers once).
set_target_properties(blocks_experiments PROPERTIES UNITY_BUILD_BATCH_SIZE 10)
