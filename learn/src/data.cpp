#include "blocks/learn/data.h"

#include "blocks/learn/json_strict.h"
#include "blocks/learn/tokenizer.h"

#include <zlib.h>

#include <algorithm>
#include <cctype>
#include <cmath>
#include <initializer_list>
#include <map>
#include <optional>
#include <set>
#include <cstdio>
#include <cstdlib>
#include <nlohmann/json.hpp>
#include <sstream>
#include <stdexcept>

namespace blocks::learn {

bool InTableBox(const Eigen::Vector3d& p, double min_height) {
  return p.allFinite() && std::abs(p.x()) <= kMaxAbsXZ && std::abs(p.z()) <= kMaxAbsXZ && p.y() >= min_height && p.y() <= kMaxHeight;
}

std::string OutsideTableBoxMessage(const Eigen::Vector3d& p, double min_height) {
  std::ostringstream os;
  os << "(" << p.x() << ", " << p.y() << ", " << p.z() << ") m is outside the table's box (|x|, |z| <= " << kMaxAbsXZ << " m, "
     << min_height << " <= y <= " << kMaxHeight << " m)";
  return os.str();
}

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
  if (!InTableBox(p)) Fail(file, line, "state " + std::to_string(state) + " block " + std::to_string(index) + " at " + OutsideTableBoxMessage(p));
  return p;
}

// A task's identity beside its name: its recorded boards, byte for byte (no two tasks of the
// corpus share them; a copied line does).
std::string BoardsKey(const Task& t) {
  std::string key;
  for (const World& w : t.states) {
    key.append(reinterpret_cast<const char*>(&w.num_blocks), sizeof w.num_blocks);
    key.append(reinterpret_cast<const char*>(w.xyz.data()), sizeof(double) * 3 * static_cast<size_t>(w.num_blocks));
  }
  return key;
}

size_t TaskAt(const Split& split, int line) {
  for (size_t k = 0; k < split.tasks.size(); ++k)
    if (split.tasks[k].line == line) return k;
  return 0;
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
  // A task given twice (a line copied, or one task replaced by a copy of another) would count
  // double in training and in every figure: refused, naming both lines.
  std::map<std::string, int> line_of_name, line_of_boards;
  while (pos < text.size()) {
    size_t end = text.find('\n', pos);
    if (end == std::string::npos) end = text.size();
    ++line;
    const std::string_view row(text.data() + pos, end - pos);
    pos = end + 1;
    if (row.find_first_not_of(" \t\r") == std::string_view::npos) continue;
    // Malformed JSON and a key given twice ("states", an instruction's "text") are errors naming
    // the line: with nlohmann's default the last of two keys would win, silently.
    const json task = ParseJsonStrict(row, file.string(), line);
    try {
      ParseTask(task, file, line, &split);
    } catch (const json::exception& e) {  // a field of a type the checks above did not foresee
      Fail(file, line, std::string("unexpected JSON: ") + e.what());
    }
    const Task& added = split.tasks.back();
    if (const auto [it, fresh] = line_of_name.emplace(added.name, line); !fresh)
      Fail(file, line, "task '" + added.name + "' is given twice in the split (first at line " + std::to_string(it->second) +
                           "): each task is one line; remove one, or fetch the corpus again");
    if (const auto [it, fresh] = line_of_boards.emplace(BoardsKey(added), line); !fresh)
      Fail(file, line, "task '" + added.name + "' has the very boards of task '" + split.tasks[TaskAt(split, it->second)].name +
                           "' at line " + std::to_string(it->second) + " (a copy of it): each task is one line; remove one, or "
                           "fetch the corpus again");
  }
  if (split.examples.empty()) throw std::runtime_error(file.string() + ": holds no instructions");
  return split;
}

Split LoadSplit(const fs::path& dir, const std::string& split) { return LoadSplit(dir, split, DefaultVerify()); }

