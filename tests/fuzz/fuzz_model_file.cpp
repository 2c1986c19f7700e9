// Fuzz target: the model-file reader. The input is a file's body; the target appends its correct
// CRC-32, so that the fuzzer explores the format behind the checksum (a random body would
// otherwise never pass it). Every kind of model is tried on a file that parses.
#include <zlib.h>

#include <cstddef>
#include <cstdint>
#include <stdexcept>
#include <string>

#include "blocks/learn/grounding.h"
#include "blocks/learn/model_io.h"
#include "blocks/learn/region_classifier.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  std::string bytes(reinterpret_cast<const char*>(data), size);
  const uint32_t crc = static_cast<uint32_t>(crc32(crc32(0L, Z_NULL, 0), data, static_cast<uInt>(size)));
  for (int i = 0; i < 4; ++i) bytes.push_back(static_cast<char>((crc >> (8 * i)) & 0xFF));
  namespace learn = blocks::learn;
  try {
    const learn::TensorFile f = learn::ParseTensorFile(bytes, "fuzz.blkm");
    try {
      (void)learn::BaselineModelFromFile(f, "fuzz.blkm");
    } catch (const std::runtime_error&) {
    }
    try {
      (void)learn::GroundingModelFromFile(f, "fuzz.blkm");
    } catch (const std::runtime_error&) {
    }
    try {
      (void)learn::RegionClassifierFromFile(f, "fuzz.blkm");
    } catch (const std::runtime_error&) {
    }
  } catch (const std::runtime_error&) {
  }
  return 0;
}
