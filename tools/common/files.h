// Files and folders written so that a reader, a crash or a second run never sees a partial result:
// output folders, locks, line logs and strict JSON reading.
#pragma once

#include <filesystem>
#include <functional>
#include <mutex>
#include <string>

#include <nlohmann/json.hpp>

namespace blocks::tools {

// Creates `dir` (and parents) or throws naming it.
void MakeOutputDirectory(const std::filesystem::path& dir);

// Reads a JSON file; throws std::runtime_error naming the file ("cannot read", or "not WHAT: …").
nlohmann::json ReadJsonFile(const std::filesystem::path& file, const std::string& what);

// An exclusive lock on a directory for the object's lifetime: flock() on DIR/.lock, which holds
// the holder's pid. Throws std::runtime_error naming the directory and the holder's pid when
// another process has it. The kernel drops the lock when the process ends, even by SIGKILL.
// With `file` (a name in DIR), the lock is on that one output (DIR/FILE.lock), so two runs may
// write different files of one folder.
class DirectoryLock {
 public:
  explicit DirectoryLock(const std::filesystem::path& dir, const std::string& file = {});
  ~DirectoryLock();
  DirectoryLock(const DirectoryLock&) = delete;
  DirectoryLock& operator=(const DirectoryLock&) = delete;

 private:
  int fd_ = -1;
};

// A log of whole lines (JSON Lines) that other processes may read while it grows: the file is opened
// with O_APPEND and each line goes out in one write(), so a reader, a crash or SIGKILL sees every
// line whole or not at all (at most the last line torn by a power failure mid-write, never by a
// killed process). With `sync`, each line is flushed to the disk (fdatasync) before Append
// returns: a line acknowledged is on disk. Append is thread-safe. Throws std::runtime_error naming
// the file when it cannot be opened or written.
class LineLog {
 public:
  LineLog(const std::filesystem::path& file, bool sync);
  // A log on a descriptor already opened for appending (Folder::OpenAppend), which it then owns;
  // `file` names it in messages.
  LineLog(int fd, const std::filesystem::path& file, bool sync) : file_(file), sync_(sync), fd_(fd) {}
  ~LineLog();
  LineLog(const LineLog&) = delete;
  LineLog& operator=(const LineLog&) = delete;
  void Append(std::string line);  // a '\n' is added when missing; a line must hold no other newline
  const std::filesystem::path& file() const { return file_; }

 private:
  std::filesystem::path file_;
  bool sync_;
  int fd_ = -1;
  std::mutex mu_;
};

// Writes a whole folder at once: `write` fills a temporary sibling (DIR.tmp.PID), which then
// replaces DIR (an existing DIR is moved aside to DIR.old.PID and removed), so an interrupted run
// leaves the old folder or the new one, never a mix. An existing DIR must hold `marker` (it is a
// folder of ours) or be empty; otherwise it is refused, naming it. Leftovers of killed runs
// (siblings DIR.tmp.P / DIR.old.P of processes no longer running) are removed first. "DIR/" is DIR;
// ".", ".." and "/" are refused.
void WriteFolderAtomically(const std::filesystem::path& dir, const std::string& marker,
                           const std::function<void(const std::filesystem::path& tmp)>& write);

}  // namespace blocks::tools
