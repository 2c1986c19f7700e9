// The page `blocks serve` sends (index.html, app.js, style.css in this folder), compiled into the
// program by embed_page.cmake: the server needs no install path, and what it serves is what was built.
#pragma once

#include <cstddef>
#include <string>

namespace blocks::tools::serve {

struct PageFile {
  const char* name;
  const unsigned char* data;
  size_t size;
};
// nullptr for a name that is not one of the page's files.
const PageFile* FindPageFile(const std::string& name);

}  // namespace blocks::tools::serve
