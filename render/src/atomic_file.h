// Every file render/ writes goes through here: the bytes are written to a temporary file in the
// target's directory, flushed, then renamed into place, so a reader never sees a partial image.
#pragma once

#include <cstdint>
#include <filesystem>
#include <vector>

namespace blocks::render {

// Throws std::runtime_error naming the path (missing directory, unwritable, disk full).
void WriteFileAtomically(const std::filesystem::path& path, const std::vector<uint8_t>& bytes);

}  // namespace blocks::render
