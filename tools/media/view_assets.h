// The results viewer's static files (tools/media/view/), compiled into the program by
// cmake/embed_text.cmake.
#pragma once

namespace blocks::tools {

extern const char kViewHtml[];  // tools/media/view/index.html
extern const char kViewCss[];   // tools/media/view/viewer.css
extern const char kViewJs[];    // tools/media/view/viewer.js

}  // namespace blocks::tools
