// Advice sources and the test-time protocols built on them. A source is asked, example by
// example, what advice it gives about one coordinate given what the agent predicts now; it may
// answer again after the agent has used its advice (retry). The planning loop asks until no
// source gives more.
#pragma once

#include <array>
#include <cstdint>
#include <memory>
#include <optional>
#include <string>
#include <unordered_map>
#include <vector>

#include "blocks/agent/advice.h"
#include "blocks/agent/plan.h"
#include "blocks/learn/region_classifier.h"
#include "blocks/learn/tensor.h"

namespace blocks::agent {

// The test-time protocols (the paper's rows). Only those listed here exist.
enum class Protocol {
  kNone,         // no advice (M2)
  kRestrictive,  // M4, M5: a person names the gold quadrant where the prediction is in the wrong one
  kCorrective,   // M6: a person says which way to move the prediction where its quadrant is wrong
  kRetry,        // M7: the region classifier's best quadrant; the person may say "retry" once
  kTopTwo,       // M8: the classifier's two best quadrants as one region; nobody is asked
  kInputSpecific,  // M9: a quadrant-sized square around the network's own prediction; nobody is asked
};
const char* ProtocolName(Protocol p);  // "none", "M5", "M6", "M7", "M8", "M9"
// The names above; "M4" is the M5 person (the model decides how advice enters). Throws
// std::invalid_argument naming the value and the choices.
Protocol ParseProtocol(const std::string& name);
// Every name ParseProtocol takes, for command-line checks: "none", "M4" (as M5), "M5" … "M9".
const std::vector<std::string>& ProtocolNames();

// When the simulated person gives advice: where the unadvised prediction lies in the wrong
// quadrant (the paper's test protocol), or always.
enum class AdviceMode { kWhenWrong, kAlways };

struct AdviceQuery {
  const learn::Example& example;  // board, instruction and, for a simulated person, the gold move
  learn::Quantity about;
  const CoordinatePlan& plan;     // what the agent predicts now (the network alone in the first round)
  int round;                      // 0 first, 1 after the first advice was used, ...
};

class AdviceSource {
 public:
  virtual ~AdviceSource() = default;
  // Called by PlanWithSource with every example it will ask about, before the first round: a
  // self-generating source works out its belief for all of them in one batched pass instead of
  // one pass per query. Optional; Next gives the same advice without it.
  virtual void Prepare(const std::vector<const learn::Example*>& examples) { (void)examples; }
  // The next advice about query.about, or nothing (none needed, or no more).
  virtual std::optional<AdviceText> Next(const AdviceQuery& query) = 0;
};

// What a source prepared for each example, found again by the example: a query about another
// example, or about one whose board or instruction changed at the same address, finds nothing.
template <typename T>
class PreparedByExample {
 public:
  void Clear() { entries_.clear(); }
  void Put(const learn::Example& ex, T value) { entries_[&ex] = Entry{ex.instruction, ex.world, std::move(value)}; }
  const T* Find(const learn::Example& ex) const {
    const auto it = entries_.find(&ex);
    if (it == entries_.end() || it->second.instruction != ex.instruction || it->second.world.num_blocks != ex.world.num_blocks ||
        it->second.world.xyz != ex.world.xyz)
      return nullptr;
    return &it->second.value;
  }

 private:
  struct Entry {
    std::string instruction;
    learn::World world;
    T value;
  };
  std::unordered_map<const learn::Example*, Entry> entries_;
};

// A person who knows the gold move and names its quadrant in a held-out paraphrase
// (learn::SentenceSet::kTest; the sentence's choice drawn from Rng(MixSeed({seed, 0xAD}))), once,
// where the unadvised prediction's quadrant is wrong (or always).
class RestrictivePerson : public AdviceSource {
 public:
  RestrictivePerson(AdviceMode mode, uint64_t seed);
  std::optional<AdviceText> Next(const AdviceQuery& query) override;

 private:
  AdviceMode mode_;
  learn::Rng rng_;
};

// A person who knows the gold move and, where the prediction's quadrant is wrong (or always),
// says which way to move it: learn::DirectionTowards (along the axis where the prediction is
// farther from gold), in a held-out paraphrase ("Shift it down."), once.
class CorrectivePerson : public AdviceSource {
 public:
  CorrectivePerson(AdviceMode mode, uint64_t seed);
  std::optional<AdviceText> Next(const AdviceQuery& query) override;

 private:
  AdviceMode mode_;
  learn::Rng rng_;
};

// M9: the agent advises itself with the quadrant-sized square around the network's own unadvised
// prediction (or its advisor's, a no-person model's), kept on the board (learn::CentredSquare;
// "The target is in the 80 cm square around x 32, z -41."). Needs a grounding model whose
// language has the squares.
class InputSpecificSource : public AdviceSource {
 public:
  // `step_cm`: the grid the grounding model's squares lie on (GroundingConfig::square_step_cm).
  explicit InputSpecificSource(int step_cm = 1, const learn::BaselinePredictor* advisor = nullptr)
      : step_cm_(step_cm), advisor_(advisor) {}
  void Prepare(const std::vector<const learn::Example*>& examples) override;
  std::optional<AdviceText> Next(const AdviceQuery& query) override;
  static AdviceText SentenceFor(const Eigen::Vector3d& centre, learn::Quantity about, int step_cm);

