#include "blocks/agent/evaluate.h"

#include "blocks/learn/metric.h"

namespace blocks::agent {

FollowSettings FollowFor(Protocol protocol, const ModelSet& models, bool no_follow) {
  FollowSettings f;
  f.enabled = protocol != Protocol::kNone && !no_follow &&
              (protocol == Protocol::kCorrective ? models.corrective() : models.restrictive()) != nullptr;
  return f;
}

std::unique_ptr<AdviceSource> MakeAdviceSource(Protocol protocol, AdviceMode mode, uint64_t seed,
                                               const CoordinateModel& model) {
  switch (protocol) {
    case Protocol::kNone: return nullptr;
    case Protocol::kRestrictive: return std::make_unique<RestrictivePerson>(mode, seed);
    case Protocol::kCorrective: return std::make_unique<CorrectivePerson>(mode, seed);
    case Protocol::kRetry: return std::make_unique<RetrySource>(2, QuadrantRanker::For(model, protocol));
    case Protocol::kTopTwo: return std::make_unique<TopTwoSource>(QuadrantRanker::For(model, protocol));
    case Protocol::kInputSpecific:
      if (model.restrictive == nullptr || !model.restrictive->config.centred_squares)
        throw std::invalid_argument("M9 advises with input-specific squares: the models' grounding model must read them "
                                    "(train grounding --centred-squares)");
      return std::make_unique<InputSpecificSource>(model.restrictive->config.square_step_cm, model.advisor);
  }
  return nullptr;
}

CoordinateEval EvaluateCoordinate(const CoordinateModel& model, const learn::Split& split, AdviceSource* source,
                                  const FollowSettings& follow) {
  std::vector<const learn::Example*> exs;
  for (const auto& ex : split.examples) exs.push_back(&ex);
  return ScoreCoordinate(model.about(), split, PlanWithSource(model, exs, source, follow));
}

CoordinateEval ScoreCoordinate(learn::Quantity q, const learn::Split& split, std::vector<CoordinatePlan> plans) {
  BLOCKS_CHECK(plans.size() == split.examples.size(), "a plan per example of the split");
  CoordinateEval r;
  r.plans = std::move(plans);
  std::vector<double>& final_e = r.errors;
  std::vector<double>& network_e = r.network_errors;
  std::vector<double>& without_e = r.without_errors;
  for (size_t i = 0; i < r.plans.size(); ++i) {
    const CoordinatePlan& p = r.plans[i];
    const Eigen::Vector3d& gold = learn::Gold(split.examples[i], q);
    final_e.push_back(learn::BlockDistance(p.point(), gold));
    network_e.push_back(learn::BlockDistance(p.network(), gold));
    without_e.push_back(learn::BlockDistance(p.unadvised.prediction, gold));
    if (!p.advised()) continue;
    ++r.advised;
    for (const auto& s : p.steps) {
      r.followed_moved += s.moved && s.advice.kind() == AdviceKind::kRestrictive;
      r.unfollowable += s.unfollowable;
    }
    if (const AdvisedStep* s = p.restrictive(); s != nullptr && s->advice.given.named_region) {
      ++r.with_region;
      r.inside += s->advice.given.named_region->Contains(p.point());
      r.inside_network += s->advice.given.named_region->Contains(p.network());
    }
  }
  r.error = learn::Summarize(final_e);
  r.network = learn::Summarize(network_e);
  r.without = learn::Summarize(without_e);
  return r;
}

uint64_t PersonSeed(uint64_t run_seed, learn::Quantity q) {
  BLOCKS_CHECK(run_seed >= 1, "run seeds start at 1");
  return 2 * run_seed - (q == learn::Quantity::kSource ? 1 : 0);
}

uint64_t TaskMoveSeed(size_t move, int instruction_set) {
  BLOCKS_CHECK(instruction_set >= 0 && instruction_set < 16, "an instruction set of 0..15");
  return 1 + 16 * static_cast<uint64_t>(move) + static_cast<uint64_t>(instruction_set);
}

PairPlans PlanPair(const ModelSet& models, const std::vector<const learn::Example*>& examples, const PairRun& run) {
  if (!ProtocolFits(run.protocol, models.advice()))
    throw std::invalid_argument(models.dir().string() + ": protocol " + ProtocolName(run.protocol) +
                                " needs models trained for it (these: " + learn::AdviceProtocolName(models.advice()) + ")");
  PairPlans out;
  for (const auto q : learn::kQuantities) {
    const CoordinateModel m = models.Coordinate(q);
    const auto source = MakeAdviceSource(run.protocol, run.mode, PersonSeed(run.seed, q), m);
    out.of(q) = PlanWithSource(m, examples, source.get(), run.follow);
    if (const auto* retry = dynamic_cast<const RetrySource*>(source.get())) out.retried += retry->retries();
  }
  return out;
}

PairEval EvaluatePair(const ModelSet& models, const learn::Split& split, const PairRun& run) {
  std::vector<const learn::Example*> exs;
  for (const auto& ex : split.examples) exs.push_back(&ex);
  PairPlans plans = PlanPair(models, exs, run);
  PairEval r;
  r.retried = plans.retried;
  r.source = ScoreCoordinate(learn::Quantity::kSource, split, std::move(plans.source));
  r.target = ScoreCoordinate(learn::Quantity::kTarget, split, std::move(plans.target));
  for (size_t i = 0; i < split.examples.size(); ++i) r.advised += r.source.plans[i].advised() || r.target.plans[i].advised();
  return r;
}

std::function<learn::ErrorSummary(const learn::BaselineModel&, const learn::Split&)> DevSelection(
    const learn::AdviceSetup& setup, Protocol protocol, uint64_t seed, bool follow, double margin) {
  if (!ProtocolFits(protocol, setup.protocol()))
    throw std::invalid_argument(std::string("dev selection by protocol ") + ProtocolName(protocol) + " for " +
                                learn::AdviceProtocolName(setup.protocol()) + " models");
  return [&setup, protocol, seed, follow, margin](const learn::BaselineModel& model, const learn::Split& dev) {
    const learn::BaselinePredictor predictor(model);
    CoordinateModel m;
    m.predictor = &predictor;
    m.setup = &setup;
    m.restrictive = setup.protocol() == learn::AdviceProtocol::kM5 ? setup.grounding() : nullptr;
    FollowSettings f;
    f.enabled = follow;
    f.options.margin = margin;
    if (setup.protocol() == learn::AdviceProtocol::kM6) m.corrective = setup.grounding();
    const auto person = MakeAdviceSource(protocol, AdviceMode::kWhenWrong, seed, m);
    return EvaluateCoordinate(m, dev, person.get(), f).error;
  };
}

}  // namespace blocks::agent
