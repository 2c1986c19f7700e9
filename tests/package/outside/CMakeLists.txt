# A project outside advice-blocks, built against its installed package (run_outside.cmake).
cmake_minimum_required(VERSION 3.25)
project(outside LANGUAGES CXX)
find_package(AdviceBlocks REQUIRED)
add_executable(outside main.cpp)
target_link_libraries(outside PRIVATE AdviceBlocks::learn AdviceBlocks::sim AdviceBlocks::render AdviceBlocks::agent)
