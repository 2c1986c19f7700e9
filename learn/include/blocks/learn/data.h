// The Bisk et al. (2016) blocks-world corpus: loading the published gzip'd JSON Lines and
// deriving one example per instruction.
#pragma once

#include <array>
#include <filesystem>
#include <optional>
#include <string>
#include <vector>

#include <Eigen/Core>

namespace blocks::learn {

inline constexpr double kBlockSide = 0.1524;  // m, the cube's edge
inline constexpr int kMaxBlocks = 20;          // world slots (the labelled data has 20 blocks)
// The box a block coordinate must lie in to be loaded: on the 2 m x 2 m table (|x|, |z| <= 1 m)
// and between the table top and a stack of 20 blocks (the corpus has |x|, |z| <= 0.8 m and
// 0.0762 <= y <= 0.6858 m). Anything outside is a broken file, not a board.
inline constexpr double kMaxAbsXZ = 1.0;     // m
inline constexpr double kMinHeight = 0.06;   // m
inline constexpr double kMaxHeight = 3.1;    // m
// Whether a point lies in that box (finite, |x|, |z| <= kMaxAbsXZ, min_height <= y <= kMaxHeight):
// block coordinates and gold points (min_height kMinHeight), and points the grounding models are
// asked about (`blocks ground`, min_height 0, the table top).
bool InTableBox(const Eigen::Vector3d& p, double min_height = kMinHeight);
// "(1e+308, 0, 0) m is outside the table's box (|x|, |z| <= 1 m, 0.06 <= y <= 3.1 m)".
std::string OutsideTableBoxMessage(const Eigen::Vector3d& p, double min_height = kMinHeight);
// Instructions longer than this are refused (the corpus's longest has 510 characters).
inline constexpr size_t kMaxInstructionChars = 2000;

// What a model predicts, and what advice is about: the block to move or where it goes.
enum class Quantity { kSource, kTarget };
inline constexpr Quantity kQuantities[2] = {Quantity::kSource, Quantity::kTarget};
const char* QuantityName(Quantity q);  // "source", "target" (the model-file and record spelling)
// The inverse; throws std::invalid_argument naming the value.
Quantity ParseQuantity(const std::string& name);

// One board state: up to kMaxBlocks block centres in metres. x right, y up, z towards the top
// of the images.
struct World {
  int num_blocks = 0;
  Eigen::Matrix<double, 3, kMaxBlocks> xyz = Eigen::Matrix<double, 3, kMaxBlocks>::Zero();  // (3, 20) m
};

struct Example {
  World world;                     // states[start]
  Eigen::Vector3d source;          // m, moved block's position in states[start]
  Eigen::Vector3d target;          // m, its position in states[finish]
  int moved_block = -1;            // index of the moved block in the state
  std::string instruction;         // raw text
  std::string task;                // the task's `filename`
  int move = 0;                    // index of the move in the task's notes
  int line = 0;                    // 1-based line of the task in the file
};

// The gold coordinate of `q`.
inline const Eigen::Vector3d& Gold(const Example& ex, Quantity q) { return q == Quantity::kSource ? ex.source : ex.target; }

// A corpus task as it was recorded: a sequence of board states joined by moves (the blank corpus:
// 11 states, 10 moves). Block k of one state is block k of the next (the index is the identity).
struct Task {
  std::string name;  // `filename`
  int line = 0;      // 1-based line in the file
  std::vector<World> states;
  struct Move {
    int start = 0, finish = 0;    // indices into states
    int moved_block = -1;         // as Example::moved_block
    int begin = 0, end = 0;       // [begin, end) into Split::examples: its instructions
  };
  std::vector<Move> moves;
};

// A move groups the 9 instructions written for it; the baseline's minibatch is one move.
struct Split {
  std::string name;
  std::filesystem::path file;
  std::vector<Example> examples;
  std::vector<std::pair<int, int>> moves;  // [begin, end) into examples
  std::vector<Task> tasks;                 // in file order
  uint32_t checksum = 0;                   // CRC-32 of the file's (decompressed) text: which data a result is of
};

// Reads `<dir>/<split>set_blank.json.gz` (split = train|dev|test). Throws std::runtime_error naming
// the file and line on malformed input (bad JSON, missing fields, NaN coordinates or ones outside
// the box above, empty or overlong instructions, a move whose states do not differ) and on a
// truncated or corrupt gzip stream.
Split LoadSplit(const std::filesystem::path& dir, const std::string& split);

// Training augmentation: the board mirrored left to right (x -> -x; the board is symmetric) with
// the instruction's left and right words swapped ("left" <-> "right", "northeast" <-> "northwest",
// ...; "right" meaning "directly", as in "right next to", is kept). The text is re-joined from its
// tokens, which Tokenize splits the same way again.
Example MirrorExample(const Example& ex);
std::string MirrorInstruction(const std::string& instruction);
// The split followed by its mirror image: every move twice, the mirrored moves after the originals.
Split WithMirroredMoves(const Split& split);

// Training augmentation: the board flipped top to bottom (z -> -z) with the instruction's vertical
// words swapped ("top" <-> "bottom", "upper" <-> "lower", "north" <-> "south", "northeast" <->
// "southeast", ...). Height keeps its words ("on top of", "the top of the block"). An instruction
// whose words could mean either (an instruction about stacks that says "top" or "above"; "front",
// "behind", "over"; ordinals with rows or columns, which count from one end) is not flipped:
// nullopt. The text is re-joined from its tokens.
std::optional<std::string> FlipInstruction(const std::string& instruction);
std::optional<Example> FlipExample(const Example& ex);
// The split followed by the flipped images of its moves; a move keeps the instructions that flip
// and is left out when none does.
Split WithFlippedMoves(const Split& split);

// Reads any gzip'd (or plain) JSON Lines file of tasks.
Split LoadSplitFile(const std::filesystem::path& file, const std::string& name);
// The same from the text (`file` names it in errors).
Split ParseSplitText(const std::string& text, const std::filesystem::path& file, const std::string& name);

// The data directory: the explicit flag, then $BLOCKS_DATA, then ./data/, then
// ../shared/data/bisk2016/. Returns the first that holds trainset_blank.json.gz, or throws
// listing every place tried.
std::filesystem::path FindDataDir(const std::optional<std::filesystem::path>& flag);

}  // namespace blocks::learn
