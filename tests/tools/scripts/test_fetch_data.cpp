// tools/scripts/fetch_data.sh, the set-up path of a machine without the corpus: it downloads from a
// mirror (here a file:// URL, the same path as the network one through curl), verifies the
// checksums, refuses a corrupted file, and offline says what to fetch by hand and where.
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>

#include "cli_run.h"
#include "data_dir.h"

namespace test_fetch_data {

namespace fs = std::filesystem;
using blocks::testing::CliRun;
using blocks::testing::FreshTemp;
using blocks::testing::RunShell;

const char* const kFiles[] = {"trainset_blank.json.gz", "devset_blank.json.gz", "testset_blank.json.gz",
                              "trainset.json.gz",       "devset.json.gz",       "testset.json.gz"};

CliRun Fetch(const std::string& url, const fs::path& dir) {
  return RunShell("BLOCKS_DATA_URL='" + url + "' bash '" + std::string(BLOCKS_SOURCE_DIR) + "/tools/scripts/fetch_data.sh' '" +
                  dir.string() + "'");
}

// Each test has its own mirror: ctest runs them in parallel and one corrupts its copy.
fs::path Mirror(const std::string& name) {
  const fs::path mirror = FreshTemp("blocks_fetch_", name);
  fs::create_directories(mirror);
  for (const char* f : kFiles) fs::copy_file(blocks::testing::DataDir() / f, mirror / f);
  return mirror;
}

TEST(FetchData, DownloadsFromAMirrorAndVerifiesTheChecksums) {
  const fs::path mirror = Mirror("mirror_good"), out = FreshTemp("blocks_fetch_", "out");
  CliRun r = Fetch("file://" + mirror.string(), out);
  ASSERT_EQ(r.code, 0) << r.output;
  EXPECT_NE(r.output.find("[1/6] downloading"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("corpus verified"), std::string::npos) << r.output;
  for (const char* f : kFiles) {
    EXPECT_EQ(fs::file_size(out / f), fs::file_size(mirror / f)) << f;
    EXPECT_FALSE(fs::exists(out / (std::string(f) + ".part"))) << f;
  }
  // A second run fetches nothing and verifies again.
  r = Fetch("file:///nonexistent", out);
  EXPECT_EQ(r.code, 0) << r.output;
  EXPECT_NE(r.output.find("already there"), std::string::npos) << r.output;
  fs::remove_all(mirror);
  fs::remove_all(out);
}

TEST(FetchData, ACorruptedFileIsRefusedAndOfflineItSaysWhatToFetch) {
  const fs::path mirror = Mirror("mirror_bad"), out = FreshTemp("blocks_fetch_", "bad");
  std::ofstream(mirror / "devset_blank.json.gz", std::ios::app) << "x";
  CliRun r = Fetch("file://" + mirror.string(), out);
  EXPECT_EQ(r.code, 4) << r.output;
  EXPECT_NE(r.output.find("devset_blank.json.gz: FAILED"), std::string::npos) << r.output;
  const fs::path offline = FreshTemp("blocks_fetch_", "offline");
  r = Fetch("file:///nonexistent/mirror", offline);
  EXPECT_EQ(r.code, 3) << r.output;
  EXPECT_NE(r.output.find("fetch these files by hand"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("testset_blank.json.gz"), std::string::npos) << r.output;
  EXPECT_FALSE(fs::exists(offline / "trainset_blank.json.gz.part"));
  for (const auto& d : {mirror, out, offline}) fs::remove_all(d);
}

}  // namespace test_fetch_data
