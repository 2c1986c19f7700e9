// The corpus's published counts and checksums: SHA256SUMS beside the data, checked at load.
#include <openssl/evp.h>

#include <atomic>
#include <cctype>
#include <fstream>
#include <sstream>
#include <stdexcept>

#include "blocks/learn/data.h"

namespace blocks::learn {

namespace fs = std::filesystem;

namespace {
std::atomic<Verify> g_default_verify{Verify::kChecksums};
}  // namespace

const char* CheckedName(Checked c) {
  switch (c) {
    case Checked::kVerified: return "verified against SHA256SUMS";
    case Checked::kNoSums: return "not verified: no SHA256SUMS beside it";
    case Checked::kNotListed: return "not verified: SHA256SUMS does not list it";
    case Checked::kSkipped: return "not verified: --no-verify";
  }
  return "?";
}

std::optional<PublishedCounts> PublishedSplitCounts(const std::string& split) {
  if (split == "train") return PublishedCounts{2493, 277};
  if (split == "dev") return PublishedCounts{360, 40};
  if (split == "test") return PublishedCounts{720, 80};
  return std::nullopt;
}

void SetDefaultVerify(Verify verify) { g_default_verify = verify; }
Verify DefaultVerify() { return g_default_verify; }

std::string Sha256OfFile(const fs::path& file) {
  std::ifstream in(file, std::ios::binary);
  if (!in) throw std::runtime_error(file.string() + ": cannot read");
  std::ostringstream ss;
  ss << in.rdbuf();
  const std::string bytes = ss.str();
  unsigned char digest[EVP_MAX_MD_SIZE];
  unsigned int size = 0;
  if (EVP_Digest(bytes.data(), bytes.size(), digest, &size, EVP_sha256(), nullptr) != 1 || size != 32)
    throw std::runtime_error(file.string() + ": SHA-256 failed (libcrypto)");
  static const char* const kHex = "0123456789abcdef";
  std::string hex;
  for (unsigned int i = 0; i < size; ++i) {
    hex += kHex[digest[i] >> 4];
    hex += kHex[digest[i] & 15];
  }
  return hex;
}

std::vector<std::pair<std::string, std::string>> ReadSha256Sums(const fs::path& dir) {
  const fs::path file = dir / "SHA256SUMS";
  std::vector<std::pair<std::string, std::string>> sums;
  if (!fs::exists(file)) return sums;
  if (!fs::is_regular_file(file)) throw std::runtime_error(file.string() + ": not a file (a checksum list is expected there)");
  std::ifstream in(file);
  if (!in) throw std::runtime_error(file.string() + ": cannot read");
  std::string text;
  for (int line = 1; std::getline(in, text); ++line) {
    if (!text.empty() && text.back() == '\r') text.pop_back();
    if (text.find_first_not_of(" \t") == std::string::npos) continue;
    // sha256sum's lines: 64 hex digits, a space, then ' ' (text) or '*' (binary), then the name.
    bool hex = text.size() > 66;
    for (size_t i = 0; hex && i < 64; ++i) hex = std::isxdigit(static_cast<unsigned char>(text[i])) != 0;
    if (!hex || text[64] != ' ' || (text[65] != ' ' && text[65] != '*'))
      throw std::runtime_error(file.string() + ":" + std::to_string(line) + ": not a checksum line (64 hex digits, two spaces, a file name)");
    std::string digest = text.substr(0, 64);
    for (char& c : digest) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
    sums.emplace_back(text.substr(66), digest);
  }
  return sums;
}

}  // namespace blocks::learn
