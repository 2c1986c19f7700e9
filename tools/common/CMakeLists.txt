# Locks, folders and files written whole, line logs, strict JSON reading, progress lines and small
# helpers: what every room above shares. Below it only the libraries (learn: the corpus's folder
# and the strict JSON reader).
add_library(blocks_common files.cpp folder.cpp progress.cpp util.cpp)
target_include_directories(blocks_common PUBLIC ${PROJECT_SOURCE_DIR}/tools)
target_link_libraries(blocks_common PUBLIC blocks_learn nlohmann_json::nlohmann_json Threads::Threads
                      PRIVATE blocks_warnings)
# The heavy headers (Eigen, nlohmann/json) precompiled once, as learn's (the same flags).
if(BLOCKS_PCH)
  target_precompile_headers(blocks_common REUSE_FROM blocks_learn)
endif()
