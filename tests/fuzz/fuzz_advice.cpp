// Fuzz target: advice text through the tokenizer, the advice language and a grounding model (a
// small random one: its reading is meaningless, the code path is the real one).
#include <cstddef>
#include <cstdint>
#include <stdexcept>
#include <string>

#include "blocks/learn/advice.h"
#include "blocks/learn/advice_reader.h"
#include "blocks/learn/grounding.h"
#include "blocks/learn/tokenizer.h"

namespace {

const blocks::learn::GroundingModel& Model(blocks::learn::GroundingKind kind) {
  static const auto make = [](blocks::learn::GroundingKind k) {
    blocks::learn::GroundingModel m;
    m.config.kind = k;
    m.config.embed = 8;
    m.config.hidden = 8;
    m.config.fc = 8;
    m.config.centred_squares = k == blocks::learn::GroundingKind::kRestrictive;
    m.config.number_values = m.config.centred_squares;  // numbers as values, as the table's squares model has them
    m.SetVocabulary(blocks::learn::GroundingVocabulary(k, m.config.centred_squares, 1, m.config.number_values));
    blocks::learn::Rng rng(1);
    m.params.Init(m.config, &rng);
    return m;
  };
  static const blocks::learn::GroundingModel restrictive = make(blocks::learn::GroundingKind::kRestrictive);
  static const blocks::learn::GroundingModel corrective = make(blocks::learn::GroundingKind::kCorrective);
  return kind == blocks::learn::GroundingKind::kRestrictive ? restrictive : corrective;
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  namespace learn = blocks::learn;
  const std::string text(reinterpret_cast<const char*>(data), size);
  (void)learn::TokenizeAdvice(text);
  (void)learn::Tokenize(text);
  (void)learn::RefusedAdvice(text);
  (void)learn::ReadAdviceSubject(text);
  (void)learn::DirectionOf(text);
  // The advice reader and typed advice's whole path (a refusal is a reason, never an exception).
  const learn::AdviceReading reading = learn::ReadAdviceText(text, true);
  if (reading.kind == learn::ReadingKind::kRefused && reading.refusal.empty()) __builtin_trap();
  if (reading.kind == learn::ReadingKind::kRegion && reading.regions.empty()) __builtin_trap();
  if (reading.kind == learn::ReadingKind::kCorrection && !reading.direction) __builtin_trap();
  (void)reading.Describe();
  (void)reading.Restated();
  const learn::TypedAdvice typed = learn::GroundTypedAdvice(text, &Model(learn::GroundingKind::kRestrictive),
                                                            &Model(learn::GroundingKind::kCorrective));
  if (typed.ok() != (typed.grounded != nullptr)) __builtin_trap();
  const bool corrective = learn::IsCorrectiveAdvice(text);
  try {
    const learn::GroundedAdvice a(Model(corrective ? learn::GroundingKind::kCorrective : learn::GroundingKind::kRestrictive), text);
    if (a.understood()) {
      const std::vector<Eigen::Vector3d> points = {{0.1, 0.0762, -0.3}, {-0.7, 0.2286, 0.7}};
      if (corrective) {
        (void)a.Corrected(points);
      } else {
        for (double p : a.InsideProbability(points))
          if (!(p >= 0 && p <= 1)) __builtin_trap();
        (void)learn::CheckInsideWithMargin(a, points, 0.1);
      }
    }
  } catch (const std::invalid_argument&) {
  }
  return 0;
}