 private:
  int step_cm_;
  const learn::BaselinePredictor* advisor_;
  PreparedByExample<Eigen::Vector3d> centres_;  // the advisor's predictions
};

// The protocol a model pair is evaluated with by default: its person (M4, M5: restrictive; M6:
// corrective), or none.
Protocol DefaultProtocol(learn::AdviceProtocol trained_for);
// Whether models trained for `trained_for` can run `protocol`: restrictive advice (M5, M7, M8)
// needs M4 or M5 models, corrective advice (M6) M6 models.
bool ProtocolFits(Protocol protocol, learn::AdviceProtocol trained_for);

// Who ranks the quadrants for self-generated advice (M7, M8): the paper's region classifier, or an
// advisor, a no-person model (auto) whose belief is its reference-block mass per quadrant
// (learn::QuadrantMass). Non-owning; the model outlives it.
class QuadrantRanker {
 public:
  explicit QuadrantRanker(const learn::RegionClassifierModel& classifier) : classifier_(&classifier) {}
  explicit QuadrantRanker(const learn::BaselinePredictor& advisor) : advisor_(&advisor) {}
  // The coordinate's advisor when it has one, else its region classifier. Throws
  // std::invalid_argument naming `protocol` when it has neither.
  static QuadrantRanker For(const CoordinateModel& model, Protocol protocol);
  // Quadrant probabilities (index learn::QuadrantIndex) per example, batched.
  std::vector<std::array<double, learn::kNumQuadrants>> Probabilities(const std::vector<const learn::Example*>& examples) const;
  // Ranks `examples` in one batched pass and keeps the rankings for Rank (the earlier ones dropped).
  void Prepare(const std::vector<const learn::Example*>& examples);
  // The quadrants of one example, best first: its prepared ranking, else ranked now.
  std::vector<learn::RegionName> Rank(const learn::Example& ex) const;

 private:
  const learn::RegionClassifierModel* classifier_ = nullptr;
  const learn::BaselinePredictor* advisor_ = nullptr;
  PreparedByExample<std::vector<learn::RegionName>> prepared_;
};

// Retry (M7): the agent advises itself with its most likely quadrant; where the person sees the
// resulting prediction in the wrong quadrant and says "retry", the next most likely one, and so
// on, up to `max_tries` quadrants. The ranking is the ranker's when given (the paper's region
// classifier, or an advisor), else the network's own reference-block softmax (learn::RankQuadrants
// of the unadvised breakdown).
class RetrySource : public AdviceSource {
 public:
  explicit RetrySource(int max_tries = 2, std::optional<QuadrantRanker> ranker = std::nullopt)
      : max_tries_(max_tries), ranker_(ranker) {}
  void Prepare(const std::vector<const learn::Example*>& examples) override;
  std::optional<AdviceText> Next(const AdviceQuery& query) override;
  // The most likely quadrant not yet tried (nullopt when all are).
  static std::optional<learn::RegionName> NextQuadrant(const learn::World& world, const learn::BaselinePredictor::Breakdown& b,
                                                       const std::vector<learn::RegionName>& tried);
  // The sentence the agent says to itself about quadrant `q`.
  static AdviceText SentenceFor(learn::RegionName q, learn::Quantity about, AdviceOrigin origin);
  int retries() const { return retries_; }  // how often the person said "retry"

 private:
  std::vector<learn::RegionName> Ranking(const AdviceQuery& q) const;
  int max_tries_;
  std::optional<QuadrantRanker> ranker_;
  int retries_ = 0;
};

// M8: the ranker's two most likely quadrants as one region, said by the agent to itself.
// Two adjacent quadrants are the half they make ("The target is in the left half."); two
// diagonal ones are said as a choice ("The target is in the upper left or the lower right.") and
// grounded as a disjunction (learn::GroundedAdvice: inside either clause).
class TopTwoSource : public AdviceSource {
 public:
  explicit TopTwoSource(QuadrantRanker ranker) : ranker_(ranker) {}
  void Prepare(const std::vector<const learn::Example*>& examples) override { ranker_.Prepare(examples); }
  std::optional<AdviceText> Next(const AdviceQuery& query) override;
  static AdviceText SentenceFor(learn::RegionName best, learn::RegionName second, learn::Quantity about);
  int diagonal() const { return diagonal_; }  // how many were two diagonal quadrants

 private:
  QuadrantRanker ranker_;
  int diagonal_ = 0;
};

// Plans one coordinate of `examples` with `source` (null: none): the network alone, then rounds
// in which the source is asked about every example in order and the examples with new advice
// are replanned (one batched pass per round), until a round gives none (at most `max_rounds`).
std::vector<CoordinatePlan> PlanWithSource(const CoordinateModel& model, const std::vector<const learn::Example*>& examples,
                                           AdviceSource* source, const FollowSettings& follow, int max_rounds = 4);

}  // namespace blocks::agent
