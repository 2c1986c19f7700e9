// `blocks view`: the viewer written into a folder of every kind the program writes (simulate,
// merge with and without images, task, episode, a folder of episode folders, whole tasks) holds
// a row per episode or move whose every link exists inside the folder, summary figures that are
// the rows' own, thumbnails about 200 px wide (kept by a second run), and refuses other folders.
// The page's filters, search and paging in a real browser: tests/tools/media/view_browser_test.py.
#include <gtest/gtest.h>

#include <algorithm>
#include <filesystem>
#include <fstream>
#include <regex>
#include <set>
#include <sstream>

#include <nlohmann/json.hpp>

#include "cli_run.h"
#include "data_dir.h"
#include "fixture_dir.h"
#include "blocks/render/renderer.h"

namespace test_view {

namespace fs = std::filesystem;
using blocks::testing::Blocks;
using blocks::testing::CliRun;
using nlohmann::json;

std::string DataFlag() { return " --data " + blocks::testing::DataDir().string(); }
fs::path Temp(const std::string& name) { return blocks::testing::FreshTemp("blocks_view_", name); }

std::string Read(const fs::path& f) {
  std::ifstream in(f);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

// The value a view/*.js file assigns: "window.NAME = {...};\n".
json Script(const fs::path& file, const std::string& name) {
  const std::string text = Read(file), head = "window." + name + " = ";
  EXPECT_EQ(text.rfind(head, 0), 0u) << file;
  EXPECT_GE(text.size(), head.size() + 2);
  return json::parse(text.substr(head.size(), text.size() - head.size() - 2));
}

fs::path Models() {
  return blocks::testing::CachedFixture("view_models", [](const fs::path& d) {
    ASSERT_EQ(Blocks("train baseline --epochs 1 --out " + d.string() + DataFlag()).code, 0);
  });
}

// Every file an entry links, relative to the folder.
std::vector<std::string> EntryLinks(const json& e) {
  std::vector<std::string> out;
  for (const auto& i : e["images"]) out.push_back(i.get<std::string>());
  for (const char* k : {"animation", "thumb", "record_file"})
    if (!e[k].get<std::string>().empty()) out.push_back(e[k].get<std::string>());
  return out;
}

// The page and its files are there, every link lies inside `dir` and exists; returns data.js.
json CheckView(const fs::path& dir) {
  CliRun r = Blocks("view " + dir.string());
  EXPECT_EQ(r.code, 0) << r.output;
  for (const char* f : {"index.html", "view/viewer.js", "view/viewer.css", "view/data.js", "view/records.js"})
    EXPECT_TRUE(fs::is_regular_file(dir / f)) << f;
  const json data = Script(dir / "view/data.js", "BLOCKS_VIEW");
  const json records = Script(dir / "view/records.js", "BLOCKS_VIEW_RECORDS");
  EXPECT_EQ(records.size(), data["entries"].size()) << "a record per row";
  for (const auto& e : data["entries"]) {
    EXPECT_LT(e["record"].get<size_t>(), records.size());
    for (const auto& l : EntryLinks(e)) {
      EXPECT_EQ(l.find(".."), std::string::npos) << l;
      EXPECT_FALSE(fs::path(l).is_absolute()) << l;
      EXPECT_TRUE(fs::is_regular_file(dir / l)) << l;
    }
  }
  return data;
}

double Median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  const size_t m = v.size() / 2;
  return v.size() % 2 ? v[m] : (v[m - 1] + v[m]) / 2;
}

TEST(View, ASimulateFolderHasARowPerEpisodeWithThumbnailsAndItsOwnFigures) {
  const fs::path out = Temp("sim");
  ASSERT_EQ(Blocks("simulate --split dev --shard 0/30 --images --animate --models " + Models().string() + " --out " + out.string() + DataFlag()).code, 0);
  const json data = CheckView(out);
  EXPECT_EQ(data["kind"], "simulate");
  ASSERT_EQ(data["entries"].size(), 12u) << "a row per episode (360 / 30)";
  EXPECT_EQ(data["meta"]["error_cdf"], "error_cdf.png");
  std::vector<double> source;
  std::set<std::string> thumbs;
  for (const auto& e : data["entries"]) {
    ASSERT_EQ(e["images"].size(), 1u);
    EXPECT_FALSE(e["animation"].get<std::string>().empty()) << "--animate: a GIF per episode";
    EXPECT_FALSE(e["instruction"].get<std::string>().empty());
    thumbs.insert(e["thumb"].get<std::string>());
    source.push_back(e["source_error"].get<double>());
    const blocks::render::Image t = blocks::render::ReadPng(out / e["thumb"].get<std::string>());
    EXPECT_EQ(t.width, 200);
    const blocks::render::Image full = blocks::render::ReadPng(out / e["images"][0].get<std::string>());
    EXPECT_NEAR(t.height, full.height * 200.0 / full.width, 1.0) << "in proportion";
  }
  EXPECT_EQ(thumbs.size(), 12u);
  const json& s = data["summary"];
  EXPECT_EQ(s["entries"], 12);
  EXPECT_NEAR(s["source_error"]["median"].get<double>(), Median(source), 1e-9);
  EXPECT_LE(s["source_error"]["median_ci95"][0].get<double>(), s["source_error"]["median"].get<double>());
  EXPECT_GE(s["source_error"]["mean_ci95"][1].get<double>(), s["source_error"]["mean"].get<double>());
  EXPECT_EQ(s["advised"], 0) << "protocol none";
  ASSERT_TRUE(s["tilted"].is_number()) << "every record says how many blocks are tilted";
  int tilted = 0;
  {
    std::ifstream in(out / "episodes.jsonl");
    for (std::string line; std::getline(in, line);) tilted += json::parse(line)["physics"]["tilted"].get<int>();
  }
  EXPECT_EQ(s["tilted"], tilted);
  // The success rate (agent/success.h) beside the right-block rate: the summary.json's counts, per
  // row a boolean for the column and the filter.
  const json run = json::parse(std::ifstream(out / "summary.json"));
  ASSERT_TRUE(s["success"].is_object() && s["right_block"].is_object());
  EXPECT_NEAR(s["success"]["mean"].get<double>(), run["success"]["rate_percent"].get<double>(), 1e-9);
  EXPECT_NEAR(s["right_block"]["mean"].get<double>(), 100.0 * run["grasped_gold_block"].get<int>() / 12, 1e-9);
  int succeeded = 0;
  for (const auto& e : data["entries"]) succeeded += e["success"].get<bool>();
  EXPECT_EQ(succeeded, run["success"]["count"]);
  // A second view makes no thumbnail again.
  CliRun again = Blocks("view " + out.string());
  EXPECT_NE(again.output.find("0 thumbnails made, 12 kept"), std::string::npos) << again.output;
  // The folder moves with its page: links are relative.
  const fs::path moved = Temp("sim_moved");
  fs::rename(out, moved);
  for (const auto& e : data["entries"])
    for (const auto& l : EntryLinks(e)) EXPECT_TRUE(fs::exists(moved / l)) << l;
  fs::remove_all(moved);
}

TEST(View, MergedShardsAreViewedWithTheirImagesOrGracefullyWithout) {
  const fs::path s0 = Temp("shard0"), s1 = Temp("shard1"), merged = Temp("merged");
  for (const auto& [d, i] : {std::pair{s0, 0}, std::pair{s1, 1}})
    ASSERT_EQ(Blocks("simulate --split dev --shard " + std::to_string(i) + "/40 --images --models " + Models().string() + " --out " +
                     d.string() + DataFlag()).code, 0);
  ASSERT_EQ(Blocks("merge " + s0.string() + " " + s1.string() + " --out " + merged.string() + " --allow-partial").code, 0);
  json data = CheckView(merged);
  EXPECT_EQ(data["kind"], "merge");
  EXPECT_EQ(data["entries"].size(), 18u);
  const bool carried = fs::exists(merged / "images");
  for (const auto& e : data["entries"]) EXPECT_EQ(e["images"].size(), carried ? 1u : 0u) << e["title"];
  // The shards' images gone (the merged folder copied off its machine): the rows stay, without pictures.
  fs::remove_all(s0);
  fs::remove_all(s1);
  fs::remove_all(merged / "images");
  data = CheckView(merged);
  EXPECT_EQ(data["entries"].size(), 18u);
  for (const auto& e : data["entries"]) {
    EXPECT_TRUE(e["images"].empty());
    EXPECT_EQ(e["thumb"], "");
  }
  const std::string notes = data["notes"].dump();
  EXPECT_NE(notes.find("images are not in this folder"), std::string::npos) << notes;
  fs::remove_all(merged);
}

TEST(View, ATaskFolderHasAMovePerRowWithBeforeAfterAndAnimation) {
  const fs::path out = Temp("task");
  ASSERT_EQ(Blocks("task --split dev --index 0 --gold --animate --size 96 --out " + out.string() + DataFlag()).code, 0);
  const json data = CheckView(out);
  EXPECT_EQ(data["kind"], "task");
  ASSERT_EQ(data["entries"].size(), 10u);
  for (size_t m = 0; m < 10; ++m) {
    const json& e = data["entries"][m];
    ASSERT_EQ(e["images"].size(), 2u) << "the board before and after the move";
    char after[32], gif[32];
    std::snprintf(after, sizeof after, "state_%02zu.png", m + 1);
    std::snprintf(gif, sizeof gif, "move_%02zu.gif", m + 1);
    EXPECT_EQ(e["images"][1], after);
    EXPECT_EQ(e["animation"], gif);
    EXPECT_EQ(e["record_file"], "task.json");
    EXPECT_EQ(e["models"], "gold");
    EXPECT_TRUE(e.contains("drift_max"));
  }
  fs::remove_all(out);
}

TEST(View, AnEpisodeFolderAndAFolderOfThemAsDemoWritesIt) {
  const fs::path root = Temp("demo");
  for (int i : {0, 9})
    ASSERT_EQ(Blocks("episode --split dev --index " + std::to_string(i) + " --models " + Models().string() +
                     (i == 0 ? " --animate" : "") + " --out " +
                     (root / ("move" + std::to_string(i))).string() + DataFlag()).code, 0);
  const json one = CheckView(root / "move0");
  EXPECT_EQ(one["kind"], "episode");
  ASSERT_EQ(one["entries"].size(), 1u);
  EXPECT_EQ(one["entries"][0]["images"], json::array({"episode.png"}));
  EXPECT_EQ(one["entries"][0]["animation"], "episode.gif");
  EXPECT_EQ(one["entries"][0]["record_file"], "episode.json");
  const json all = CheckView(root);
  EXPECT_EQ(all["kind"], "folders");
  ASSERT_EQ(all["entries"].size(), 2u);
  EXPECT_EQ(all["entries"][0]["images"], json::array({"move0/episode.png"}));
  EXPECT_EQ(all["entries"][1]["record_file"], "move9/episode.json");
  EXPECT_EQ(all["entries"][1]["animation"], "") << "no --animate";
  EXPECT_EQ(all["entries"][1]["index"], 9);
  EXPECT_EQ(all["summary"]["advised"], 0);
  fs::remove_all(root);
}

TEST(View, DamagedFoldersAreShownWithNotesOrRefusedByName) {
  const fs::path out = Temp("damaged");
  ASSERT_EQ(Blocks("simulate --split dev --shard 1/60 --images --models " + Models().string() + " --out " + out.string() + DataFlag()).code, 0);
  // A torn last line (an interrupted run) and an image that is not a PNG.
  { std::ofstream(out / "episodes.jsonl", std::ios::app) << "{\"index\": 7"; }
  const std::string whole = Read(out / "episodes.jsonl");
  const json first = json::parse(whole.substr(0, whole.find('\n')));
  const fs::path broken = out / "images" / ("episode_" + std::to_string(first["index"].get<int>()) + ".png");
  { std::ofstream(broken, std::ios::trunc) << "not a png"; }
  CliRun r = Blocks("view " + out.string());
  ASSERT_EQ(r.code, 0) << r.output;
  EXPECT_NE(r.output.find("torn line"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find(broken.filename().string()), std::string::npos) << r.output;
  const json data = Script(out / "view/data.js", "BLOCKS_VIEW");
  EXPECT_EQ(data["entries"].size(), 6u) << "360 / 60 whole lines";
  EXPECT_EQ(data["entries"][0]["thumb"], "") << "no thumbnail of a broken image";
  // A line that is not a record is an error naming the file and line; nothing is written.
  fs::remove_all(out / "view");
  fs::remove(out / "index.html");
  { std::ofstream(out / "episodes.jsonl", std::ios::trunc) << whole.substr(0, whole.rfind('{')) << "{\"index\": 1, \"index\": 2}\n"; }
  r = Blocks("view " + out.string());
  EXPECT_EQ(r.code, 2);
  EXPECT_NE(r.output.find("episodes.jsonl:7"), std::string::npos) << r.output;
  EXPECT_FALSE(fs::exists(out / "index.html"));
  // A folder of none of the kinds is refused by name.
  const fs::path other = Temp("other");
  fs::create_directories(other);
  r = Blocks("view " + other.string());
  EXPECT_EQ(r.code, 2);
  EXPECT_NE(r.output.find("not a folder blocks writes"), std::string::npos) << r.output;
  EXPECT_FALSE(fs::exists(other / "index.html"));
  fs::remove_all(out);
  fs::remove_all(other);
}

}  // namespace test_view
