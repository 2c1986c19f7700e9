# A program outside advice-blocks, built against its installed package (docs/API.md walks through it):
#   cmake --install build --prefix PREFIX
#   cmake -S examples/episode -B episode-build -DCMAKE_PREFIX_PATH=PREFIX && cmake --build episode-build
# Any -march of the user's own (-DCMAKE_CXX_FLAGS=-march=x86-64-v2) is fine up to the package's.
cmake_minimum_required(VERSION 3.25)
project(episode_example LANGUAGES CXX)
find_package(AdviceBlocks 0.1 REQUIRED)
add_executable(episode main.cpp)
# agent brings learn and sim with it; render draws the board.
target_link_libraries(episode PRIVATE AdviceBlocks::agent AdviceBlocks::render)
