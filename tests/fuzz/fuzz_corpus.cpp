// Fuzz target: the corpus loader on one file's text (JSON Lines of tasks). Any input must load or
// throw std::runtime_error / std::invalid_argument; nothing else (no crash, no other exception).
#include <cstddef>
#include <cstdint>
#include <stdexcept>
#include <string>

#include "blocks/learn/data.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string text(reinterpret_cast<const char*>(data), size);
  try {
    const blocks::learn::Split s = blocks::learn::ParseSplitText(text, "fuzz.jsonl", "fuzz");
    for (const auto& ex : s.examples)
      if (!ex.source.allFinite() || !ex.target.allFinite() || ex.world.num_blocks < 1) __builtin_trap();
  } catch (const std::runtime_error&) {
  } catch (const std::invalid_argument&) {
  }
  return 0;
}
