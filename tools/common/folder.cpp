#include "common/folder.h"

#include <fcntl.h>
#include <linux/openat2.h>
#include <sys/syscall.h>
#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cstring>
#include <stdexcept>
#include <utility>

namespace blocks::tools {

namespace fs = std::filesystem;

namespace {

bool PlainName(const std::string& name) {
  return !name.empty() && name != "." && name != ".." && name.find('/') == std::string::npos &&
         name.find('\0') == std::string::npos;
}

std::string Why(int err) { return std::strerror(err); }

// A descriptor closed on every path out of a scope.
struct Fd {
  int fd = -1;
  ~Fd() {
    if (fd >= 0) ::close(fd);
  }
  int release() { return std::exchange(fd, -1); }
};

}  // namespace

Folder Folder::Open(const fs::path& dir) {
  const int fd = ::open(dir.c_str(), O_RDONLY | O_DIRECTORY | O_CLOEXEC);
  if (fd < 0) throw std::runtime_error(dir.string() + ": cannot open the folder (" + Why(errno) + ")");
  return Folder(fd, dir);
}

Folder::Folder(Folder&& other) noexcept : fd_(std::exchange(other.fd_, -1)), path_(std::move(other.path_)) {}

Folder& Folder::operator=(Folder&& other) noexcept {
  if (this != &other) {
    if (fd_ >= 0) ::close(fd_);
    fd_ = std::exchange(other.fd_, -1);
    path_ = std::move(other.path_);
  }
  return *this;
}

Folder::~Folder() {
  if (fd_ >= 0) ::close(fd_);
}

Folder Folder::Sub(const std::string& name, bool create, bool exclusive) const {
  const fs::path where = path_ / name;
  if (!PlainName(name)) throw std::runtime_error(where.string() + ": not a plain folder name");
  if (create) {
    if (::mkdirat(fd_, name.c_str(), 0755) != 0) {
      if (errno != EEXIST) throw std::runtime_error(where.string() + ": cannot create the folder (" + Why(errno) + ")");
      if (exclusive) throw std::runtime_error(where.string() + ": exists already");
    }
  }
  const int fd = ::openat(fd_, name.c_str(), O_RDONLY | O_DIRECTORY | O_NOFOLLOW | O_CLOEXEC);
  if (fd < 0) {
    const int err = errno;
    struct stat st{};
    if (::fstatat(fd_, name.c_str(), &st, AT_SYMLINK_NOFOLLOW) == 0 && S_ISLNK(st.st_mode))
      throw std::runtime_error(where.string() + ": a symbolic link, refused (a folder here must be a real folder)");
    throw std::runtime_error(where.string() + ": cannot open the folder (" + Why(err) + ")");
  }
  return Folder(fd, where);
}

void Folder::WriteFile(const std::string& name, const std::vector<uint8_t>& bytes) const {
  const fs::path where = path_ / name;
  if (!PlainName(name)) throw std::runtime_error(where.string() + ": not a plain file name");
  const std::string tmp = "." + name + ".tmp." + std::to_string(::getpid());
  Fd out{::openat(fd_, tmp.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_NOFOLLOW | O_CLOEXEC, 0644)};
  if (out.fd < 0) throw std::runtime_error(where.string() + ": cannot write (" + Why(errno) + ")");
  size_t done = 0;
  while (done < bytes.size()) {
    const ssize_t n = ::write(out.fd, bytes.data() + done, bytes.size() - done);
    if (n < 0 && errno == EINTR) continue;
    if (n <= 0) {
      const int err = n < 0 ? errno : ENOSPC;
      ::unlinkat(fd_, tmp.c_str(), 0);
      throw std::runtime_error(where.string() + ": cannot write (" + Why(err) + ")");
    }
    done += static_cast<size_t>(n);
  }
  if (::fdatasync(out.fd) != 0 || ::close(out.release()) != 0) {
    const int err = errno;
    ::unlinkat(fd_, tmp.c_str(), 0);
    throw std::runtime_error(where.string() + ": cannot write (" + Why(err) + ")");
  }
  if (::renameat(fd_, tmp.c_str(), fd_, name.c_str()) != 0) {
    const int err = errno;
    ::unlinkat(fd_, tmp.c_str(), 0);
    throw std::runtime_error(where.string() + ": cannot write (" + Why(err) + ")");
  }
}

int Folder::OpenAppend(const std::string& name, bool exclusive) const {
  const fs::path where = path_ / name;
  if (!PlainName(name)) throw std::runtime_error(where.string() + ": not a plain file name");
  const int flags = O_WRONLY | O_APPEND | O_CREAT | O_NOFOLLOW | O_CLOEXEC | (exclusive ? O_EXCL : 0);
  const int fd = ::openat(fd_, name.c_str(), flags, 0644);
  if (fd < 0) {
    const int err = errno;
    if (err == ELOOP) throw std::runtime_error(where.string() + ": a symbolic link, refused");
    if (err == EEXIST) throw std::runtime_error(where.string() + ": exists already");
    throw std::runtime_error(where.string() + ": cannot open for appending (" + Why(err) + ")");
  }
  return fd;
}

namespace {

// `name` under `dir` opened for reading, never leaving `dir`: openat2's RESOLVE_BENEATH resolves
// symlinks that stay inside atomically; on a kernel without openat2 every component is opened
// with O_NOFOLLOW instead, so any symlink is refused there. -1 with errno.
int OpenBeneath(int dir, const std::vector<std::string>& parts) {
  std::string joined;
  for (const std::string& p : parts) joined += (joined.empty() ? "" : "/") + p;
  open_how how{};
  how.flags = O_RDONLY | O_NONBLOCK | O_CLOEXEC;
  how.resolve = RESOLVE_BENEATH | RESOLVE_NO_MAGICLINKS;
  const long fd = ::syscall(SYS_openat2, dir, joined.c_str(), &how, sizeof how);
  if (fd >= 0 || errno != ENOSYS) return static_cast<int>(fd);
  Fd at{::dup(dir)};
  for (size_t i = 0; i < parts.size(); ++i) {
    const int next = ::openat(at.fd, parts[i].c_str(), O_RDONLY | O_NOFOLLOW | O_NONBLOCK | O_CLOEXEC);
    if (next < 0) return -1;
    ::close(at.fd);
    at.fd = next;
  }
  return at.release();
}

}  // namespace

std::optional<std::string> Folder::ReadFile(const std::string& relative, size_t max_bytes, std::string* why,
                                            std::string* name) const {
  auto refuse = [&](const char* w) -> std::optional<std::string> {
    if (why != nullptr) *why = w;
    return std::nullopt;
  };
  std::vector<std::string> parts;
  for (size_t at = 0; at <= relative.size();) {
    const size_t slash = std::min(relative.find('/', at), relative.size());
    if (slash > at) parts.push_back(relative.substr(at, slash - at));
    at = slash + 1;
  }
  for (const std::string& p : parts)
    if (!PlainName(p)) return refuse("not a plain name");
  auto failed = [&] {
    if (errno == EXDEV) return refuse("outside the served folder");
    if (errno == ELOOP) return refuse("a symbolic link");
    return refuse("no such file");
  };
  Fd file{parts.empty() ? ::dup(fd_) : OpenBeneath(fd_, parts)};
  struct stat st{};
  if (file.fd < 0 || ::fstat(file.fd, &st) != 0) return failed();
  if (S_ISDIR(st.st_mode)) {  // a folder serves its index.html
    ::close(file.release());
    parts.push_back("index.html");
    file.fd = OpenBeneath(fd_, parts);
    if (file.fd < 0 || ::fstat(file.fd, &st) != 0) return failed();
  }
  if (!S_ISREG(st.st_mode)) return refuse("not a file");
  if (static_cast<uint64_t>(st.st_size) > max_bytes) return refuse("too large");
  if (name != nullptr) *name = parts.empty() ? "index.html" : parts.back();
  std::string text(static_cast<size_t>(st.st_size), '\0');
  size_t done = 0;
  while (done < text.size()) {
    const ssize_t n = ::read(file.fd, text.data() + done, text.size() - done);
    if (n < 0 && errno == EINTR) continue;
    if (n <= 0) break;
    done += static_cast<size_t>(n);
  }
  text.resize(done);  // (a file that shrank while read is served as it was read)
  return text;
}

}  // namespace blocks::tools
