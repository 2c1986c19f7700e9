#include "blocks/agent/session.h"

#include <algorithm>
#include <cctype>
#include <stdexcept>

#include "blocks/agent/convert.h"
#include "blocks/agent/protocol.h"
#include "blocks/learn/tokenizer.h"
#include "text.h"

namespace blocks::agent {

using learn::Quantity;

const char* LineKindName(LineKind k) {
  switch (k) {
    case LineKind::kEmpty: return "empty";
    case LineKind::kQuit: return "quit";
    case LineKind::kGo: return "go";
    case LineKind::kRetry: return "retry";
    case LineKind::kRestrictiveAdvice: return "restrictive advice";
    case LineKind::kCorrectiveAdvice: return "corrective advice";
    case LineKind::kInstruction: return "instruction";
    case LineKind::kNotText: return "not text";
  }
  return "?";
}

Session::Session(const ModelSet& models, const learn::World& board, const FollowSettings& follow)
    : models_(models), follow_(follow) {
  simulator_ = std::make_unique<sim::Simulator>(sim::WorldModel{}, ToSimPositions(board));
  simulator_->Settle();
}

std::string Session::NotText(const std::string& line) {
  // UTF-8 by its lead bytes and continuations; no control characters but tab and CR.
  for (size_t i = 0; i < line.size();) {
    const auto c = static_cast<unsigned char>(line[i]);
    if (c == 0) return "it holds a NUL byte (at byte " + std::to_string(i) + ")";
    if (c < 0x20 && c != '\t' && c != '\r') return "it holds a control character (byte " + std::to_string(c) + " at " + std::to_string(i) + ")";
    if (c == 0x7f) return "it holds a control character (byte 127 at " + std::to_string(i) + ")";
    // (0xC0, 0xC1: overlong encodings; above 0xF4: beyond U+10FFFF.)
    const int extra = c < 0x80 ? 0 : c == 0xc0 || c == 0xc1 || c > 0xf4 ? -1 : (c >> 5) == 0x6 ? 1 : (c >> 4) == 0xe ? 2 : (c >> 3) == 0x1e ? 3 : -1;
    if (extra < 0 || (extra > 0 && i + static_cast<size_t>(extra) >= line.size()))
      return "it is not UTF-8 text (byte " + std::to_string(c) + " at " + std::to_string(i) + ")";
    for (int k = 1; k <= extra; ++k)
      if ((static_cast<unsigned char>(line[i + static_cast<size_t>(k)]) >> 6) != 0x2)
        return "it is not UTF-8 text (byte " + std::to_string(c) + " at " + std::to_string(i) + ")";
    i += 1 + static_cast<size_t>(extra);
  }
  return "";
}

LineKind Session::Classify(const std::string& line) const {
  if (!NotText(line).empty()) return LineKind::kNotText;
  const std::string text = Trim(line);
  const std::string cmd = Lower(text);
  if (text.empty()) return LineKind::kEmpty;
  if (cmd == "quit" || cmd == "exit") return LineKind::kQuit;
  if (cmd == "go") return LineKind::kGo;
  if (cmd == "retry") return LineKind::kRetry;
  // Advice is a short sentence, given after an instruction.
  const auto tokens = learn::TokenizeAdvice(text);
  if (!has_instruction() || tokens.size() > 10) return LineKind::kInstruction;
  const bool squares = models_.restrictive() != nullptr && models_.restrictive()->config.centred_squares;
  const learn::AdviceReading reading = learn::ReadAdviceText(text, squares);
  if (reading.instruction) return LineKind::kInstruction;  // "Stack the block on the top right block."
  if (reading.kind == learn::ReadingKind::kCorrection) return LineKind::kCorrectiveAdvice;
  if (reading.kind != learn::ReadingKind::kRefused) return LineKind::kRestrictiveAdvice;
  // A short line that does not say "move" (or is very short) is meant as advice even when the
  // reader refuses it (Advise says why); without a grounding model, only one with a region word.
  const bool meant_as_advice = cmd.find("move") == std::string::npos || tokens.size() <= 3;
  return meant_as_advice && (models_.restrictive() != nullptr || ReadsLikeAdvice(text)) ? LineKind::kRestrictiveAdvice
                                                                                      : LineKind::kInstruction;
}

bool Session::ReadsLikeAdvice(const std::string& line) const {
  const auto tokens = learn::TokenizeAdvice(line);
  static const std::vector<std::string> kWords = {"left", "right", "top", "bottom", "upper", "lower", "up", "down"};
  return tokens.size() <= 10 && std::any_of(tokens.begin(), tokens.end(), [](const std::string& t) {
           return std::find(kWords.begin(), kWords.end(), t) != kWords.end();
         });
}

void Session::Replan() {
  const learn::World w = WorldFromState(simulator_->State());
  MovePlan p;
  p.source = PlanOne(models_.Coordinate(Quantity::kSource), w, instruction_, source_advice_, follow_);
  p.target = PlanOne(models_.Coordinate(Quantity::kTarget), w, instruction_, target_advice_, follow_);
  plan_ = std::move(p);
}

void Session::SetInstruction(const std::string& instruction, std::optional<GoldMove> gold) {
  const std::string text = Trim(instruction);
  if (text.empty()) throw std::invalid_argument("empty instruction");
  if (const std::string why = NotText(text); !why.empty()) throw std::invalid_argument("the instruction is not text: " + why);
  words_ = CheckInstructionWords(models_, text, allow_unknown_words_);
  instruction_ = text;
  gold_ = std::move(gold);
  source_advice_ = {};
  target_advice_ = {};
  tried_.clear();
  try {
    Replan();
  } catch (...) {
    instruction_.clear();
    gold_.reset();
    throw;
  }
}

const Advice& Session::Advise(const std::string& text) {
  if (!has_instruction()) throw std::invalid_argument("advice needs an instruction first");
  const Quantity about = learn::ReadAdviceSubject(text).about;
  AdviceText t;
  t.text = Trim(text);
  t.kind = KindOfText(t.text);
  t.origin = AdviceOrigin::kTyped;
  return Apply(ReadAdvice(models_.Coordinate(about), std::move(t), about));
}

const Advice& Session::Apply(Advice advice) {
  if (!has_instruction()) throw std::invalid_argument("advice needs an instruction first");
  const AdviceKind kind = advice.kind();
  CoordinateAdvice& held = advice.about == Quantity::kSource ? source_advice_ : target_advice_;
  const CoordinateAdvice before = held;
  held.Add(std::move(advice));
  try {
    Replan();
  } catch (...) {
    held = before;
    throw;
  }
  return kind == AdviceKind::kRestrictive ? *held.restrictive : held.corrections.back();
}

std::optional<Advice> Session::Retry() {
  if (!has_instruction()) throw std::invalid_argument("nothing to retry: type an instruction first");
  if (!models_.TakesAdvice())
    throw std::invalid_argument("these models take no advice (train advice --protocol M5); \"retry\" needs them");
  const learn::World w = WorldFromState(simulator_->State());
  if (tried_.empty()) tried_.push_back(learn::QuadrantOf(plan_.target.point()));  // the person rejected it
  std::optional<learn::RegionName> next;
  const CoordinateModel target = models_.Coordinate(Quantity::kTarget);
  if (target.advisor != nullptr || target.regions != nullptr) {
    // The paper's retry: the region classifier's (or the advisor's) next most likely quadrant.
    for (const auto q : QuadrantRanker::For(target, Protocol::kRetry).Rank(learn::ExampleFor(w, instruction_)))
      if (!next && std::find(tried_.begin(), tried_.end(), q) == tried_.end()) next = q;
  } else {
    next = RetrySource::NextQuadrant(w, plan_.target.unadvised, tried_);
  }
  if (!next) return std::nullopt;
  tried_.push_back(*next);
  Advice a = ReadAdvice(models_.Coordinate(Quantity::kTarget),
                        RetrySource::SentenceFor(*next, Quantity::kTarget, AdviceOrigin::kRetry), Quantity::kTarget);
  target_advice_.Add(a);
  Replan();
  return a;
}

int Session::GraspedBlock() const { return simulator_->ChooseSourceBlock(ToSim(plan_.source.GraspPoint())); }

MoveRecord Session::Go() { return Execute(Frames::kNone).record; }

Session::Executed Session::Execute(Frames frames) {
  if (!has_instruction()) throw std::invalid_argument("nothing to execute: type an instruction first");
  MoveContext c;
  c.name = "interactive move " + std::to_string(moves_);
  c.index = moves_;
  c.instruction = instruction_;
  c.models = models_.dir().string();
  c.gold = gold_;
  Executed e;
  e.before = simulator_->State();
  sim::MoveRecording recording;
  e.record = RunMove(*simulator_, plan_, c, frames == Frames::kAnimate ? &recording : nullptr);
  e.after = simulator_->State();
  e.frames = std::move(recording.frames);
  e.plan = std::move(plan_);
  ++moves_;
  instruction_.clear();
  gold_.reset();
  source_advice_ = {};
  target_advice_ = {};
  tried_.clear();
  plan_ = {};
  return e;
}

}  // namespace blocks::agent