Split LoadSplit(const fs::path& dir, const std::string& split, Verify verify) {
  if (split != "train" && split != "dev" && split != "test")
    throw std::invalid_argument("unknown split '" + split + "' (train, dev or test)");
  const std::string name = split + "set_blank.json.gz";
  const fs::path file = dir / name;
  Checked checked = Checked::kSkipped;
  if (verify == Verify::kChecksums) {
    // A damaged or replaced file is found before anything is computed from it.
    const auto sums = ReadSha256Sums(dir);
    checked = fs::exists(dir / "SHA256SUMS") ? Checked::kNotListed : Checked::kNoSums;
    for (const auto& [listed, expected, sums_line] : sums) {
      if (listed != name) continue;
      if (!fs::exists(file)) break;  // (the loader names the missing file)
      const std::string actual = Sha256OfFile(file);
      if (actual != expected)
        throw std::runtime_error(file.string() + ": its SHA-256 (" + actual + ") is not the one " + (dir / "SHA256SUMS").string() +
                                 " lists (" + expected + "): the file is damaged or not the published one; fetch it again "
                                 "(tools/scripts/fetch_data.sh), or pass --no-verify to use it as it is");
      checked = Checked::kVerified;
    }
  }
  Split s = LoadSplitFile(file, split);
  s.checked = checked;
  if (const auto published = PublishedSplitCounts(split);
      published && (static_cast<int>(s.examples.size()) != published->instructions ||
                    static_cast<int>(s.moves.size()) != published->moves))
    std::fprintf(stderr, "warning: %s: %zu instructions in %zu moves, the published %s split has %d in %d (%s)\n",
                 file.c_str(), s.examples.size(), s.moves.size(), split.c_str(), published->instructions, published->moves,
                 CheckedName(checked));
  return s;
}

void CheckSplitsShareNoTask(const std::vector<const Split*>& splits) {
  struct Place {
    const Split* split;
    const Task* task;
  };
  std::map<std::string, Place> by_name, by_boards;
  for (const Split* s : splits)
    for (const Task& t : s->tasks) {
      for (const bool boards : {false, true}) {
        auto& seen = boards ? by_boards : by_name;
        const auto [it, fresh] = seen.emplace(boards ? BoardsKey(t) : t.name, Place{s, &t});
        if (fresh || it->second.split == s) continue;  // (within a split: ParseSplitText's refusal)
        throw std::runtime_error(s->file.string() + ":" + std::to_string(t.line) + ": task '" + t.name + "' is also in the " +
                                 it->second.split->name + " split (" + it->second.split->file.string() + ":" +
                                 std::to_string(it->second.task->line) + (boards ? ", the very same boards" : ", the same name") +
                                 "): a task belongs to one split, or it is trained on and scored at once; fetch the corpus again");
      }
    }
}

fs::path FindDataDir(const std::optional<fs::path>& flag) {
  std::vector<std::pair<std::string, fs::path>> tried;
  if (flag) {
    // An explicit flag is never silently replaced by another directory.
    if (fs::exists(*flag / "trainset_blank.json.gz")) return *flag;
    throw std::runtime_error("--data " + flag->string() +
                             ": no trainset_blank.json.gz there (run tools/scripts/fetch_data.sh DIR)");
  }
  if (const char* env = std::getenv("BLOCKS_DATA"); env != nullptr && *env != '\0')
    tried.emplace_back("$BLOCKS_DATA", fs::path(env));
  tried.emplace_back("./data", fs::path("data"));
  tried.emplace_back("../shared", fs::path("../shared/data/bisk2016"));
  for (const auto& [label, dir] : tried)
    if (fs::exists(dir / "trainset_blank.json.gz")) return dir;
  std::string msg = "blocks-world data not found; tried";
  for (const auto& [label, dir] : tried) msg += " " + dir.string() + " (" + label + ")";
  msg += ". Pass --data DIR or run tools/scripts/fetch_data.sh data";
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

// `t`'s opposite in `pairs` (either side), or `t` itself.
template <size_t N>
std::string Opposite(const std::string& t, const std::pair<const char*, const char*> (&pairs)[N]) {
  for (const auto& [a, b] : pairs) {
    if (t == a) return b;
    if (t == b) return a;
  }
  return t;
}

bool IsOneOf(const std::string& t, std::initializer_list<const char*> words) {
  for (const char* w : words)
    if (t == w) return true;
  return false;
}

// After "right", these words mean "directly" ("right next to", "right above it").
bool RightMeansDirectly(const std::string& next) {
  return IsOneOf(next, {"next", "above", "below", "beside", "on", "in", "at", "behind", "under",
                        "over", "between", "by", "up", "down", "there", "here", "against", "into",
                        "onto", "atop", "alongside", "beneath", "near", "where", "after", "before",
                        "underneath", "across", "along", "adjacent"});
}

// `ex` reflected across the board's axis `axis` (0: x, 2: z) with the reflected instruction `text`.
Example Reflected(const Example& ex, int axis, std::string text, const char* what) {
  Example r = ex;
  r.world.xyz.row(axis).head(r.world.num_blocks) *= -1.0;
  r.source(axis) = -r.source(axis);
  r.target(axis) = -r.target(axis);
  r.instruction = std::move(text);
  r.task = ex.task + " (" + what + ")";
  return r;
}

}  // namespace

