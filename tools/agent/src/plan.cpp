#include "blocks/agent/plan.h"

#include <stdexcept>

namespace blocks::agent {

std::string DescribeAdviceStep(const AdvisedStep& s) {
  const Advice& a = s.advice;
  std::string line = "advice \"" + a.text() + "\": ";
  if (a.reading) line += "read as " + a.reading->Describe() + "; ";
  line += std::string(AdviceKindName(a.kind())) + " advice about the " + learn::QuantityName(a.about);
  if (!a.grounded_text.empty() && a.grounded_text != a.text()) line += ", grounded as \"" + a.grounded_text + "\"";
  if (s.moved) line += a.kind() == AdviceKind::kRestrictive ? "; the network's prediction was moved to follow it" : "; the prediction was moved as it says";
  return line;
}

using learn::BaselinePredictor;

const AdvisedStep* CoordinatePlan::restrictive() const {
  for (const auto& s : steps)
    if (s.advice.kind() == AdviceKind::kRestrictive) return &s;
  return nullptr;
}

bool InsideOnTable(const learn::Region& r, const Eigen::Vector3d& p) {
  auto below = [](double bound, double v) { return bound <= -learn::kBoardHalf || v >= bound; };
  auto above = [](double bound, double v) { return bound >= learn::kBoardHalf || v <= bound; };
  return below(r.x_min, p.x()) && above(r.x_max, p.x()) && below(r.z_min, p.z()) && above(r.z_max, p.z());
}

bool InsideOnTable(const learn::RegionSet& region, const Eigen::Vector3d& p) {
  for (const auto& r : region.parts)
    if (InsideOnTable(r, p)) return true;
  return false;
}

std::vector<BaselinePredictor::Breakdown> PredictUnadvised(const CoordinateModel& model,
                                                          const std::vector<const learn::Example*>& examples) {
  return model.predictor->PredictBreakdowns(examples);
}

namespace {

// The advice the network itself reads, if any: restrictive advice for M4 and M5, the first
// correction for M6 (it was trained with a direction relative to its unadvised prediction).
const Advice* NetworkAdvice(const CoordinateModel& model, const CoordinateAdvice& a) {
  if (model.setup == nullptr) return nullptr;
  if (model.setup->protocol() == learn::AdviceProtocol::kM6) return a.corrections.empty() ? nullptr : &a.corrections[0];
  // A disjunction ("the upper left or the lower right") is followed, not read: no network was
  // trained on one.
  if (!a.restrictive || (a.restrictive->grounded != nullptr && a.restrictive->grounded->disjunction())) return nullptr;
  return &*a.restrictive;
}

// The network's breakdowns with each example's advice (none where absent): one batched pass over
// all the examples, as training and evaluation always ran it.
std::vector<BaselinePredictor::Breakdown> PredictAdvised(const CoordinateModel& model,
                                                        const std::vector<const learn::Example*>& examples,
                                                        const std::vector<CoordinateAdvice>& advice) {
  const learn::AdviceSetup& setup = *model.setup;
  const learn::Vocabulary& vocabulary = model.predictor->model().vocabulary;
  return model.predictor->PredictBreakdowns(examples, [&](learn::BaselineBatch<float>* batch, size_t first) {
    const auto n = static_cast<size_t>(batch->size());
    if (!setup.TakesFeatures()) {
      std::vector<std::string> texts(n);
      for (size_t k = 0; k < n; ++k)
        if (const Advice* a = NetworkAdvice(model, advice[first + k])) texts[k] = a->text();
      setup.AddSentences(vocabulary, texts, batch);
    } else {
      std::vector<const learn::GroundedAdvice*> grounded(n, nullptr);
      for (size_t k = 0; k < n; ++k)
        if (const Advice* a = NetworkAdvice(model, advice[first + k])) grounded[k] = a->grounded.get();
      setup.AddAdvice(grounded, batch);
    }
  });
}

AdvisedStep RestrictiveStep(const Advice& a, const learn::World& world, const BaselinePredictor::Breakdown& advised,
                            const FollowSettings& follow) {
  AdvisedStep s;
  s.advice = a;
  s.network = advised.prediction;
  s.point = s.network;
  if (!follow.enabled || a.grounded == nullptr || !a.grounded->understood()) return s;
  const learn::FollowOptions& o = follow.options;
  Eigen::Vector3d from = s.network;
  if (o.from_board_centre) from = Eigen::Vector3d(0, from.y(), 0);
  const learn::FollowResult f = o.style == learn::FollowStyle::kCondition
                                    ? learn::FollowByConditioning(*a.grounded, world, advised, o.margin)
                                    : learn::FollowRestrictiveAdvice(*a.grounded, from, o.margin);
  if (!f.understood) {
    if (a.given.origin == AdviceOrigin::kTyped)
      throw std::invalid_argument("advice \"" + a.text() + "\" cannot be followed: " + f.reason);
    s.unfollowable = true;
    return s;
  }
  s.point = f.point;
  s.moved = f.moved;
  s.followed = true;
  return s;
}

// Corrective advice from `before`. A network that read it (M6) gives `network`; the agent keeps
// it if it moved the way the advice says and otherwise (like a network that cannot read it) takes
// the corrective grounding model's corrected point; without following, the network's own point
// stands.
AdvisedStep CorrectiveStep(const Advice& a, const Eigen::Vector3d& before, const Eigen::Vector3d* network,
                           const FollowSettings& follow) {
  AdvisedStep s;
  s.advice = a;
  s.network = network != nullptr ? *network : before;
  s.point = s.network;
  BLOCKS_CHECK(a.grounded != nullptr && a.grounded->kind() == learn::GroundingKind::kCorrective,
               "corrective advice without its corrective reading");
  if (network != nullptr && !follow.enabled) return s;
  if (!a.grounded->understood()) return s;  // generated advice a weak grounding model cannot read
  // Typed advice's direction is the reader's ("bring it up"); a generated sentence names one.
  const auto d = a.reading ? a.reading->direction : learn::DirectionOf(a.text());
  if (network != nullptr && d && learn::Follows(*d, before, *network)) {
    s.followed = true;
    return s;
  }
  s.point = a.grounded->Corrected({before})[0];
  s.followed = true;
  s.moved = true;
  return s;
}

}  // namespace

std::vector<CoordinatePlan> Replan(const CoordinateModel& model, const std::vector<const learn::Example*>& examples,
                                   const std::vector<CoordinateAdvice>& advice,
                                   const std::vector<BaselinePredictor::Breakdown>& unadvised,
                                   const FollowSettings& follow) {
  BLOCKS_CHECK(advice.size() == examples.size() && unadvised.size() == examples.size(), "one advice and prediction per example");
  bool any_restrictive = false, any_network = false;
  for (const auto& a : advice) {
    any_restrictive |= a.restrictive.has_value();
    any_network |= NetworkAdvice(model, a) != nullptr;
  }
  if (any_restrictive && follow.enabled && follow.options.from_board_centre &&
      follow.options.style == learn::FollowStyle::kCondition)
    throw std::invalid_argument("following from the board centre ablates projection; conditioning reads no advised point");
  if (any_restrictive && (model.setup == nullptr || model.setup->protocol() == learn::AdviceProtocol::kM6))
    throw std::invalid_argument("these models take no restrictive advice");
  std::vector<BaselinePredictor::Breakdown> advised;
  if (any_network) advised = PredictAdvised(model, examples, advice);
  std::vector<CoordinatePlan> plans(examples.size());
  for (size_t i = 0; i < examples.size(); ++i) {
    CoordinatePlan& p = plans[i];
    p.about = model.about();
    p.unadvised = unadvised[i];
    const Advice* read = NetworkAdvice(model, advice[i]);
    if (advice[i].restrictive)
      p.steps.push_back(RestrictiveStep(*advice[i].restrictive, examples[i]->world, read != nullptr ? advised[i] : unadvised[i], follow));
    for (const Advice& c : advice[i].corrections) {
      const Eigen::Vector3d before = p.point();
      p.steps.push_back(CorrectiveStep(c, before, read == &c ? &advised[i].prediction : nullptr, follow));
    }
  }
  return plans;
}

CoordinatePlan PlanOne(const CoordinateModel& model, const learn::World& world, const std::string& instruction,
                       const CoordinateAdvice& advice, const FollowSettings& follow) {
  const learn::Example ex = learn::ExampleFor(world, instruction);
  const std::vector<const learn::Example*> exs = {&ex};
  return Replan(model, exs, {advice}, PredictUnadvised(model, exs), follow)[0];
}

}  // namespace blocks::agent
