// The corpus's published counts and checksums: SHA256SUMS beside the data, checked at load.
#include <fcntl.h>
#include <openssl/evp.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <map>
#include <memory>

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
  // Only a regular file is read: a FIFO or a device (/dev/zero) would block or never end, and a
  // symbolic link could lead out of the data folder. O_NONBLOCK keeps open() itself from waiting
  // on a FIFO without a writer.
  const int fd = ::open(file.c_str(), O_RDONLY | O_NONBLOCK | O_NOFOLLOW | O_CLOEXEC);
  if (fd < 0) {
    const int err = errno;
    if (err == ELOOP) throw std::runtime_error(file.string() + ": a symbolic link, not a regular file (copy the file itself there)");
    throw std::runtime_error(file.string() + ": cannot read (" + std::strerror(err) + ")");
  }
  struct FdCloser {
    int fd;
    ~FdCloser() { ::close(fd); }
  } closer{fd};
  struct stat st {};
  if (::fstat(fd, &st) != 0) throw std::runtime_error(file.string() + ": cannot read (" + std::strerror(errno) + ")");
  if (!S_ISREG(st.st_mode))
    throw std::runtime_error(file.string() + ": not a regular file (" +
                             (S_ISDIR(st.st_mode) ? "a folder" : S_ISFIFO(st.st_mode) ? "a FIFO" : S_ISCHR(st.st_mode) || S_ISBLK(st.st_mode) ? "a device" : "a socket or other special file") +
                             ")");
  std::unique_ptr<EVP_MD_CTX, void (*)(EVP_MD_CTX*)> ctx(EVP_MD_CTX_new(), EVP_MD_CTX_free);
  if (!ctx || EVP_DigestInit_ex(ctx.get(), EVP_sha256(), nullptr) != 1) throw std::runtime_error(file.string() + ": SHA-256 failed (libcrypto)");
  std::vector<char> buf(1 << 16);
  for (;;) {
    const ssize_t n = ::read(fd, buf.data(), buf.size());
    if (n < 0 && errno == EINTR) continue;
    if (n < 0) throw std::runtime_error(file.string() + ": cannot read (" + std::strerror(errno) + ")");
    if (n == 0) break;
    if (EVP_DigestUpdate(ctx.get(), buf.data(), static_cast<size_t>(n)) != 1)
      throw std::runtime_error(file.string() + ": SHA-256 failed (libcrypto)");
  }
  unsigned char digest[EVP_MAX_MD_SIZE];
  unsigned int size = 0;
  if (EVP_DigestFinal_ex(ctx.get(), digest, &size) != 1 || size != 32) throw std::runtime_error(file.string() + ": SHA-256 failed (libcrypto)");
  static const char* const kHex = "0123456789abcdef";
  std::string hex;
  for (unsigned int i = 0; i < size; ++i) {
    hex += kHex[digest[i] >> 4];
    hex += kHex[digest[i] & 15];
  }
  return hex;
}

std::vector<Sha256Entry> ParseSha256Sums(const std::string& text, const fs::path& file) {
  std::vector<Sha256Entry> sums;
  std::map<std::string, int> first_line;
  size_t pos = 0;
  for (int line = 1; pos < text.size(); ++line) {
    size_t end = text.find('\n', pos);
    if (end == std::string::npos) end = text.size();
    std::string row = text.substr(pos, end - pos);
    pos = end + 1;
    if (!row.empty() && row.back() == '\r') row.pop_back();
    if (row.find_first_not_of(" \t") == std::string::npos) continue;
    const std::string at = file.string() + ":" + std::to_string(line) + ": ";
    // sha256sum's lines: 64 hex digits, a space, then ' ' (text) or '*' (binary), then the name.
    bool hex = row.size() > 66;
    for (size_t i = 0; hex && i < 64; ++i) hex = std::isxdigit(static_cast<unsigned char>(row[i])) != 0;
    if (!hex || row[64] != ' ' || (row[65] != ' ' && row[65] != '*'))
      throw std::runtime_error(at + "not a checksum line (64 hex digits, two spaces, a file name)");
    Sha256Entry e;
    e.line = line;
    e.digest = row.substr(0, 64);
    for (char& c : e.digest) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
    e.name = row.substr(66);
    // The corpus's files lie flat in its folder: a name is one plain file name there, never a
    // path that leads elsewhere (../../etc/passwd, /dev/zero, sub/x).
    bool plain = e.name != "." && e.name != ".." && e.name.find('/') == std::string::npos &&
                 e.name.find_first_of(" \t") != 0;
    for (const char c : e.name) plain = plain && static_cast<unsigned char>(c) >= 0x20 && c != 0x7f;
    if (!plain) {
      std::string shown;
      for (const char c : e.name.substr(0, 80))
        shown += static_cast<unsigned char>(c) < 0x20 || c == 0x7f ? '?' : c;
      throw std::runtime_error(at + "'" + shown + "' is not a plain file name inside the data folder (no '/', '.', '..' or "
                               "control characters)");
    }
    if (const auto [it, fresh] = first_line.emplace(e.name, line); !fresh)
      throw std::runtime_error(at + e.name + " is listed twice (first on line " + std::to_string(it->second) + ")");
    sums.push_back(std::move(e));
  }
  return sums;
}

std::vector<Sha256Entry> ReadSha256Sums(const fs::path& dir) {
  const fs::path file = dir / "SHA256SUMS";
  std::error_code ec;
  const fs::file_status st = fs::status(file, ec);
  if (st.type() == fs::file_type::not_found) return {};
  if (!fs::is_regular_file(st)) throw std::runtime_error(file.string() + ": not a file (a checksum list is expected there)");
  // A checksum list of a few files: anything over a megabyte is not one.
  if (fs::file_size(file, ec) > (1u << 20)) throw std::runtime_error(file.string() + ": over 1 MB, not a checksum list");
  std::ifstream in(file, std::ios::binary);
  if (!in) throw std::runtime_error(file.string() + ": cannot read");
  std::ostringstream ss;
  ss << in.rdbuf();
  return ParseSha256Sums(ss.str(), file);
}

}  // namespace blocks::learn
