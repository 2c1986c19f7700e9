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
  }
  return "?";
}

Protocol ParseProtocol(const std::string& name) {
  if (name == "none") return Protocol::kNone;
  if (name == "M5" || name == "M4") return Protocol::kRestrictive;
  throw std::invalid_argument("protocol '" + name + "' (none, M4 or M5)");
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
  t.named_region = learn::RegionOf(quadrant);
  return t;
}

CorrectivePerson::CorrectivePerson(uint64_t seed) : rng_(learn::MixSeed({seed, 0xC0u})) {}

learn::Direction CorrectivePerson::DirectionTowards(const Eigen::Vector3d& from, const Eigen::Vector3d& gold) {
  const double dx = gold.x() - from.x(), dz = gold.z() - from.z();
  if (std::abs(dx) >= std::abs(dz)) return dx >= 0 ? learn::Direction::kRight : learn::Direction::kLeft;
  return dz >= 0 ? learn::Direction::kUp : learn::Direction::kDown;
}

std::optional<AdviceText> CorrectivePerson::Next(const AdviceQuery& q) {
  if (q.round > 0) return std::nullopt;
  const Eigen::Vector3d& gold = learn::Gold(q.example, q.about);
  if (learn::QuadrantOf(q.plan.point()) == learn::QuadrantOf(gold)) return std::nullopt;
  AdviceText t;
  t.text = learn::CorrectiveSentence(DirectionTowards(q.plan.point(), gold), learn::SentenceSet::kTest, &rng_);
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
  t.named_region = learn::RegionOf(q);
  return t;
}

std::optional<AdviceText> RetrySource::Next(const AdviceQuery& q) {
  if (q.round >= max_tries_) return std::nullopt;
  std::vector<RegionName> tried;
  if (q.round > 0) {
    // The person looks at the prediction the last advice led to: right quadrant, no retry.
    if (learn::QuadrantOf(q.plan.point()) == learn::QuadrantOf(learn::Gold(q.example, q.about))) return std::nullopt;
    for (const auto& [name, mass] : learn::RankQuadrants(q.example.world, q.plan.unadvised)) {
      if (static_cast<int>(tried.size()) == q.round) break;
      tried.push_back(name);
    }
  }
  const auto next = NextQuadrant(q.example.world, q.plan.unadvised, tried);
  if (!next) return std::nullopt;
  return SentenceFor(*next, q.about, q.round == 0 ? AdviceOrigin::kSelfGenerated : AdviceOrigin::kRetry);
}

std::vector<CoordinatePlan> PlanWithSource(const CoordinateModel& model, const std::vector<const learn::Example*>& examples,
                                           AdviceSource* source, const FollowSettings& follow, int max_rounds) {
  const auto unadvised = PredictUnadvised(model, examples);
  std::vector<CoordinateAdvice> advice(examples.size());
  std::vector<CoordinatePlan> plans = Replan(model, examples, advice, unadvised, follow);
  if (source == nullptr) return plans;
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
