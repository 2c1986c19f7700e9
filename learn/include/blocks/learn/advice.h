// The advice language: board regions, directions, and the sentences that name them.
// Training sentences come from templates; a disjoint set of paraphrase templates is used only for
// testing, so that grounding accuracy measures generalisation, not memorisation.
#pragma once

#include <optional>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "blocks/learn/data.h"
#include "blocks/learn/tensor.h"
#include "blocks/learn/tokenizer.h"

namespace blocks::learn {

enum class SentenceSet { kTrain, kTest };  // templates vs held-out paraphrases

inline constexpr double kBoardHalf = 0.8;  // m, the corpus's blocks lie within x, z in [-0.8, 0.8]

// An axis-aligned rectangle on the board (x-z plane), metres.
struct Region {
  double x_min = -kBoardHalf, x_max = kBoardHalf, z_min = -kBoardHalf, z_max = kBoardHalf;
  bool Contains(const Eigen::Vector3d& p) const {
    return p.x() >= x_min && p.x() <= x_max && p.z() >= z_min && p.z() <= z_max;
  }
};

// A union of rectangles: what a sentence names (a quadrant, a half, two diagonal quadrants).
struct RegionSet {
  std::vector<Region> parts;
  bool Contains(const Eigen::Vector3d& p) const {
    for (const auto& r : parts)
      if (r.Contains(p)) return true;
    return false;
  }
};

// Named regions: the 2 halves along each axis and the 4 quadrants ("top" is +z).
enum class RegionName { kLeft, kRight, kTop, kBottom, kUpperLeft, kUpperRight, kLowerLeft, kLowerRight };
inline constexpr int kNumRegionNames = 8;

Region RegionOf(RegionName name);
const char* RegionPhrase(RegionName name);  // "lower left", "left half", ...
// The quadrant holding a point (x = 0 and z = 0 are the boundaries; ties go right / top).
RegionName QuadrantOf(const Eigen::Vector3d& p);
bool IsQuadrant(RegionName name);
// A quadrant-sized (0.8 m x 0.8 m) region centred at `p`, shifted to stay on the board (for the
// input-specific protocol, M9).
Region PointCentredRegion(const Eigen::Vector3d& p);

// Input-specific regions in words: the square's centre in centimetres, as the advice names it
// ("The target is in the 80 cm square around x 32, z -41."). The centre of PointCentredRegion(p),
// rounded to a multiple of `step_cm`: |x|, |z| <= 40 cm.
struct CentredSquare {
  int x_cm = 0, z_cm = 0;
  static CentredSquare Around(const Eigen::Vector3d& p, int step_cm = 1);
  Region region() const;  // the square the sentence names
};
// `rng` picks the template; nullptr: the set's first.
std::string CentredSentence(const CentredSquare& square, Quantity subject, SentenceSet set, Rng* rng);

enum class Direction { kUp, kDown, kLeft, kRight };
inline constexpr int kNumDirections = 4;
const char* DirectionWord(Direction d);
// True if `moved` lies in direction `d` of `from` (strictly, by more than `margin` m).
bool Follows(Direction d, const Eigen::Vector3d& from, const Eigen::Vector3d& moved, double margin = 0.0);
// The direction that moves `from` towards `gold`: along the axis where they are farther apart
// (x: left / right, z: up / down; ties go to x). What the corrective person says (M6).
Direction DirectionTowards(const Eigen::Vector3d& from, const Eigen::Vector3d& gold);
// The direction a sentence names: its one direction word (up, down, left, right); nullopt for
// none or several.
std::optional<Direction> DirectionOf(const std::string& text);

// "The target is in the lower left." (train) / "The block's region is the lower left." (test).
// `subject` names the coordinate in templates that name one ("block" for the source, "target");
// some held-out paraphrases name neither, or say "the block's region" for either, so the
// coordinate advice is about travels beside its sentence (it is not read back from the text).
std::string RestrictiveSentence(RegionName region, Quantity subject, SentenceSet set, Rng* rng);
// "Move down." (train) / "Shift it down." (test).
std::string CorrectiveSentence(Direction d, SentenceSet set, Rng* rng);

// Corrective advice ("move it down", "further left", "up") rather than restrictive advice ("in the
// lower left", "the left half", "over on the right"): the advice reader's (advice_reader.h)
// reading is a correction.
bool IsCorrectiveAdvice(const std::string& text);

// What typed advice is about, from its words: the source when it names the block or the source
// ("block", "source") and not the target ("target"); otherwise the target. `named` tells whether
// the text named either (a sentence like "In the lower left." names neither, and is taken to be
// about the target).
struct AdviceSubjectReading {
  Quantity about = Quantity::kTarget;
  bool named = false;
};
AdviceSubjectReading ReadAdviceSubject(const std::string& text);

// Why advice is refused rather than misread, or nullopt (the advice reader's refusals): it negates
// ("not in the upper left", "isn't", "except", "outside"), contradicts itself ("the lower upper
// left"), names two regions without "or" ("the upper left and the lower right"; with "or" it is a
// choice, M8), names two directions ("move it left and up"), reads as an instruction ("Stack the
// block on the top right block."), or its only region words are used in another sense ("pick it
// up"). No region word at all is left to the grounding model's check (squares have none).
std::optional<std::string> RefusedAdvice(const std::string& text);

// Every sentence the templates can produce (for vocabularies and tests).
std::vector<std::string> AllRestrictiveSentences(SentenceSet set);
// One sentence of every centred-square template and every number the sentences use, so that a
// vocabulary built from them covers every square.
std::vector<std::string> CentredVocabularySentences(SentenceSet set, int step_cm = 1);
std::vector<std::string> AllCorrectiveSentences(SentenceSet set);

// Between an instruction and its advice in the token stream of a model that reads advice as words (M4).
inline constexpr const char* kAdviceSeparator = "|";

// Sentences whose words M4's vocabulary must hold.
std::vector<std::string> AdviceVocabularySentences();

// The words of a split's instructions seen at least `min_count` times (the others read as <unk>);
// with the advice language's words too, for models that read advice as tokens (M4).
Vocabulary BuildVocabulary(const Split& train, int min_count, bool with_advice_words = false);

}  // namespace blocks::learn
