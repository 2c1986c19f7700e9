#include "blocks/agent/protocol.h"

#include <algorithm>
#include <stdexcept>

#include "blocks/learn/advice_model.h"

namespace blocks::agent {

using learn::Quantity;
using learn::RegionName;

const char* ProtocolName(Protocol p) {
  switch (p) {
    case Protocol::kNone: return "none";
    case Protocol::kRestrictive: return "M5";
    case Protocol::kCorrective: return "M6";
    case Protocol::kRetry: return "M7";
    case Protocol::kTopTwo: return "M8";
    case Protocol::kInputSpecific: return "M9";
  }
  return "?";
}

Protocol ParseProtocol(const std::string& name) {
  if (name == "none") return Protocol::kNone;
  if (name == "M5" || name == "M4") return Protocol::kRestrictive;
  if (name == "M6") return Protocol::kCorrective;
  if (name == "M7") return Protocol::kRetry;
  if (name == "M8") return Protocol::kTopTwo;
  if (name == "M9") return Protocol::kInputSpecific;
  throw std::invalid_argument("protocol '" + name + "' (none, M4, M5, M6, M7, M8 or M9)");
}

const std::vector<std::string>& ProtocolNames() {
  static const std::vector<std::string> names = {"none", "M4", "M5", "M6", "M7", "M8", "M9"};
  return names;
}

bool ProtocolFits(Protocol protocol, learn::AdviceProtocol trained_for) {
  switch (protocol) {
    case Protocol::kNone: return true;
    case Protocol::kCorrective: return trained_for == learn::AdviceProtocol::kM6;
    case Protocol::kRestrictive:
    case Protocol::kRetry:
    case Protocol::kTopTwo:
    case Protocol::kInputSpecific: return trained_for == learn::AdviceProtocol::kM4 || trained_for == learn::AdviceProtocol::kM5;
  }
  return false;
}

Protocol DefaultProtocol(learn::AdviceProtocol trained_for) {
  switch (trained_for) {
    case learn::AdviceProtocol::kNone: return Protocol::kNone;
    case learn::AdviceProtocol::kM4:
    case learn::AdviceProtocol::kM5: return Protocol::kRestrictive;
    case learn::AdviceProtocol::kM6: return Protocol::kCorrective;
  }
  return Protocol::kNone;
}

RestrictivePerson::RestrictivePerson(AdviceMode mode, uint64_t seed) : mode_(mode), rng_(learn::MixSeed({seed, 0xADu})) {}

std::optional<AdviceText> RestrictivePerson::Next(const AdviceQuery& q) {
  if (q.round > 0) return std::nullopt;  // said once
  const Eigen::Vector3d& gold = learn::Gold(q.example, q.about);
  const RegionName quadrant = learn::QuadrantOf(gold);
  if (mode_ == AdviceMode::kWhenWrong && learn::QuadrantOf(q.plan.point()) == quadrant) return std::nullopt;
  AdviceText t;
  t.text = learn::RestrictiveSentence(quadrant, q.about, learn::SentenceSet::kTest, &rng_);
  t.kind = AdviceKind::kRestrictive;
  t.origin = AdviceOrigin::kPerson;
  t.named_region = learn::RegionSet{{learn::RegionOf(quadrant)}};
  return t;
}

CorrectivePerson::CorrectivePerson(AdviceMode mode, uint64_t seed) : mode_(mode), rng_(learn::MixSeed({seed, 0xC0u})) {}

std::optional<AdviceText> CorrectivePerson::Next(const AdviceQuery& q) {
  if (q.round > 0) return std::nullopt;
  const Eigen::Vector3d& gold = learn::Gold(q.example, q.about);
  if (mode_ == AdviceMode::kWhenWrong && learn::QuadrantOf(q.plan.point()) == learn::QuadrantOf(gold)) return std::nullopt;
  AdviceText t;
  t.text = learn::CorrectiveSentence(learn::DirectionTowards(q.plan.point(), gold), learn::SentenceSet::kTest, &rng_);
  t.kind = AdviceKind::kCorrective;
  t.origin = AdviceOrigin::kPerson;
  return t;
}

std::optional<RegionName> RetrySource::NextQuadrant(const learn::World& world, const learn::BaselinePredictor::Breakdown& b,
                                                    const std::vector<RegionName>& tried) {
  for (const auto& [q, mass] : learn::RankQuadrants(world, b))
    if (std::find(tried.begin(), tried.end(), q) == tried.end()) return q;
  return std::nullopt;
}

AdviceText RetrySource::SentenceFor(RegionName q, Quantity about, AdviceOrigin origin) {
  AdviceText t;
  t.text = std::string("The ") + (about == Quantity::kSource ? "block" : "target") + " is in the " + learn::RegionPhrase(q) + ".";
  t.kind = AdviceKind::kRestrictive;
  t.origin = origin;
  t.named_region = learn::RegionSet{{learn::RegionOf(q)}};
  return t;
}

QuadrantRanker QuadrantRanker::For(const CoordinateModel& model, Protocol protocol) {
  if (model.advisor != nullptr) return QuadrantRanker(*model.advisor);
  if (model.regions != nullptr) return QuadrantRanker(*model.regions);
  throw std::invalid_argument(std::string(ProtocolName(protocol)) + " self-generates advice with a region classifier of the " +
                              learn::QuantityName(model.about()) +
                              " (blocks train regions; --regions DIR) or an advisor (a no-person pair; --advisor DIR)");
}

std::vector<std::array<double, learn::kNumQuadrants>> QuadrantRanker::Probabilities(
    const std::vector<const learn::Example*>& examples) const {
  if (classifier_ != nullptr) return learn::QuadrantProbabilities(*classifier_, examples);
  const auto parts = advisor_->PredictBreakdowns(examples);
  std::vector<std::array<double, learn::kNumQuadrants>> p;
  for (size_t i = 0; i < examples.size(); ++i) p.push_back(learn::QuadrantMass(examples[i]->world, parts[i]));
  return p;
}

namespace {

std::vector<RegionName> Ranked(const std::array<double, learn::kNumQuadrants>& probs) {
  std::vector<RegionName> r;
  for (const auto& [q, p] : learn::RankedQuadrants(probs)) r.push_back(q);
  return r;
}

}  // namespace

void QuadrantRanker::Prepare(const std::vector<const learn::Example*>& examples) {
  prepared_.Clear();
  const auto probs = Probabilities(examples);
  for (size_t i = 0; i < examples.size(); ++i) prepared_.Put(*examples[i], Ranked(probs[i]));
}

std::vector<RegionName> QuadrantRanker::Rank(const learn::Example& ex) const {
  if (const auto* prepared = prepared_.Find(ex)) return *prepared;
  return Ranked(Probabilities({&ex})[0]);
}

void RetrySource::Prepare(const std::vector<const learn::Example*>& examples) {
  if (ranker_) ranker_->Prepare(examples);
}

std::vector<RegionName> RetrySource::Ranking(const AdviceQuery& q) const {
  if (ranker_) return ranker_->Rank(q.example);
  std::vector<RegionName> r;
  for (const auto& [name, mass] : learn::RankQuadrants(q.example.world, q.plan.unadvised)) r.push_back(name);
  return r;
}

std::optional<AdviceText> RetrySource::Next(const AdviceQuery& q) {
  if (q.round >= max_tries_) return std::nullopt;
  // The person looks at the prediction the last advice led to: right quadrant, no retry.
  if (q.round > 0 && learn::QuadrantOf(q.plan.point()) == learn::QuadrantOf(learn::Gold(q.example, q.about))) return std::nullopt;
  const std::vector<RegionName> ranking = Ranking(q);
  if (q.round >= static_cast<int>(ranking.size())) return std::nullopt;
  if (q.round > 0) ++retries_;
  return SentenceFor(ranking[static_cast<size_t>(q.round)], q.about, q.round == 0 ? AdviceOrigin::kSelfGenerated : AdviceOrigin::kRetry);
}

AdviceText TopTwoSource::SentenceFor(RegionName best, RegionName second, Quantity about) {
  auto centre = [](RegionName q) {
    const learn::Region r = learn::RegionOf(q);
    return Eigen::Vector2d((r.x_min + r.x_max) / 2, (r.z_min + r.z_max) / 2);
  };
  const Eigen::Vector2d cb = centre(best), cs = centre(second);
  const std::string subject = about == Quantity::kSource ? "block" : "target";
  AdviceText t;
  t.kind = AdviceKind::kRestrictive;
  t.origin = AdviceOrigin::kSelfGenerated;
  if (cb.x() == cs.x() || cb.y() == cs.y()) {  // adjacent: the half they make
    const RegionName half = cb.x() == cs.x() ? (cb.x() < 0 ? RegionName::kLeft : RegionName::kRight)
                                             : (cb.y() < 0 ? RegionName::kBottom : RegionName::kTop);
    t.text = "The " + subject + " is in the " + learn::RegionPhrase(half) + ".";
    t.named_region = learn::RegionSet{{learn::RegionOf(half)}};
  } else {
    t.text = "The " + subject + " is in the " + learn::RegionPhrase(best) + " or the " + learn::RegionPhrase(second) + ".";
    t.named_region = learn::RegionSet{{learn::RegionOf(best), learn::RegionOf(second)}};
  }
  return t;
}

std::optional<AdviceText> TopTwoSource::Next(const AdviceQuery& q) {
  if (q.round > 0) return std::nullopt;
  const std::vector<RegionName> ranking = ranker_.Rank(q.example);
  AdviceText t = SentenceFor(ranking[0], ranking[1], q.about);
  diagonal_ += t.named_region->parts.size() == 2;
  return t;
}

AdviceText InputSpecificSource::SentenceFor(const Eigen::Vector3d& centre, Quantity about, int step_cm) {
  const learn::CentredSquare sq = learn::CentredSquare::Around(centre, step_cm);
  AdviceText t;
  t.text = learn::CentredSentence(sq, about, learn::SentenceSet::kTrain, nullptr);  // the agent's own words
  t.kind = AdviceKind::kRestrictive;
  t.origin = AdviceOrigin::kSelfGenerated;
  t.named_region = learn::RegionSet{{sq.region()}};
  return t;
}

void InputSpecificSource::Prepare(const std::vector<const learn::Example*>& examples) {
  centres_.Clear();
  if (advisor_ == nullptr) return;
  const Eigen::Matrix3Xd p = advisor_->Predict(examples);
  for (size_t i = 0; i < examples.size(); ++i) centres_.Put(*examples[i], p.col(static_cast<Eigen::Index>(i)));
}

std::optional<AdviceText> InputSpecificSource::Next(const AdviceQuery& q) {
  if (q.round > 0) return std::nullopt;
  Eigen::Vector3d centre = q.plan.unadvised.prediction;
  if (advisor_ != nullptr) {
    const Eigen::Vector3d* prepared = centres_.Find(q.example);
    centre = prepared != nullptr ? *prepared : Eigen::Vector3d(advisor_->Predict({&q.example}).col(0));
  }
  return SentenceFor(centre, q.about, step_cm_);
}

std::vector<CoordinatePlan> PlanWithSource(const CoordinateModel& model, const std::vector<const learn::Example*>& examples,
                                           AdviceSource* source, const FollowSettings& follow, int max_rounds) {
  const auto unadvised = PredictUnadvised(model, examples);
  std::vector<CoordinateAdvice> advice(examples.size());
  std::vector<CoordinatePlan> plans = Replan(model, examples, advice, unadvised, follow);
  if (source == nullptr) return plans;
  source->Prepare(examples);
  for (int round = 0; round < max_rounds; ++round) {
    bool any = false;
    for (size_t i = 0; i < examples.size(); ++i) {
      const auto text = source->Next({*examples[i], model.about(), plans[i], round});
      if (!text) continue;
      advice[i].Add(ReadAdvice(model, *text, model.about()));
      any = true;
    }
    if (!any) break;
    plans = Replan(model, examples, advice, unadvised, follow);
  }
  return plans;
}

}  // namespace blocks::agent
