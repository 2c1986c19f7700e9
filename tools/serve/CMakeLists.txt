# `blocks serve`: the HTTP surface (cpp-httplib, Debian's libcpp-httplib-dev) and the page it sends.
# The page's files are compiled into the program (page.h).
pkg_check_modules(HTTPLIB REQUIRED IMPORTED_TARGET GLOBAL cpp-httplib)
set(page_files ${CMAKE_CURRENT_SOURCE_DIR}/index.html ${CMAKE_CURRENT_SOURCE_DIR}/app.js ${CMAKE_CURRENT_SOURCE_DIR}/style.css)
add_custom_command(OUTPUT ${CMAKE_CURRENT_BINARY_DIR}/page.cpp
  COMMAND ${CMAKE_COMMAND} -DDIR=${CMAKE_CURRENT_SOURCE_DIR} -DNAMES=index.html,app.js,style.css -DOUT=${CMAKE_CURRENT_BINARY_DIR}/page.cpp -P ${CMAKE_CURRENT_SOURCE_DIR}/embed_page.cmake
  DEPENDS ${page_files} ${CMAKE_CURRENT_SOURCE_DIR}/embed_page.cmake
  COMMENT "Embedding the serve page" VERBATIM)
add_library(blocks_serve STATIC server.cpp http_front.cpp request_reader.cpp ${CMAKE_CURRENT_BINARY_DIR}/page.cpp)
# One file at a time: in a batch its anonymous-namespace types would be "in another file" to GCC
# (-Wsubobject-linkage).
set_target_properties(blocks_serve PROPERTIES UNITY_BUILD OFF)
target_link_libraries(blocks_serve PUBLIC blocks_media blocks_common blocks_agent PRIVATE PkgConfig::HTTPLIB Threads::Threads blocks_warnings)
