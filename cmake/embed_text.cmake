# Writes OUT, a C++ source defining each NAME of PAIRS ("NAME=FILE,NAME=FILE") in namespace
# blocks::tools as the text of FILE: the results viewer's page (tools/media/view/) compiled into the
# program, so that `blocks view` needs no files beside the binary.
set(body "// Generated from tools/media/view/ by cmake/embed_text.cmake: edit those files, not this one.\n#include \"media/view_assets.h\"\n\nnamespace blocks::tools {\n")
string(REPLACE "," ";" pairs "${PAIRS}")
foreach(pair IN LISTS pairs)
  string(REPLACE "=" ";" parts "${pair}")
  list(GET parts 0 name)
  list(GET parts 1 file)
  file(READ "${file}" text)
  string(FIND "${text}" ")blocks_text\"" clash)
  if(NOT clash EQUAL -1)
    message(FATAL_ERROR "${file} holds the raw string's end marker )blocks_text\"")
  endif()
  string(APPEND body "const char ${name}[] = R\"blocks_text(${text})blocks_text\";\n")
endforeach()
string(APPEND body "\n}  // namespace blocks::tools\n")
file(WRITE "${OUT}.tmp" "${body}")
file(RENAME "${OUT}.tmp" "${OUT}")
