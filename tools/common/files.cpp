#include "common/files.h"

#include <fcntl.h>
#include <signal.h>
#include <sys/file.h>
#include <unistd.h>

#include <cerrno>
#include <cstdlib>
#include <cstring>
#include <stdexcept>

#include "blocks/learn/json_strict.h"

namespace blocks::tools {

namespace fs = std::filesystem;

DirectoryLock::DirectoryLock(const fs::path& dir, const std::string& output) {
  MakeOutputDirectory(dir);
  const fs::path file = dir / (output + ".lock");
  const fs::path what = output.empty() ? dir : dir / output;
  fd_ = ::open(file.c_str(), O_RDWR | O_CREAT | O_CLOEXEC, 0644);
  if (fd_ < 0) throw std::runtime_error(file.string() + ": cannot open the lock file");
  if (::flock(fd_, LOCK_EX | LOCK_NB) != 0) {
    char buf[32] = {};
    const ssize_t n = ::pread(fd_, buf, sizeof buf - 1, 0);
    ::close(fd_);
    fd_ = -1;
    const std::string holder = n > 0 ? std::string(buf, static_cast<size_t>(n)) : std::string("?");
    throw std::runtime_error(what.string() + " is in use by another run (pid " + holder.substr(0, holder.find('\n')) +
                             "); wait for it or use another directory");
  }
  const std::string pid = std::to_string(::getpid()) + "\n";
  if (::ftruncate(fd_, 0) != 0 || ::pwrite(fd_, pid.data(), pid.size(), 0) != static_cast<ssize_t>(pid.size()))
    throw std::runtime_error(file.string() + ": cannot write the lock file");
}

DirectoryLock::~DirectoryLock() {
  if (fd_ >= 0) ::close(fd_);  // releases the lock
}

namespace {

bool ProcessAlive(long pid) { return pid > 0 && (::kill(static_cast<pid_t>(pid), 0) == 0 || errno == EPERM); }

// DIR.tmp.PID and DIR.old.PID of processes that are gone.
void RemoveStaleSiblings(const fs::path& dir) {
  const fs::path parent = dir.has_parent_path() ? dir.parent_path() : fs::path(".");
  const std::string name = dir.filename().string();
  std::error_code ec;
  if (!fs::is_directory(parent, ec)) return;
  for (const auto& e : fs::directory_iterator(parent, ec)) {
    const std::string f = e.path().filename().string();
    for (const char* kind : {".tmp.", ".old."}) {
      const std::string prefix = name + kind;
      if (f.rfind(prefix, 0) != 0) continue;
      char* end = nullptr;
      const long pid = std::strtol(f.c_str() + prefix.size(), &end, 10);
      if (end != nullptr && *end == '\0' && !ProcessAlive(pid)) fs::remove_all(e.path(), ec);
    }
  }
}

}  // namespace

void WriteFolderAtomically(const fs::path& given, const std::string& marker, const std::function<void(const fs::path&)>& write) {
  // "out/" is "out": the temporary and old folders go beside it, never inside it.
  fs::path dir = given.lexically_normal();
  if (!dir.empty() && dir.filename().empty()) dir = dir.parent_path();
  if (dir.empty() || dir.filename() == "." || dir.filename() == ".." || dir == dir.root_path())
    throw std::runtime_error("'" + given.string() + "': not a folder that can be written as a whole; give a folder name");
  RemoveStaleSiblings(dir);
  std::error_code ec;
  if (fs::exists(dir) && (!fs::is_directory(dir) || (!fs::is_empty(dir, ec) && !fs::exists(dir / marker))))
    throw std::runtime_error(dir.string() + " exists and is not an output folder of this command (no " + marker +
                             "); give a new or empty --out");
  const std::string pid = std::to_string(::getpid());
  const fs::path tmp = dir.string() + ".tmp." + pid, old = dir.string() + ".old." + pid;
  fs::remove_all(tmp, ec);
  MakeOutputDirectory(tmp);
  try {
    write(tmp);
  } catch (...) {
    fs::remove_all(tmp, ec);
    throw;
  }
  if (fs::exists(dir)) fs::rename(dir, old);
  fs::rename(tmp, dir);
  fs::remove_all(old, ec);
}

void MakeOutputDirectory(const fs::path& dir) {
  std::error_code ec;
  fs::create_directories(dir, ec);
  if (!fs::is_directory(dir)) throw std::runtime_error(dir.string() + ": cannot create output directory");
}

nlohmann::json ReadJsonFile(const std::filesystem::path& file, const std::string& what) {
  try {
    return learn::ReadJsonFileStrict(file.string());
  } catch (const learn::JsonError& e) {
    throw std::runtime_error(file.string() + ":" + std::to_string(e.line()) + ": not " + what + ": " + e.reason());
  }
}

LineLog::LineLog(const std::filesystem::path& file, bool sync) : file_(file), sync_(sync) {
  fd_ = ::open(file.c_str(), O_WRONLY | O_APPEND | O_CREAT | O_CLOEXEC, 0644);
  if (fd_ < 0) throw std::runtime_error(file.string() + ": cannot open for appending (" + std::strerror(errno) + ")");
}

LineLog::~LineLog() {
  if (fd_ >= 0) {
    ::fdatasync(fd_);
    ::close(fd_);
  }
}

void LineLog::Append(std::string line) {
  if (line.empty() || line.back() != '\n') line += '\n';
  if (line.find('\n') != line.size() - 1) throw std::invalid_argument(file_.string() + ": a log line holds a newline");
  const std::lock_guard<std::mutex> lock(mu_);
  // One write() per line: O_APPEND places it whole at the end. A short write (a full disk) is cut
  // back off, so the log never holds a torn line.
  const off_t before = ::lseek(fd_, 0, SEEK_END);
  const ssize_t wrote = ::write(fd_, line.data(), line.size());
  if (wrote != static_cast<ssize_t>(line.size())) {
    const int err = wrote < 0 ? errno : 0;
    if (wrote > 0 && before >= 0) [[maybe_unused]] const int cut = ::ftruncate(fd_, before);
    throw std::runtime_error(file_.string() + ": cannot append (" + (wrote < 0 ? std::string(std::strerror(err)) : "short write") + ")");
  }
  if (sync_ && ::fdatasync(fd_) != 0) throw std::runtime_error(file_.string() + ": cannot flush to disk (" + std::strerror(errno) + ")");
}

}  // namespace blocks::tools
