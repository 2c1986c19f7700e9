// The Bisk et al. (2016) blocks-world corpus: loading the published gzip'd JSON Lines and
// deriving one example per instruction.
#pragma once

#include <array>
#include <cstdint>
#include <filesystem>
#include <optional>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "blocks/learn/eigen_abi.h"  // the alignment the libraries were built with, checked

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

// How a split's file was checked against the data folder's SHA256SUMS when it was loaded.
enum class Checked {
  kVerified,   // its SHA-256 matches the folder's SHA256SUMS
  kNoSums,     // the folder has no SHA256SUMS
  kNotListed,  // SHA256SUMS does not list it
  kSkipped,    // not checked (--no-verify)
};
const char* CheckedName(Checked c);  // "verified", "no SHA256SUMS", ...

// A move groups the 9 instructions written for it; the baseline's minibatch is one move.
struct Split {
  std::string name;
  std::filesystem::path file;
  std::vector<Example> examples;
  std::vector<std::pair<int, int>> moves;  // [begin, end) into examples
  std::vector<Task> tasks;                 // in file order
  uint32_t checksum = 0;                   // CRC-32 of the file's (decompressed) text: which data a result is of
  Checked checked = Checked::kNoSums;      // LoadSplit: against SHA256SUMS
};

// The published blank-blocks corpus (Bisk et al. 2016): instructions and moves of each split
// (train 2,493 / 277, dev 360 / 40, test 720 / 80). nullopt for another name.
struct PublishedCounts {
  int instructions = 0, moves = 0;
};
std::optional<PublishedCounts> PublishedSplitCounts(const std::string& split);

// Checking the data against `<dir>/SHA256SUMS` (sha256sum's format; tools/scripts/fetch_data.sh writes the
// published checksums there). kChecksums: a listed file whose SHA-256 differs is an error naming it.
enum class Verify { kChecksums, kSkip };
// The process's default for LoadSplit: kChecksums unless the program was given --no-verify (set
// once, at start).
void SetDefaultVerify(Verify verify);
Verify DefaultVerify();
// The SHA-256 of a file's bytes in lowercase hex; throws naming the file when it cannot be read.
// A regular file only (opened without following a symbolic link; a FIFO, a device, a folder or a
// link is refused naming the file, never read).
std::string Sha256OfFile(const std::filesystem::path& file);
// One line of SHA256SUMS: the file's name (a plain name in the data folder), its lowercase hex digest.
struct Sha256Entry {
  std::string name, digest;
  int line = 0;
};
// `<dir>/SHA256SUMS` (empty when there is none); throws naming SHA256SUMS:LINE for a line that is
// not "HEX  NAME", a name that is not a plain file name inside the folder (a '/', "..", a control
// character), or a name listed twice.
std::vector<Sha256Entry> ReadSha256Sums(const std::filesystem::path& dir);
// The same from the text (`file` names it in errors).
std::vector<Sha256Entry> ParseSha256Sums(const std::string& text, const std::filesystem::path& file);

// Reads `<dir>/<split>set_blank.json.gz` (split = train|dev|test). Throws std::runtime_error naming
// the file and line on malformed input (bad JSON, a key given twice, missing fields, NaN
// coordinates or ones outside the box above, empty or overlong instructions, a move whose states
// do not differ), on a truncated or corrupt gzip stream, and (verify = kChecksums) when the file's
// SHA-256 is not the one SHA256SUMS lists, and on a task given twice (the same `filename`, or the
// very same boards under another name: a copied line), naming both lines. A split whose counts are not the published ones (a
// short or edited file) is loaded with a warning on stderr naming the file and both counts.
Split LoadSplit(const std::filesystem::path& dir, const std::string& split);
Split LoadSplit(const std::filesystem::path& dir, const std::string& split, Verify verify);

// Splits loaded together (train and dev for training; all three for the table, cv, data stats):
// throws std::runtime_error naming FILE:LINE of a task that is also in another of them (the same
// `filename`, or the very same boards under another name), and that other place.
void CheckSplitsShareNoTask(const std::vector<const Split*>& splits);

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

// A split made of whole tasks of other splits (task-level cross-validation): `tasks` names each as
// (index into `parts`, index into that part's tasks), in the order the new split keeps them. Its
// examples, moves and tasks are re-indexed; its checksum is the CRC-32 of the parts' checksums and
// the tasks chosen, so it names the data as the source files' checksums do. Throws
// std::invalid_argument naming an index out of range or a task chosen twice.
struct TaskRef {
  int part = 0;
  int task = 0;
};
Split SplitOfTasks(const std::vector<const Split*>& parts, const std::vector<TaskRef>& tasks, const std::string& name);

// Task-level cross-validation folds of `tasks` tasks (indices into one pooled split, as TaskRefs
// of part 0): task i is held out by fold i mod `folds`; of the other tasks, in order, every 8th is
// dev (4 of 32 with 40 tasks and 5 folds, the standard split's proportion) and the rest train.
// Deterministic: the same arguments deal the same folds anywhere. Throws std::invalid_argument when
// folds < 2 or a fold would have no dev or no training task.
struct Fold {
  std::vector<TaskRef> held_out, dev, train;
};
std::vector<Fold> DealFolds(int tasks, int folds);

// Reads any gzip'd (or plain) JSON Lines file of tasks.
Split LoadSplitFile(const std::filesystem::path& file, const std::string& name);
// The same from the text (`file` names it in errors).
Split ParseSplitText(const std::string& text, const std::filesystem::path& file, const std::string& name);

// The data directory: the explicit flag, then $BLOCKS_DATA, then ./data/, then
// ../shared/data/bisk2016/. Returns the first that holds trainset_blank.json.gz, or throws
// listing every place tried.
std::filesystem::path FindDataDir(const std::optional<std::filesystem::path>& flag);

}  // namespace blocks::learn
