// A folder held open by its descriptor, and every file under it reached from that descriptor
// (openat, each component opened without following a symbolic link): what a server that writes
// or serves files under a root needs so that a name swapped for a symlink between a check and a
// use can never lead it outside the root.
#pragma once

#include <cstdint>
#include <filesystem>
#include <optional>
#include <string>
#include <vector>

namespace blocks::tools {

class Folder {
 public:
  // Opens `dir` (it may itself be reached through symlinks: the caller names it). Throws
  // std::runtime_error naming it when it is not a folder.
  static Folder Open(const std::filesystem::path& dir);
  Folder(Folder&& other) noexcept;
  Folder& operator=(Folder&& other) noexcept;
  Folder(const Folder&) = delete;
  Folder& operator=(const Folder&) = delete;
  ~Folder();

  // The subfolder `name` (one component: no '/', not "." or ".."), created (0755) when `create`
  // and missing. Throws std::runtime_error naming it when it is a symbolic link or not a folder,
  // or (with `exclusive`) when it exists already.
  Folder Sub(const std::string& name, bool create, bool exclusive = false) const;
  // Writes `bytes` to the file `name` in this folder, atomically (a temporary sibling, flushed,
  // then renamed over it). Throws std::runtime_error naming it.
  void WriteFile(const std::string& name, const std::vector<uint8_t>& bytes) const;
  // A descriptor of `name` opened for appending, created (0644) when missing; never through a
  // symbolic link. With `exclusive`, an existing file is refused. The caller owns the descriptor.
  int OpenAppend(const std::string& name, bool exclusive) const;

  // The regular file at `relative` (components separated by '/', none "." or ".."), read whole
  // and never from outside this folder: opened with openat2's RESOLVE_BENEATH (a symlink that
  // stays inside is followed, atomically), or where the kernel lacks it every component with
  // O_NOFOLLOW (any symlink refused). A folder at the end reads its index.html. nullopt with `why`
  // ("no such file", "not a file", "outside the served folder", "a symbolic link", "too large")
  // when it cannot be served; files over `max_bytes` are refused.
  // `name`, when given, receives the file's own name ("index.html" for a folder).
  std::optional<std::string> ReadFile(const std::string& relative, size_t max_bytes, std::string* why,
                                      std::string* name = nullptr) const;

  const std::filesystem::path& path() const { return path_; }
  int fd() const { return fd_; }

 private:
  Folder(int fd, std::filesystem::path path) : fd_(fd), path_(std::move(path)) {}
  int fd_ = -1;
  std::filesystem::path path_;  // for messages
};

}  // namespace blocks::tools
