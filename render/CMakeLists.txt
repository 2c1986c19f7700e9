# The plain scene description: data only, no GL. sim/ links it to fill scenes (MuJoCo's
# mjv_updateScene); the renderer draws them (mjr_render).
add_library(blocks_render_scene INTERFACE)
target_include_directories(blocks_render_scene INTERFACE $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>)

pkg_check_modules(OSMESA REQUIRED IMPORTED_TARGET osmesa)
find_package(PNG REQUIRED)
find_package(Freetype REQUIRED)
find_package(GIF 5 REQUIRED)

add_library(blocks_render
  src/renderer.cpp
  src/png_io.cpp
  src/downscale.cpp
  src/gif_io.cpp
  src/atomic_file.cpp
  src/text.cpp
  src/plot.cpp
)
target_include_directories(blocks_render PUBLIC $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include> PRIVATE src)
target_link_libraries(blocks_render
  PUBLIC blocks_render_scene
  PRIVATE PkgConfig::OSMESA PNG::PNG GIF::GIF Freetype::Freetype $<BUILD_INTERFACE:blocks_warnings>)
target_compile_definitions(blocks_render PRIVATE
  BLOCKS_DEFAULT_FONT="/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf")
set_target_properties(blocks_render PROPERTIES UNITY_BUILD OFF)  # (the top CMakeLists says why)
