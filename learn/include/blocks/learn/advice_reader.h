// The advice reader: which words of a typed sentence name a region or a direction, and which do
// not ("wind up", "set it down" and "pick up" are verb particles, "right in the corner" an
// intensifier, "on top of" a preposition, "No," an interjection), and what is refused rather than
// guessed (a contradiction such as "the lower upper left", a negation, two regions, two
// directions, an instruction such as "Stack the block on the top right block."). Rules over
// words, no model: the grounding model then grounds what was read (GroundTypedAdvice).
#pragma once

#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "blocks/learn/advice.h"

namespace blocks::learn {

struct GroundingModel;
class GroundedAdvice;

enum class ReadingKind {
  kRegion,      // restrictive advice: `regions` (one, or the choices joined by "or")
  kCorrection,  // corrective advice: `direction`
  kSquare,      // an input-specific square by its centre ("around x 32, z -41"), for a model whose language has them
  kRefused,     // `refusal` says why
};
const char* ReadingKindName(ReadingKind k);  // "region", "correction", "square", "refused"

struct AdviceReading {
  ReadingKind kind = ReadingKind::kRefused;
  std::vector<RegionName> regions;     // kRegion
  std::optional<Direction> direction;  // kCorrection
  AdviceSubjectReading subject;        // what it is about, from its words
  std::vector<std::string> ignored;    // words that took no part in the reading (particles, unknown words, ...)
  std::string refusal;                 // kRefused: why
  bool instruction = false;            // kRefused because it reads as an instruction, not advice
  bool no_content = false;             // kRefused because no region or direction word was found
  // "the lower left", "the upper left or the lower right", "move it left", "a square by its centre",
  // "refused: REASON".
  std::string Summary() const;
  // The same with the ignored words: `the lower left (ignored: wind, up)`.
  std::string Describe() const;
  // The sentence in the grounding language's own words (a training template) that says what was
  // read; empty unless kRegion or kCorrection.
  std::string Restated() const;
  // The named regions as one set (kRegion), for checks.
  RegionSet Regions() const;
};

// Reads a sentence. `squares`: the grounding language also names input-specific squares (a
// sentence with "x" and "z" and no region word is then kSquare, left to the model).
AdviceReading ReadAdviceText(const std::string& text, bool squares = false);

// Whether `text` is one of the grounding language's own sentences (a training template or a
// held-out paraphrase, restrictive or corrective): such text is grounded as it is.
bool IsLanguageSentence(const std::string& text);

// Typed advice read and grounded: the reading, and the grounding model's reading of the text (the
// text itself when it is a sentence of the language, else the reading restated). Refused (with
// `refusal` set, `grounded` null) when the reader refuses it, the models have no grounding model
// of its kind (`missing_model`), the grounding model does not understand it, or (restrictive) the
// grounding model's region disagrees with the reading on more than a fifth of the board.
struct TypedAdvice {
  AdviceReading reading;
  std::shared_ptr<const GroundedAdvice> grounded;
  std::string grounded_text;  // what the grounding model read
  std::string refusal;        // why refused; empty when usable
  bool missing_model = false;
  bool ok() const { return refusal.empty(); }
};
TypedAdvice GroundTypedAdvice(const std::string& text, const GroundingModel* restrictive, const GroundingModel* corrective);

// The share of a 20 x 20 grid of board points (cell centres, at table height) that restrictive
// `grounded` advice puts inside (p > 0.5) exactly where `regions` holds them.
double RegionAgreement(const GroundedAdvice& grounded, const RegionSet& regions);

}  // namespace blocks::learn