std::string MirrorInstruction(const std::string& instruction) {
  const std::vector<std::string> tokens = Tokenize(instruction);
  std::string out;
  for (size_t i = 0; i < tokens.size(); ++i) {
    const std::string& t = tokens[i];  // (Tokenize splits hyphens off: "lower-left" is three tokens)
    const bool directly = t == "right" && i + 1 < tokens.size() && RightMeansDirectly(tokens[i + 1]);
    if (!out.empty()) out += ' ';
    out += directly ? t : Opposite(t, kMirrorWords);
  }
  return out;
}

Example MirrorExample(const Example& ex) { return Reflected(ex, 0, MirrorInstruction(ex.instruction), "mirrored"); }

namespace {

// The board's vertical words (+z is "up" in the images), each with its opposite.
const std::pair<const char*, const char*> kFlipWords[] = {
    {"top", "bottom"},           {"upper", "lower"},           {"up", "down"},
    {"above", "below"},          {"north", "south"},           {"northern", "southern"},
    {"northernmost", "southernmost"}, {"topmost", "bottommost"}, {"uppermost", "lowermost"},
    {"upward", "downward"},      {"upwards", "downwards"},     {"northward", "southward"},
    {"northeast", "southeast"},  {"northwest", "southwest"},   {"northeastern", "southeastern"},
    {"northwestern", "southwestern"}};

// Words whose vertical sense can be height as well as the board's z ("over", "highest"), whose flip
// is not one word ("in front of" / "behind"), or that go with "up" and "down" meaning lifting and
// placing ("pick it up", "set it down"): an instruction with any of them is not flipped.
bool FlipAmbiguous(const std::string& t) {
  return IsOneOf(t, {"front", "behind", "back", "forward", "forwards", "backward", "backwards", "highest", "lowest",
                     "over", "under", "underneath", "beneath", "pick", "picks", "picking", "picked", "lift", "lifted",
                     "set", "lay", "floor", "ground", "ontop", "upside"});
}

// Words that say the instruction speaks of stacks: its top/bottom/above/below may then be height.
bool StackWord(const std::string& t) {
  return IsOneOf(t, {"stack", "stacks", "stacked", "stacking", "tower", "towers", "pile", "piles", "piled", "tall",
                     "taller", "tallest", "story", "stories", "level", "levels", "layer", "layers", "vertical",
                     "vertically", "height", "high", "higher"});
}

bool HeightSenseWord(const std::string& t) {
  return IsOneOf(t, {"top", "bottom", "above", "below", "up", "down", "topmost", "bottommost", "uppermost",
                     "lowermost"});
}

// Ordinals count rows and columns from one end ("the 2nd block in the 4th column"), which a flip
// would silently change.
bool Ordinal(const std::string& t) {
  if (IsOneOf(t, {"first", "second", "third", "fourth", "fifth", "sixth", "last"})) return true;
  return t.size() >= 3 && std::isdigit(static_cast<unsigned char>(t[0])) &&
         IsOneOf(t.substr(t.size() - 2), {"st", "nd", "rd", "th"});
}

// "top of" names a block's top (height) when a block noun follows before any board noun:
// "to the top of the right most block", against "the top of the board", "the top of the row".
bool TopOfMeansHeight(const std::vector<std::string>& tokens, size_t of) {
  for (size_t j = of + 1; j < tokens.size() && j <= of + 5; ++j) {
    const std::string& t = tokens[j];
    if (IsOneOf(t, {"board", "table", "grid", "screen", "picture", "image", "area", "map", "page", "field", "surface",
                    "frame", "window", "display", "diagram", "workspace", "canvas", "row", "rows", "column",
                    "columns", "cluster", "group", "line", "chain", "square", "those", "these", "two", "three"}))
      return false;
    if (IsOneOf(t, {"block", "blocks", "box", "boxes", "cube", "cubes", "piece", "brick", "one", "it", "them", "tower",
                    "stack", "pile"}))
      return true;
  }
  return false;
}

}  // namespace

std::optional<std::string> FlipInstruction(const std::string& instruction) {
  const std::vector<std::string> tokens = Tokenize(instruction);
  bool stacks = false, rows = false, ordinal = false;
  for (const std::string& t : tokens) {
    stacks = stacks || StackWord(t);
    rows = rows || IsOneOf(t, {"row", "rows", "column", "columns"});
    ordinal = ordinal || Ordinal(t);
  }
  if (rows && ordinal) return std::nullopt;
  std::string out;
  for (size_t i = 0; i < tokens.size(); ++i) {
    const std::string& t = tokens[i];
    if (FlipAmbiguous(t)) return std::nullopt;
    const std::string prev = i > 0 ? tokens[i - 1] : "";
    bool height = false;  // kept as it is: the word means height, which the flip leaves alone
    if (t == "top" || t == "bottom") {
      height = prev == "on" || (prev == "the" && i > 1 && tokens[i - 2] == "on");
      if (!height && i + 1 < tokens.size() && tokens[i + 1] == "of") height = TopOfMeansHeight(tokens, i + 1);
      if (height && t == "bottom") return std::nullopt;  // "on the bottom of": unclear which sense
    }
    if (t == "up" && IsOneOf(prev, {"line", "lined", "lines", "end", "ends"})) height = true;  // not a direction
    if (t == "up" || t == "down") {  // "put it down", "set down": placing, not a direction
      const std::string verb = prev == "it" && i > 1 ? tokens[i - 2] : prev;
      if (IsOneOf(verb, {"put", "place", "set", "sit", "lay", "drop"})) return std::nullopt;
    }
    if (stacks && !height && HeightSenseWord(t)) return std::nullopt;
    if (!out.empty()) out += ' ';
    out += height ? t : Opposite(t, kFlipWords);
  }
  return out;
}

