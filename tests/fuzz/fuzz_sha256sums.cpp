// Fuzz target: a data folder's SHA256SUMS through the checksum-list parser. Any input must parse or
// throw std::runtime_error / std::invalid_argument; what parses must be names a data folder can hold
// (one plain file name, no '/', no control character, none twice) and 64 lowercase hex digits.
#include <cstddef>
#include <cstdint>
#include <set>
#include <stdexcept>
#include <string>

#include "blocks/learn/data.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string text(reinterpret_cast<const char*>(data), size);
  try {
    std::set<std::string> names;
    for (const auto& e : blocks::learn::ParseSha256Sums(text, "SHA256SUMS")) {
      if (e.name.empty() || e.name == "." || e.name == ".." || e.name.find('/') != std::string::npos || e.line < 1) __builtin_trap();
      for (const char c : e.name)
        if (static_cast<unsigned char>(c) < 0x20 || c == 0x7f) __builtin_trap();
      if (!names.insert(e.name).second) __builtin_trap();
      if (e.digest.size() != 64 || e.digest.find_first_not_of("0123456789abcdef") != std::string::npos) __builtin_trap();
    }
  } catch (const std::runtime_error&) {
  } catch (const std::invalid_argument&) {
  }
  return 0;
}
