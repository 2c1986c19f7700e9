// `blocks view`: the static page of a simulate or task folder links only files that exist, has a
// row per episode or move, and is refused for a folder that is neither.
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <regex>
#include <set>
#include <sstream>

#include "../cli_run.h"
#include "../data_dir.h"
#include "../fixture_dir.h"

namespace {

namespace fs = std::filesystem;
using blocks::testing::Blocks;
using blocks::testing::CliRun;

std::string DataFlag() { return " --data " + blocks::testing::DataDir().string(); }
fs::path Temp(const std::string& name) { return blocks::testing::FreshTemp("blocks_view_", name); }

std::string Read(const fs::path& f) {
  std::ifstream in(f);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

// Every href and src of the page, resolved against its folder.
std::vector<std::string> Links(const std::string& html) {
  std::vector<std::string> out;
  const std::regex attr(R"re((?:href|src)="([^"]*)")re");
  for (auto it = std::sregex_iterator(html.begin(), html.end(), attr); it != std::sregex_iterator(); ++it)
    out.push_back((*it)[1].str());
  return out;
}

size_t Count(const std::string& s, const std::string& what) {
  size_t n = 0;
  for (size_t p = s.find(what); p != std::string::npos; p = s.find(what, p + 1)) ++n;
  return n;
}

TEST(View, ASimulateFolderPageLinksItsImagesAndTheCdf) {
  const fs::path models = blocks::testing::CachedFixture("view_models", [](const fs::path& d) {
    ASSERT_EQ(Blocks("train baseline --epochs 1 --out " + d.string() + DataFlag()).code, 0);
  });
  const fs::path out = Temp("sim");
  ASSERT_EQ(Blocks("simulate --split dev --shard 0/30 --images --animate --models " + models.string() + " --out " + out.string() + DataFlag()).code, 0);
  CliRun r = Blocks("view " + out.string());
  ASSERT_EQ(r.code, 0) << r.output;
  const std::string html = Read(out / "index.html");
  EXPECT_EQ(Count(html, "<tr>") - 1, 12u) << "a row per episode (360 / 30) besides the header";
  const auto links = Links(html);
  std::set<std::string> distinct(links.begin(), links.end());
  EXPECT_TRUE(distinct.count("error_cdf.png"));
  EXPECT_GE(distinct.size(), 25u) << "the CDF and every episode's image and animation";
  EXPECT_EQ(Count(html, ".gif\""), 12u) << "an animation link per episode";
  for (const auto& l : links) {
    EXPECT_EQ(l.find(".."), std::string::npos) << l;
    EXPECT_TRUE(fs::exists(out / l)) << l;
  }
  // The folder moves with its page: links are relative.
  const fs::path moved = Temp("sim_moved");
  fs::rename(out, moved);
  for (const auto& l : links) EXPECT_TRUE(fs::exists(moved / l)) << l;
  fs::remove_all(moved);
}

TEST(View, ATaskFolderPageHasAMovePerRowAndOtherFoldersAreRefused) {
  const fs::path out = Temp("task");
  ASSERT_EQ(Blocks("task --split dev --index 0 --gold --animate --size 96 --out " + out.string() + DataFlag()).code, 0);
  ASSERT_EQ(Blocks("view " + out.string()).code, 0);
  const std::string html = Read(out / "index.html");
  EXPECT_EQ(Count(html, "<tr>") - 1, 10u);
  EXPECT_EQ(Count(html, "move_"), 10u) << "each move's animation linked";
  for (const auto& l : Links(html)) EXPECT_TRUE(fs::exists(out / l)) << l;
  const fs::path other = Temp("other");
  fs::create_directories(other);
  CliRun r = Blocks("view " + other.string());
  EXPECT_EQ(r.code, 2);
  EXPECT_NE(r.output.find("neither a simulate folder"), std::string::npos) << r.output;
  EXPECT_FALSE(fs::exists(other / "index.html"));
  fs::remove_all(out);
  fs::remove_all(other);
}

}  // namespace
