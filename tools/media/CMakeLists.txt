# What a person looks at: an episode's images and animations (the agent layer extracts the scene,
# render/ draws it), scene files, and the results viewer's site.
# The viewer's page (view/: plain HTML, CSS and JavaScript) is compiled in as text.
set(view_dir ${CMAKE_CURRENT_SOURCE_DIR}/view)
set(view_assets ${CMAKE_CURRENT_BINARY_DIR}/view_assets.cpp)
add_custom_command(OUTPUT ${view_assets}
  COMMAND ${CMAKE_COMMAND} "-DOUT=${view_assets}"
    "-DPAIRS=kViewHtml=${view_dir}/index.html,kViewCss=${view_dir}/viewer.css,kViewJs=${view_dir}/viewer.js"
    -P ${PROJECT_SOURCE_DIR}/cmake/embed_text.cmake
  DEPENDS ${view_dir}/index.html ${view_dir}/viewer.css ${view_dir}/viewer.js ${PROJECT_SOURCE_DIR}/cmake/embed_text.cmake
  VERBATIM)
add_library(blocks_media episode_images.cpp scene_file.cpp view_site.cpp ${view_assets})
target_link_libraries(blocks_media PUBLIC blocks_common blocks_agent blocks_render nlohmann_json::nlohmann_json
                      PRIVATE blocks_warnings)
# The heavy headers (Eigen, nlohmann/json) precompiled once, as learn's (the same flags).
if(BLOCKS_PCH)
  target_precompile_headers(blocks_media REUSE_FROM blocks_learn)
endif()
