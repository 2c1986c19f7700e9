// The results viewer's static files (tools/view/), compiled into the program by
// cmake/embed_text.cmake.
#pragma once

namespace blocks::tools {

extern const char kViewHtml[];  // tools/view/index.html
extern const char kViewCss[];   // tools/view/viewer.css
extern const char kViewJs[];    // tools/view/viewer.js

}  // namespace blocks::tools
