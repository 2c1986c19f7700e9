// An interactive session on one table: instructions, advice about either coordinate (held until
// the move is executed), retry, and moves executed one after another on the same simulated board.
// The terminal front end (`blocks interactive`) only reads lines, prints and renders.
#pragma once

#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "blocks/agent/advice.h"
#include "blocks/agent/episode.h"
#include "blocks/agent/models.h"
#include "blocks/agent/plan.h"
#include "blocks/sim/simulator.h"

namespace blocks::agent {

// What a typed line is taken to be.
enum class LineKind {
  kEmpty,
  kQuit,
  kGo,
  kRetry,
  kRestrictiveAdvice,  // names a region: advice about the source or the target
  kCorrectiveAdvice,   // names a direction: "move it down"
  kInstruction,        // anything else
  kNotText,            // a NUL byte, control characters or bytes that are not UTF-8: refused, never run
};
const char* LineKindName(LineKind k);

class Session {
 public:
  Session(const ModelSet& models, const learn::World& board, const FollowSettings& follow);

  // Takes the line for what it reads as: a command, advice (only after an instruction, short,
  // and naming a region or a direction, as the advice reader reads it; a line the reader takes
  // for an instruction, "Stack the block on the top right block.", is one), an instruction, or
  // not text.
  LineKind Classify(const std::string& line) const;
  // Why a line is not text (kNotText), or "".
  static std::string NotText(const std::string& line);
  // Instructions none of whose words the models know are refused unless allowed.
  void AllowUnknownWords(bool allow) { allow_unknown_words_ = allow; }
  // The current instruction's words (CountKnownWords).
  const InstructionWords& words() const { return words_; }
  // A short line with a region or direction word: advice, were there an instruction.
  bool ReadsLikeAdvice(const std::string& line) const;

  // A new instruction: drops the advice of the previous one and predicts. `gold`: the move the
  // instruction asks for, when known (a corpus instruction on its board), recorded with the move.
  // Throws std::invalid_argument for an empty instruction or one with no known word (unless allowed).
  void SetInstruction(const std::string& instruction, std::optional<GoldMove> gold = std::nullopt);
  // Reads advice (its subject from its words, learn::ReadAdviceSubject), adds it to that
  // coordinate's advice and replans. Throws std::invalid_argument (nothing changes) when there is
  // no instruction, the models cannot take it, or it is not understood.
  const Advice& Advise(const std::string& text);
  // Adds advice already read for these models (ReadAdvice, ReadTypedAdvice) to its coordinate's
  // advice and replans; the same refusals as Advise, and nothing changes when it throws.
  const Advice& Apply(Advice advice);
  // The person says the target's region is wrong: advice for the next most likely quadrant not
  // tried yet -- the advisor's or else the region classifier's when the models have one, else the network's own
  // (RetrySource::NextQuadrant). nullopt when every quadrant was tried.
  // Throws std::invalid_argument without an instruction or for models that take no advice.
  std::optional<Advice> Retry();
  // Executes the planned move on the board and clears the instruction and its advice.
  MoveRecord Go();
  // The same, with what drawing the move needs: the boards before and after, the plan executed and
  // (kAnimate) the move's animation frames.
  struct Executed {
    MoveRecord record;
    MovePlan plan;
    sim::WorldState before, after;
    std::vector<sim::MoveFrame> frames;
  };
  Executed Execute(Frames frames);

  bool has_instruction() const { return !instruction_.empty(); }
  const std::string& instruction() const { return instruction_; }
  const MovePlan& plan() const { return plan_; }
  const std::optional<GoldMove>& gold() const { return gold_; }
  const CoordinateAdvice& advice(learn::Quantity q) const { return q == learn::Quantity::kSource ? source_advice_ : target_advice_; }
  const sim::Simulator& simulator() const { return *simulator_; }
  int moves() const { return moves_; }
  // The block the current source point would grasp.
  int GraspedBlock() const;

 private:
  void Replan();
  const ModelSet& models_;
  FollowSettings follow_;
  std::unique_ptr<sim::Simulator> simulator_;
  std::string instruction_;
  std::optional<GoldMove> gold_;
  CoordinateAdvice source_advice_, target_advice_;
  std::vector<learn::RegionName> tried_;  // retry: target quadrants rejected or tried
  MovePlan plan_;
  int moves_ = 0;
  bool allow_unknown_words_ = false;
  InstructionWords words_;
};

}  // namespace blocks::agent
