add_library(blocks_sim
  src/simulator.cpp
  src/render_scene.cpp
  src/placement.cpp
)
target_include_directories(blocks_sim PUBLIC $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include> PRIVATE src)
# Bullet stays private: no Bullet type appears in sim's public headers.
target_link_libraries(blocks_sim PUBLIC blocks_render_scene PRIVATE PkgConfig::BULLET $<BUILD_INTERFACE:blocks_warnings>)
set_target_properties(blocks_sim PROPERTIES UNITY_BUILD OFF)  # (the top CMakeLists says why)
