# A project outside advice-blocks, built against its installed package (run_outside.cmake): its own
# checks of each library (main.cpp) and the worked example of docs/API.md (examples/episode), as a
# user builds them.
cmake_minimum_required(VERSION 3.25)
project(outside LANGUAGES CXX)
find_package(AdviceBlocks REQUIRED)
add_executable(outside main.cpp)
target_link_libraries(outside PRIVATE AdviceBlocks::learn AdviceBlocks::sim AdviceBlocks::render AdviceBlocks::agent)
add_subdirectory(${CMAKE_CURRENT_SOURCE_DIR}/../../../examples/episode episode)
