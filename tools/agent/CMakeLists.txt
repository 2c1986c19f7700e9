# The agent layer: where learn/ and sim/ meet. One home for the episode -- the models a run uses,
# the advice sources, planning with advice and following, stable placement, executing a move and
# its record. Commands in tools/ parse options, call it, print and render; it never renders.
add_library(blocks_agent
  src/models.cpp
  src/advice.cpp
  src/protocol.cpp
  src/plan.cpp
  src/evaluate.cpp
  src/episode.cpp
  src/record.cpp
  src/success.cpp
  src/session.cpp
  src/study.cpp
  src/scene.cpp
  src/task.cpp
  src/predictions.cpp
  src/environment.cpp
  src/corpus_stats.cpp
  src/ensemble.cpp
)
target_include_directories(blocks_agent PUBLIC $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include> PRIVATE src)
target_link_libraries(blocks_agent
  PUBLIC blocks_learn blocks_sim nlohmann_json::nlohmann_json
  PRIVATE ZLIB::ZLIB $<BUILD_INTERFACE:blocks_warnings>)
# In unity batches, as learn (the top CMakeLists says why and what guards the figures).
if(BLOCKS_PCH)
  target_precompile_headers(blocks_agent REUSE_FROM blocks_learn)
endif()
