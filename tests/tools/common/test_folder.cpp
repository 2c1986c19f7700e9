// Files under a folder held by its descriptor (Folder), and a line log that never keeps a torn
// line: what the server writes and serves through.
#include <gtest/gtest.h>

#include <sys/resource.h>

#include <csignal>
#include <filesystem>
#include <fstream>
#include <string>

#include "common/files.h"
#include "common/folder.h"
#include "temp_dir.h"

namespace blocks::tools {
namespace test_folder {

namespace fs = std::filesystem;

fs::path FreshFolder(const std::string& name) {
  const fs::path p = testing::FreshTemp("blocks_folder_test_", name);
  fs::create_directories(p);
  return p;
}

TEST(Folder, NeverWritesThroughASymlinkAndCreatesExclusivelyWhenAsked) {
  const fs::path root = FreshFolder("root"), elsewhere = FreshFolder("elsewhere");
  fs::create_directory_symlink(elsewhere, root / "link");
  const Folder f = Folder::Open(root);
  EXPECT_THROW(f.Sub("link", true), std::runtime_error);
  try {
    f.Sub("link", false);
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("symbolic link"), std::string::npos) << e.what();
  }
  const Folder sub = f.Sub("real", true, true);
  EXPECT_THROW(f.Sub("real", true, true), std::runtime_error);  // exists already
  EXPECT_THROW(f.Sub("../x", true), std::runtime_error);
  sub.WriteFile("a.png", {1, 2, 3});
  EXPECT_EQ(fs::file_size(root / "real" / "a.png"), 3u);
  fs::create_symlink(elsewhere / "target.txt", root / "real" / "log.jsonl");
  EXPECT_THROW(sub.OpenAppend("log.jsonl", false), std::runtime_error);
  EXPECT_FALSE(fs::exists(elsewhere / "target.txt"));
  const int fd = sub.OpenAppend("fresh.jsonl", true);
  EXPECT_GE(fd, 0);
  EXPECT_THROW(sub.OpenAppend("fresh.jsonl", true), std::runtime_error);
  LineLog log(fd, root / "real" / "fresh.jsonl", false);
  log.Append("{}");
  EXPECT_TRUE(fs::is_empty(elsewhere));
}

// A full disk (here a file-size limit) cuts a line short: the part written is taken back, so the
// log holds whole lines only and the caller hears of it.
TEST(LineLog, AShortWriteLeavesNoTornLine) {
  const fs::path dir = FreshFolder("short");
  const fs::path file = dir / "log.jsonl";
  LineLog log(file, false);
  log.Append("{\"seq\": 0}");
  const auto before = fs::file_size(file);
  const auto ignore = std::signal(SIGXFSZ, SIG_IGN);
  rlimit old{};
  ::getrlimit(RLIMIT_FSIZE, &old);
  rlimit small = old;
  small.rlim_cur = before + 100;
  ASSERT_EQ(::setrlimit(RLIMIT_FSIZE, &small), 0);
  EXPECT_THROW(log.Append("{\"seq\": 1, \"text\": \"" + std::string(500, 'x') + "\"}"), std::runtime_error);
  ::setrlimit(RLIMIT_FSIZE, &old);
  std::signal(SIGXFSZ, ignore);
  EXPECT_EQ(fs::file_size(file), before);
  log.Append("{\"seq\": 1}");
  std::ifstream in(file);
  std::string a, b;
  std::getline(in, a);
  std::getline(in, b);
  EXPECT_EQ(a, "{\"seq\": 0}");
  EXPECT_EQ(b, "{\"seq\": 1}");
}

}  // namespace test_folder
}  // namespace blocks::tools
