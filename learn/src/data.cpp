#include "blocks/learn/data.h"

#include "blocks/learn/tokenizer.h"

#include <zlib.h>

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <nlohmann/json.hpp>
#include <sstream>
#include <stdexcept>

namespace blocks::learn {

namespace fs = std::filesystem;
using nlohmann::json;

namespace {

// Whole file, gunzipped when it is gzip (zlib reads plain files transparently).
std::string ReadMaybeGzip(const fs::path& file) {
  if (!fs::exists(file)) throw std::runtime_error(file.string() + ": no such file");
  gzFile gz = gzopen(file.c_str(), "rb");
  if (gz == nullptr) throw std::runtime_error(file.string() + ": cannot open");
  std::string out;
  char buf[1 << 16];
  for (;;) {
    const int n = gzread(gz, buf, sizeof buf);
    if (n < 0) {
      int err = 0;
      std::string msg = gzerror(gz, &err);
      gzclose(gz);
      throw std::runtime_error(file.string() + ": gzip error: " + msg);
    }
    if (n == 0) break;
    out.append(buf, static_cast<size_t>(n));
  }
  // A stream cut short reads like a short file; zlib tells them apart at the end.
  int err = Z_OK;
  const std::string msg = gzerror(gz, &err);
  const int closed = gzclose(gz);
  if ((err != Z_OK && err != Z_STREAM_END) || closed == Z_BUF_ERROR)
    throw std::runtime_error(file.string() + ": the gzip stream ends early or is corrupt (" +
                             (err != Z_OK ? msg : std::string("unexpected end of file")) + "); download it again");
  return out;
}

[[noreturn]] void Fail(const fs::path& file, int line, const std::string& what) {
  std::ostringstream os;
  os << file.string() << ":" << line << ": " << what;
  throw std::runtime_error(os.str());
}

Eigen::Vector3d ReadBlock(const json& b, const fs::path& file, int line, int state, int index) {
  if (!b.is_array() || b.size() != 3)
    Fail(file, line, "state " + std::to_string(state) + " block " + std::to_string(index) +
                         " is not an [x, y, z] triple");
  Eigen::Vector3d p;
  for (int k = 0; k < 3; ++k) {
    if (!b[k].is_number())
      Fail(file, line, "state " + std::to_string(state) + " block " + std::to_string(index) +
                           " has a non-numeric coordinate");
    p[k] = b[k].get<double>();
    if (!std::isfinite(p[k]))
      Fail(file, line, "state " + std::to_string(state) + " block " + std::to_string(index) +
                           " has a non-finite coordinate");
  }
  if (std::abs(p.x()) > kMaxAbsXZ || std::abs(p.z()) > kMaxAbsXZ || p.y() < kMinHeight || p.y() > kMaxHeight) {
    std::ostringstream os;
    os << "state " << state << " block " << index << " at (" << p.x() << ", " << p.y() << ", " << p.z()
       << ") m is outside the table's box (|x|, |z| <= " << kMaxAbsXZ << " m, " << kMinHeight << " <= y <= " << kMaxHeight
       << " m)";
    Fail(file, line, os.str());
  }
  return p;
}

void ParseTask(const json& task, const fs::path& file, int line, Split* split) {
  if (!task.is_object()) Fail(file, line, "a task must be a JSON object");
  for (const char* key : {"states", "notes"})
    if (!task.contains(key) || !task[key].is_array())
      Fail(file, line, std::string("missing array field '") + key + "'");
  std::vector<std::vector<Eigen::Vector3d>> states;
  for (size_t s = 0; s < task["states"].size(); ++s) {
    const json& st = task["states"][s];
    if (!st.is_array()) Fail(file, line, "state " + std::to_string(s) + " is not a list of blocks");
    if (st.empty() || st.size() > static_cast<size_t>(kMaxBlocks))
      Fail(file, line, "state " + std::to_string(s) + " has " + std::to_string(st.size()) +
                           " blocks (1 to " + std::to_string(kMaxBlocks) + " expected)");
    std::vector<Eigen::Vector3d> blocks;
    for (size_t b = 0; b < st.size(); ++b)
      blocks.push_back(ReadBlock(st[b], file, line, static_cast<int>(s), static_cast<int>(b)));
    states.push_back(std::move(blocks));
  }
  if (task.contains("filename") && !task["filename"].is_string()) Fail(file, line, "'filename' must be a string");
  const std::string name = task.contains("filename") ? task["filename"].get<std::string>() : "line" + std::to_string(line);
  Task recorded;
  recorded.name = name;
  recorded.line = line;
  for (const auto& st : states) {
    World w;
    w.num_blocks = static_cast<int>(st.size());
    for (size_t k = 0; k < st.size(); ++k) w.xyz.col(static_cast<Eigen::Index>(k)) = st[k];
    recorded.states.push_back(w);
  }
  for (size_t m = 0; m < task["notes"].size(); ++m) {
    const json& note = task["notes"][m];
    const std::string where = "move " + std::to_string(m) + ": ";
    if (!note.is_object() || !note.contains("start") || !note.contains("finish") ||
        !note.contains("notes") || !note["start"].is_number_integer() ||
        !note["finish"].is_number_integer() || !note["notes"].is_array())
      Fail(file, line, where + "needs integer 'start', 'finish' and a 'notes' list");
    const int start = note["start"].get<int>();
    const int finish = note["finish"].get<int>();
    const int ns = static_cast<int>(states.size());
    if (start < 0 || start >= ns || finish < 0 || finish >= ns)
      Fail(file, line, where + "start " + std::to_string(start) + " / finish " +
                           std::to_string(finish) + " outside the " + std::to_string(ns) + " states");
    const auto& a = states[start];
    const auto& b = states[finish];
    if (a.size() != b.size()) Fail(file, line, where + "states differ in block count");
    // The moved block is the one that moved farthest (one training move also shifts a second
    // block by a simulator artefact).
    int moved = -1;
    double best = 0.0;
    for (size_t k = 0; k < a.size(); ++k) {
      const double d = (a[k] - b[k]).norm();
      if (d > best) {
        best = d;
        moved = static_cast<int>(k);
      }
    }
    if (moved < 0) Fail(file, line, where + "no block moved between states");
    const World& world = recorded.states[static_cast<size_t>(start)];
    const int begin = static_cast<int>(split->examples.size());
    for (size_t i = 0; i < note["notes"].size(); ++i) {
      const json& text = note["notes"][i];
      if (!text.is_string()) Fail(file, line, where + "instruction " + std::to_string(i) + " is not a string");
      const std::string s = text.get<std::string>();
      if (s.find_first_not_of(" \t\r\n") == std::string::npos)
        Fail(file, line, where + "instruction " + std::to_string(i) + " is empty");
      if (s.size() > kMaxInstructionChars)
        Fail(file, line, where + "instruction " + std::to_string(i) + " has " + std::to_string(s.size()) +
                             " characters (at most " + std::to_string(kMaxInstructionChars) + ")");
      Example ex;
      ex.world = world;
      ex.source = a[moved];
      ex.target = b[moved];
      ex.moved_block = moved;
      ex.instruction = s;
      ex.task = name;
      ex.move = static_cast<int>(m);
      ex.line = line;
      split->examples.push_back(std::move(ex));
    }
    const int end = static_cast<int>(split->examples.size());
    if (end > begin) split->moves.emplace_back(begin, end);
    recorded.moves.push_back({start, finish, moved, begin, end});
  }
  split->tasks.push_back(std::move(recorded));
}

}  // namespace

const char* QuantityName(Quantity q) { return q == Quantity::kSource ? "source" : "target"; }

Quantity ParseQuantity(const std::string& name) {
  if (name == "source") return Quantity::kSource;
  if (name == "target") return Quantity::kTarget;
  throw std::invalid_argument("'" + name + "' is neither source nor target");
}

Split LoadSplitFile(const fs::path& file, const std::string& name) { return ParseSplitText(ReadMaybeGzip(file), file, name); }

Split ParseSplitText(const std::string& text, const fs::path& file, const std::string& name) {
  Split split;
  split.name = name;
  split.file = file;
  split.checksum = static_cast<uint32_t>(crc32(crc32(0L, Z_NULL, 0), reinterpret_cast<const Bytef*>(text.data()),
                                               static_cast<uInt>(text.size())));
  size_t pos = 0;
  int line = 0;
  while (pos < text.size()) {
    size_t end = text.find('\n', pos);
    if (end == std::string::npos) end = text.size();
    ++line;
    const std::string_view row(text.data() + pos, end - pos);
    pos = end + 1;
    if (row.find_first_not_of(" \t\r") == std::string_view::npos) continue;
    json task;
    try {
      task = json::parse(row);
    } catch (const json::exception& e) {  // parse errors and number overflow
      Fail(file, line, std::string("malformed JSON: ") + e.what());
    }
    try {
      ParseTask(task, file, line, &split);
    } catch (const json::exception& e) {  // a field of a type the checks above did not foresee
      Fail(file, line, std::string("unexpected JSON: ") + e.what());
    }
  }
  if (split.examples.empty()) throw std::runtime_error(file.string() + ": holds no instructions");
  return split;
}

Split LoadSplit(const fs::path& dir, const std::string& split) {
  if (split != "train" && split != "dev" && split != "test")
    throw std::invalid_argument("unknown split '" + split + "' (train, dev or test)");
  return LoadSplitFile(dir / (split + "set_blank.json.gz"), split);
}

fs::path FindDataDir(const std::optional<fs::path>& flag) {
  std::vector<std::pair<std::string, fs::path>> tried;
  if (flag) {
    // An explicit flag is never silently replaced by another directory.
    if (fs::exists(*flag / "trainset_blank.json.gz")) return *flag;
    throw std::runtime_error("--data " + flag->string() +
                             ": no trainset_blank.json.gz there (run tools/fetch_data.sh DIR)");
  }
  if (const char* env = std::getenv("BLOCKS_DATA"); env != nullptr && *env != '\0')
    tried.emplace_back("$BLOCKS_DATA", fs::path(env));
  tried.emplace_back("./data", fs::path("data"));
  tried.emplace_back("../shared", fs::path("../shared/data/bisk2016"));
  for (const auto& [label, dir] : tried)
    if (fs::exists(dir / "trainset_blank.json.gz")) return dir;
  std::string msg = "blocks-world data not found; tried";
  for (const auto& [label, dir] : tried) msg += " " + dir.string() + " (" + label + ")";
  msg += ". Pass --data DIR or run tools/fetch_data.sh data";
  throw std::runtime_error(msg);
}

namespace {

const std::pair<const char*, const char*> kMirrorWords[] = {
    {"left", "right"},           {"leftmost", "rightmost"},   {"lefthand", "righthand"},
    {"lefts", "rights"},         {"east", "west"},             {"eastern", "western"},
    {"easternmost", "westernmost"}, {"eastward", "westward"},  {"northeast", "northwest"},
    {"southeast", "southwest"},  {"northeastern", "northwestern"}, {"southeastern", "southwestern"},
    {"southeasternmost", "southwesternmost"}, {"northeasternmost", "northwesternmost"},
    {"clockwise", "counterclockwise"}};

// After "right", these words mean "directly" ("right next to", "right above it").
bool RightMeansDirectly(const std::string& next) {
  static const char* const kWords[] = {"next", "above", "below", "beside", "on", "in", "at", "behind", "under",
                                       "over", "between", "by", "up", "down", "there", "here", "against", "into",
                                       "onto", "atop", "alongside", "beneath", "near", "where", "after", "before",
                                       "underneath", "across", "along", "adjacent"};
  for (const char* w : kWords)
    if (next == w) return true;
  return false;
}

}  // namespace

std::string MirrorInstruction(const std::string& instruction) {
  const std::vector<std::string> tokens = Tokenize(instruction);
  std::string out;
  for (size_t i = 0; i < tokens.size(); ++i) {
    std::string t = tokens[i];  // (Tokenize splits hyphens off: "lower-left" is three tokens)
    const bool directly = t == "right" && i + 1 < tokens.size() && RightMeansDirectly(tokens[i + 1]);
    if (!directly)
      for (const auto& [a, b] : kMirrorWords)
        if (t == a || t == b) {
          t = t == a ? b : a;
          break;
        }
    if (!out.empty()) out += ' ';
    out += t;
  }
  return out;
}

Example MirrorExample(const Example& ex) {
  Example m = ex;
  for (int k = 0; k < m.world.num_blocks; ++k) m.world.xyz(0, k) = -m.world.xyz(0, k);
  m.source.x() = -m.source.x();
  m.target.x() = -m.target.x();
  m.instruction = MirrorInstruction(ex.instruction);
  m.task = ex.task + " (mirrored)";
  return m;
}

Split WithMirroredMoves(const Split& split) {
  Split out = split;
  out.name = split.name + "+mirrored";
  const int n = static_cast<int>(split.examples.size());
  for (const auto& ex : split.examples) out.examples.push_back(MirrorExample(ex));
  for (const auto& [b, e] : split.moves) out.moves.emplace_back(b + n, e + n);
  return out;
}

}  // namespace blocks::learn
