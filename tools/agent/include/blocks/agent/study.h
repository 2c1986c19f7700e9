// A recorded advice session, the unit of a study of human advice: one board (a corpus
// instruction's), the corpus's instruction for each move or one typed, advice and "retry" read and
// shown before they are used, and the moves executed one after another on the same simulated
// board (agent::Session). Each step returns its event, a JSON object; the caller may add what it
// drew (image names) and commits it, which numbers it and hands it to the session's sink (`blocks
// serve` appends each as one line of SESSIONS/<participant>/<session>.jsonl). This layer never
// renders and never writes files.
#pragma once

#include <functional>
#include <optional>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "blocks/agent/advice.h"
#include "blocks/agent/models.h"
#include "blocks/agent/session.h"
#include "blocks/learn/advice.h"
#include "blocks/learn/data.h"

namespace blocks::agent {

// How a piece of typed advice was read, for the person to see before it is used.
struct AdviceReading {
  std::string text;
  AdviceKind kind = AdviceKind::kRestrictive;
  learn::Quantity about = learn::Quantity::kTarget;
  bool about_named = false;  // the text named the block or the target; otherwise taken to be about the target
  bool understood = false;
  std::string refusal;                     // why it is not used ("" when it is)
  std::vector<std::string> ignored_words;  // words the reader does not know and read past
  std::string notes;                       // the reader's own message, as it gives it
  // Restrictive advice read by a grounding model: the board cells it puts inside (learn::RegionCells,
  // kReadingCells a side over the corpus's board).
  std::vector<learn::Region> cells;
  // Corrective advice: the coordinate's current point and where the advice moves it (m).
  std::optional<Eigen::Vector3d> corrected_from, corrected_to;
};
inline constexpr int kReadingCells = 16;
nlohmann::json ToJson(const AdviceReading& r);

// The one place where advice as the session reads it (ReadAdvice: the advice reader's words, the
// grounding model's region) becomes what a page shows.
AdviceReading ReadingOf(const Advice& advice);

// Typed advice read once: how it was read, for the person, and the advice itself when it is
// accepted, which a session then applies as it is (Session::Apply) without reading the text again.
struct TypedAdviceRead {
  AdviceReading reading;
  std::optional<Advice> advice;  // set when the reading has no refusal
};

// Reads `text` as the models would use it (ReadAdvice's refusals included), changing nothing.
// `plan`: the session's current plan, whose point of the advice's coordinate corrective advice
// moves (shown as corrected_from / corrected_to); null without one.
TypedAdviceRead ReadTypedAdvice(const ModelSet& models, const std::string& text, const MovePlan* plan = nullptr);

// The limits of what a person may type, in bytes of UTF-8 (characters, for English); the server
// answers longer text with 413. Advice over learn::GroundedAdvice::kMaxAdviceChars (200) is taken
// and refused by the reader with its reason.
inline constexpr size_t kMaxInstructionChars = learn::kMaxInstructionChars;
inline constexpr size_t kMaxAdviceTextChars = 500;

class StudySession {
 public:
  using Sink = std::function<void(const nlohmann::json& line)>;
  // The board of instruction `index` of `split` (which outlives the session). `identity` goes into
  // the start event (participant, session, models ...). Throws std::invalid_argument for an index
  // outside the split. The start event is committed here.
  StudySession(const ModelSet& models, const learn::Split& split, int index, const FollowSettings& follow,
               nlohmann::json identity, Sink sink);

  // The corpus's instruction for the move now: the board's task's next recorded move, in the
  // chosen instruction's set, with its gold on the board as it is (TaskMoveOn); nullopt past the
  // task's last move.
  std::optional<learn::Example> CorpusMove() const;
  // The corpus's recorded boards of the move now, before and after it (the after board is the goal
  // as the instruction's writer saw it), and how far the board here has drifted from the recorded
  // before board: the block furthest from its recorded place and by how much (block lengths). After
  // a move that did not go as recorded, the corpus's next instruction describes the recorded board,
  // not this one. nullopt past the task's last move.
  struct RecordedMove {
    learn::World before, after;
    int moved_block = -1;
    int drifted_block = -1;
    double drift_block_lengths = 0;
  };
  std::optional<RecordedMove> Recorded() const;

  // Each returns its event (not yet committed). Instruct: `corpus` uses CorpusMove's instruction
  // and gold (refused past the task's end), else `text` is typed (no gold). Throws
  // std::invalid_argument for an empty or overlong instruction (nothing changes).
  nlohmann::json Instruct(const std::string& text, bool corpus);
  // Advice or "retry" (any case): read, and used when understood; a refusal is an event too, with
  // its reading, and changes nothing. Throws std::invalid_argument without an instruction or for
  // advice over kMaxAdviceTextChars.
  nlohmann::json Advise(const std::string& text);
  // How `text` would be read now, changing nothing: what Advise would use or refuse (the page's
  // preview while the person types).
  AdviceReading Preview(const std::string& text) const;
  // Executes the move (Session::Execute); `executed` receives what drawing it needs.
  nlohmann::json Go(Frames frames, Session::Executed* executed);
  nlohmann::json End(const std::string& reason);

  // Numbers the event (seq), stamps it (UTC time, session identity) and hands it to the sink.
  void Commit(nlohmann::json event);

  const Session& session() const { return session_; }
  // The current prediction as the events show it.
  nlohmann::json PredictionJson() const;
  const learn::Example& board_example() const { return split_->examples[static_cast<size_t>(index_)]; }
  int index() const { return index_; }
  int events() const { return seq_; }
  int task_move() const { return static_cast<int>(task_move_); }

 private:
  const ModelSet& models_;
  const learn::Split* split_;
  int index_;
  const learn::Task* task_ = nullptr;
  size_t task_move_ = 0;     // the task's move the board is at
  int instruction_set_ = 0;  // which of a move's recorded instructions is shown
  Session session_;
  nlohmann::json identity_;
  Sink sink_;
  int seq_ = 0;
};

// What a session's log (its lines, parsed) adds up to, for the sessions page: started, last line,
// ended, the board and models, moves, instructions, advice given / used / refused, retries, and over
// the moves with a gold move the mean model errors and placement error (block lengths), blocks
// fallen. Lines that are not a study event are counted, not read.
nlohmann::json SummarizeStudyLog(const std::vector<nlohmann::json>& lines);

// UTC now, "2026-12-17T22:31:29.123Z".
std::string UtcTimestamp();

}  // namespace blocks::agent
