// The house's rules, read from the source tree itself: every #include points down a layer (or
// stays in its room), tools/ holds only rooms, the command reference in docs/CLI.md is the
// program's own --help, and no file carries a tracker's numbers, notes on how the work was
// organised, or paths of one developer's machine. Each checker is also run on a planted tree, so
// that a checker which finds nothing cannot pass unseen.
#include <gtest/gtest.h>

#include <algorithm>
#include <array>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <map>
#include <regex>
#include <set>
#include <sstream>
#include <string>
#include <vector>

#include "cli_run.h"
#include "temp_dir.h"

namespace test_house {

namespace fs = std::filesystem;

// The layers, bottom to top. A room may include its own headers and those of the rooms it lists.
// sim, learn and render are libraries apart, but for render's plain scene data (render_scene:
// blocks/render/scene.h, no GL), which sim fills; the tools' rooms stand on them.
const std::map<std::string, std::set<std::string>>& Allowed() {
  static const std::map<std::string, std::set<std::string>> kAllowed = {
      {"sim", {"render_scene"}},
      {"render", {"render_scene"}},
      {"learn", {}},
      {"common", {"sim", "learn", "render", "render_scene"}},
      {"agent", {"sim", "learn", "render", "render_scene", "common"}},
      {"media", {"sim", "learn", "render", "render_scene", "common", "agent"}},
      {"experiments", {"sim", "learn", "render", "render_scene", "common", "agent", "media"}},
      {"serve", {"sim", "learn", "render", "render_scene", "common", "agent", "media", "experiments"}},
      {"python", {"sim", "learn", "render", "render_scene", "common", "agent", "media", "experiments"}},
      {"cli", {"sim", "learn", "render", "render_scene", "common", "agent", "media", "experiments", "serve"}},
  };
  return kAllowed;
}

// The room a source file lives in ("" for files outside the rooms: tests, benchmarks).
std::string RoomOf(const fs::path& relative) {
  const std::string p = relative.generic_string();
  for (const char* lib : {"sim/", "learn/", "render/"})
    if (p.rfind(lib, 0) == 0) return std::string(lib, std::char_traits<char>::length(lib) - 1);
  if (p.rfind("tools/", 0) == 0) {
    const std::string rest = p.substr(6);
    const size_t slash = rest.find('/');
    if (slash != std::string::npos && Allowed().count(rest.substr(0, slash))) return rest.substr(0, slash);
  }
  return {};
}

// The room an include names: "blocks/LIB/..." for the libraries and the agent's public headers,
// "ROOM/..." for the tools' rooms, a file beside the includer for its own room.
std::string RoomOfInclude(const std::string& include, const fs::path& includer, const std::string& own_room) {
  if (include == "blocks/render/scene.h") return "render_scene";
  if (include.rfind("blocks/", 0) == 0) {
    const std::string rest = include.substr(7);
    return rest.substr(0, rest.find('/'));
  }
  const size_t slash = include.find('/');
  if (slash != std::string::npos && Allowed().count(include.substr(0, slash))) return include.substr(0, slash);
  if (fs::exists(includer.parent_path() / include)) return own_room;
  return "?";
}

// Every include of a room's file that points up a layer (or sideways, or nowhere known), as
// "FILE:LINE: #include "X" (ROOM may include ...)".
std::vector<std::string> UpwardIncludes(const fs::path& root) {
  std::vector<std::string> found;
  const std::regex include_line(R"(^\s*#\s*include\s*[<"]([^">]+)[">])");
  for (const char* top : {"sim", "learn", "render", "tools"}) {
    if (!fs::is_directory(root / top)) continue;
    for (const auto& e : fs::recursive_directory_iterator(root / top)) {
      const std::string ext = e.path().extension().string();
      if (!e.is_regular_file() || (ext != ".h" && ext != ".cpp" && ext != ".hpp")) continue;
      const fs::path rel = fs::relative(e.path(), root);
      const std::string room = RoomOf(rel);
      if (room.empty()) {
        found.push_back(rel.generic_string() + ": a source file outside every room");
        continue;
      }
      std::ifstream in(e.path());
      std::string line;
      for (int n = 1; std::getline(in, line); ++n) {
        std::smatch m;
        if (!std::regex_search(line, m, include_line)) continue;
        const std::string include = m[1];
        // Angle includes of anything but the project's own headers are the system's and third parties'.
        if (line.find('<') != std::string::npos && include.rfind("blocks/", 0) != 0) continue;
        const std::string to = RoomOfInclude(include, e.path(), room);
        if (to == room || Allowed().at(room).count(to)) continue;
        std::string may;
        for (const auto& r : Allowed().at(room)) may += (may.empty() ? "" : ", ") + r;
        found.push_back(rel.generic_string() + ":" + std::to_string(n) + ": #include \"" + include + "\" (" + room +
                        " may include only itself" + (may.empty() ? "" : " and " + may) + ")");
      }
    }
  }
  std::sort(found.begin(), found.end());
  return found;
}

// What tools/ holds besides its rooms: only the files that explain or build the folder.
std::vector<std::string> StrayToolsEntries(const fs::path& root) {
  std::vector<std::string> stray;
  const std::set<std::string> kFolders = {"drivers", "scripts"};
  const std::set<std::string> kFiles = {"CMakeLists.txt", "README.md"};
  for (const auto& e : fs::directory_iterator(root / "tools")) {
    const std::string name = e.path().filename().string();
    const bool ok = e.is_directory() ? (Allowed().count(name) > 0 || kFolders.count(name) > 0) : kFiles.count(name) > 0;
    if (!ok) stray.push_back(name);
  }
  std::sort(stray.begin(), stray.end());
  return stray;
}

// Text that speaks of the tracker or of one developer's machine rather than of the software. The
// patterns are assembled so that this file does not match them itself.
std::vector<std::string> WorkNotes(const fs::path& root) {
  const std::string issue = std::string("[Ii]ssues?") + R"( #?[0-9])";
  const std::string machine = std::string("/") + "(work|home)" + "/";
  const std::string rounds = std::string(R"(\b(third|fourth|fifth|sixth|seventh|eighth|ninth|tenth) )") + "round";
  const std::regex pattern(issue + "|" + machine + "|" + rounds);
  std::vector<std::string> found;
  auto check = [&](const fs::path& file) {
    const std::string ext = file.extension().string();
    for (const char* binary : {".png", ".gif", ".gz", ".blkm", ".ckpt", ".o", ".a", ".so"})
      if (ext == binary) return;
    std::ifstream in(file, std::ios::binary);
    std::string line;
    for (int n = 1; std::getline(in, line); ++n) {
      std::smatch m;
      if (std::regex_search(line, m, pattern))
        found.push_back(fs::relative(file, root).generic_string() + ":" + std::to_string(n) + ": " + m.str(0));
    }
  };
  for (const char* top : {"sim", "learn", "render", "tools", "tests", "docs", "bench", "cmake", "scenes", ".ci"}) {
    if (!fs::is_directory(root / top)) continue;
    for (const auto& e : fs::recursive_directory_iterator(root / top))
      if (e.is_regular_file()) check(e.path());
  }
  for (const char* file : {"README.md", "CMakeLists.txt"})
    if (fs::exists(root / file)) check(root / file);
  std::sort(found.begin(), found.end());
  return found;
}

std::string Joined(const std::vector<std::string>& lines) {
  std::string out;
  for (const auto& l : lines) out += l + "\n";
  return out;
}

void WriteText(const fs::path& file, const std::string& text) {
  fs::create_directories(file.parent_path());
  std::ofstream(file) << text;
}

const fs::path kSource = BLOCKS_SOURCE_DIR;

// A fresh empty folder of this test's own.
fs::path Planted(const std::string& name) {
  const fs::path p = blocks::testing::FreshTemp("blocks_house_", name);
  fs::create_directories(p);
  return p;
}

TEST(House, NoIncludePointsUpALayer) {
  const auto found = UpwardIncludes(kSource);
  EXPECT_TRUE(found.empty()) << Joined(found);
}

TEST(House, APlantedUpwardIncludeIsFound) {
  // The real tree's rooms, copied, with one include pointing up in each of three places.
  const fs::path tmp = Planted("includes");
  for (const char* top : {"sim", "learn", "render", "tools"})
    fs::copy(kSource / top, tmp / top, fs::copy_options::recursive);
  ASSERT_TRUE(UpwardIncludes(tmp).empty()) << "the copy starts clean";
  std::ofstream(tmp / "learn/src/data.cpp", std::ios::app) << "#include \"blocks/agent/models.h\"\n";
  std::ofstream(tmp / "tools/common/files.h", std::ios::app) << "#include \"experiments/table.h\"\n";
  std::ofstream(tmp / "tools/media/episode_images.cpp", std::ios::app) << "#include \"serve/server.h\"\n";
  std::ofstream(tmp / "tools/agent/src/models.cpp", std::ios::app) << "#include \"media/episode_images.h\"\n";
  std::ofstream(tmp / "sim/src/simulator.cpp", std::ios::app) << "#include \"blocks/render/renderer.h\"\n";
  const auto found = UpwardIncludes(tmp);
  ASSERT_EQ(found.size(), 5u) << Joined(found);
  EXPECT_NE(found[0].find("learn/src/data.cpp"), std::string::npos) << found[0];
  EXPECT_NE(found[0].find("learn may include only itself"), std::string::npos) << found[0];
  EXPECT_NE(Joined(found).find("tools/common/files.h"), std::string::npos);
  EXPECT_NE(Joined(found).find("tools/media/episode_images.cpp"), std::string::npos);
  EXPECT_NE(Joined(found).find("tools/agent/src/models.cpp"), std::string::npos);
  EXPECT_NE(Joined(found).find("sim/src/simulator.cpp"), std::string::npos) << "sim may read render's scene, not draw";
}

TEST(House, ToolsHoldsRoomsOnly) {
  const auto stray = StrayToolsEntries(kSource);
  EXPECT_TRUE(stray.empty()) << Joined(stray);
  size_t entries = 0;
  for ([[maybe_unused]] const auto& e : fs::directory_iterator(kSource / "tools")) ++entries;
  EXPECT_LE(entries, 12u);
  const fs::path tmp = Planted("tools");
  fs::create_directories(tmp / "tools/common");
  WriteText(tmp / "tools/helpers.cpp", "");
  EXPECT_EQ(StrayToolsEntries(tmp), std::vector<std::string>{"helpers.cpp"});
}

TEST(House, NoTrackerNumbersWorkNotesOrMachinePaths) {
  const auto found = WorkNotes(kSource);
  EXPECT_TRUE(found.empty()) << Joined(found);
  const fs::path tmp = Planted("notes");
  WriteText(tmp / "docs/a.md", std::string("fixed for iss") + "ue 32\n");
  WriteText(tmp / "tools/common/b.cpp", std::string("// measured in /wo") + "rk/run7\n");
  WriteText(tmp / "README.md", std::string("as in the fifth ro") + "und\nclean line\n");
  const auto planted = WorkNotes(tmp);
  EXPECT_EQ(planted.size(), 3u) << Joined(planted);
}

// docs/CLI.md is what `blocks --markdown-help` prints: regenerate it with
// ./build/tools/blocks --markdown-help > docs/CLI.md
TEST(House, TheCommandReferenceIsTheProgramsHelp) {
  const blocks::testing::CliRun r = blocks::testing::RunShell(std::string("'") + BLOCKS_BINARY + "' --markdown-help");
  ASSERT_EQ(r.code, 0) << r.output;
  std::ifstream in(kSource / "docs/CLI.md");
  ASSERT_TRUE(in) << "docs/CLI.md is missing";
  std::stringstream doc;
  doc << in.rdbuf();
  EXPECT_EQ(r.output, doc.str()) << "docs/CLI.md differs from the program's help: regenerate it with "
                                    "./build/tools/blocks --markdown-help > docs/CLI.md";
  // Every command's own section is there, so the comparison above is over the whole reference.
  for (const char* section : {"## blocks train baseline", "## blocks table", "## blocks serve", "## blocks compare"})
    EXPECT_NE(r.output.find(section), std::string::npos) << section;
}

}  // namespace test_house