std::optional<Example> FlipExample(const Example& ex) {
  std::optional<std::string> flipped = FlipInstruction(ex.instruction);
  if (!flipped) return std::nullopt;
  return Reflected(ex, 2, std::move(*flipped), "flipped");
}

Split WithFlippedMoves(const Split& split) {
  Split out = split;
  out.name = split.name + "+flipped";
  for (const auto& [b, e] : split.moves) {
    const int begin = static_cast<int>(out.examples.size());
    for (int i = b; i < e; ++i)
      if (std::optional<Example> f = FlipExample(split.examples[i])) out.examples.push_back(std::move(*f));
    const int end = static_cast<int>(out.examples.size());
    if (end > begin) out.moves.emplace_back(begin, end);
  }
  return out;
}

Split SplitOfTasks(const std::vector<const Split*>& parts, const std::vector<TaskRef>& tasks, const std::string& name) {
  Split out;
  out.name = name;
  std::set<std::pair<int, int>> seen;
  uLong crc = crc32(0L, Z_NULL, 0);
  auto mix = [&crc](const void* data, size_t n) { crc = crc32(crc, static_cast<const Bytef*>(data), static_cast<uInt>(n)); };
  for (const TaskRef& ref : tasks) {
    const std::string where = "task (" + std::to_string(ref.part) + ", " + std::to_string(ref.task) + ")";
    if (ref.part < 0 || ref.part >= static_cast<int>(parts.size()) || parts[static_cast<size_t>(ref.part)] == nullptr)
      throw std::invalid_argument(where + ": no such split among the " + std::to_string(parts.size()) + " given");
    const Split& from = *parts[static_cast<size_t>(ref.part)];
    if (ref.task < 0 || ref.task >= static_cast<int>(from.tasks.size()))
      throw std::invalid_argument(where + ": " + from.name + " has " + std::to_string(from.tasks.size()) + " tasks");
    if (!seen.insert({ref.part, ref.task}).second) throw std::invalid_argument(where + " (" + from.name + ") is chosen twice");
    Task task = from.tasks[static_cast<size_t>(ref.task)];
    for (Task::Move& m : task.moves) {
      const int begin = static_cast<int>(out.examples.size());
      for (int i = m.begin; i < m.end; ++i) out.examples.push_back(from.examples[static_cast<size_t>(i)]);
      const int end = static_cast<int>(out.examples.size());
      if (end > begin) out.moves.emplace_back(begin, end);
      m.begin = begin;
      m.end = end;
    }
    mix(&from.checksum, sizeof from.checksum);
    mix(task.name.data(), task.name.size());
    mix(&task.line, sizeof task.line);
    out.tasks.push_back(std::move(task));
  }
  out.checksum = static_cast<uint32_t>(crc);
  return out;
}

std::vector<Fold> DealFolds(int tasks, int folds) {
  constexpr int kDevEvery = 8;
  if (folds < 2) throw std::invalid_argument("folds: " + std::to_string(folds) + " (at least 2)");
  if (tasks < folds) throw std::invalid_argument("folds: " + std::to_string(folds) + " for only " + std::to_string(tasks) + " tasks");
  std::vector<Fold> out(static_cast<size_t>(folds));
  for (int k = 0; k < folds; ++k) {
    Fold& f = out[static_cast<size_t>(k)];
    int rest = 0;  // the other folds' tasks, counted in order
    for (int t = 0; t < tasks; ++t) {
      if (t % folds == k)
        f.held_out.push_back({0, t});
      else
        (++rest % kDevEvery == 0 ? f.dev : f.train).push_back({0, t});
    }
    if (f.dev.empty() || f.train.empty())
      throw std::invalid_argument("folds: " + std::to_string(folds) + " leave too few tasks of " + std::to_string(tasks) +
                                  " to carve a dev set from the others");
  }
  return out;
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
