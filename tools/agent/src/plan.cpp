#include "blocks/agent/plan.h"

#include <stdexcept>

namespace blocks::agent {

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

std::vector<BaselinePredictor::Breakdown> PredictUnadvised(const CoordinateModel& model,
                                                          const std::vector<const learn::Example*>& examples) {
  return model.predictor->PredictBreakdowns(examples);
}

namespace {

// The network's breakdowns with each example's restrictive advice (none where absent): one
// batched pass over all the examples, as training and evaluation always ran it.
std::vector<BaselinePredictor::Breakdown> PredictAdvised(const CoordinateModel& model,
                                                        const std::vector<const learn::Example*>& examples,
                                                        const std::vector<CoordinateAdvice>& advice) {
  const learn::AdviceSetup& setup = *model.setup;
  const learn::Vocabulary& vocabulary = model.predictor->model().vocabulary;
  return model.predictor->PredictBreakdowns(examples, [&](learn::BaselineBatch<float>* batch, size_t first) {
    const auto n = static_cast<size_t>(batch->size());
    if (setup.protocol() == learn::AdviceProtocol::kM4) {
      std::vector<std::string> texts(n);
      for (size_t k = 0; k < n; ++k)
        if (advice[first + k].restrictive) texts[k] = advice[first + k].restrictive->text();
      setup.AddSentences(vocabulary, texts, batch);
    } else {
      std::vector<const learn::GroundedAdvice*> grounded(n, nullptr);
      for (size_t k = 0; k < n; ++k)
        if (advice[first + k].restrictive) grounded[k] = advice[first + k].restrictive->grounded.get();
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
  if (!follow.enabled || a.grounded == nullptr) return s;
  const learn::FollowOptions& o = follow.options;
  Eigen::Vector3d from = s.network;
  if (o.from_board_centre) from = Eigen::Vector3d(0, from.y(), 0);
  const learn::FollowResult f = o.style == learn::FollowStyle::kCondition
                                    ? learn::FollowByConditioning(*a.grounded, world, advised, o.margin)
                                    : learn::FollowRestrictiveAdvice(*a.grounded, from, o.margin);
  if (!f.understood) throw std::invalid_argument("advice \"" + a.text() + "\" cannot be followed: " + f.reason);
  s.point = f.point;
  s.moved = f.moved;
  s.followed = true;
  return s;
}

AdvisedStep CorrectiveStep(const Advice& a, const Eigen::Vector3d& before) {
  AdvisedStep s;
  s.advice = a;
  s.network = before;  // no network here takes corrective advice: the grounding model moves the point
  BLOCKS_CHECK(a.grounded != nullptr && a.grounded->kind() == learn::GroundingKind::kCorrective,
               "corrective advice without its corrective reading");
  s.point = a.grounded->Corrected({before})[0];
  s.followed = true;
  s.moved = s.point != before;
  return s;
}

}  // namespace

std::vector<CoordinatePlan> Replan(const CoordinateModel& model, const std::vector<const learn::Example*>& examples,
                                   const std::vector<CoordinateAdvice>& advice,
                                   const std::vector<BaselinePredictor::Breakdown>& unadvised,
                                   const FollowSettings& follow) {
  BLOCKS_CHECK(advice.size() == examples.size() && unadvised.size() == examples.size(), "one advice and prediction per example");
  bool any_restrictive = false;
  for (const auto& a : advice) any_restrictive |= a.restrictive.has_value();
  if (any_restrictive && follow.enabled && follow.options.from_board_centre &&
      follow.options.style == learn::FollowStyle::kCondition)
    throw std::invalid_argument("following from the board centre ablates projection; conditioning reads no advised point");
  std::vector<BaselinePredictor::Breakdown> advised;
  if (any_restrictive) {
    if (model.setup == nullptr) throw std::invalid_argument("these models take no restrictive advice");
    advised = PredictAdvised(model, examples, advice);
  }
  std::vector<CoordinatePlan> plans(examples.size());
  for (size_t i = 0; i < examples.size(); ++i) {
    CoordinatePlan& p = plans[i];
    p.about = model.about();
    p.unadvised = unadvised[i];
    if (advice[i].restrictive) p.steps.push_back(RestrictiveStep(*advice[i].restrictive, examples[i]->world, advised[i], follow));
    for (const Advice& c : advice[i].corrections) p.steps.push_back(CorrectiveStep(c, p.point()));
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
