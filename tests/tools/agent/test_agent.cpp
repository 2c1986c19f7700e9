// The agent layer without the program: records and their JSON, advised moves on a hand-made
// scene, each advice source, the interactive session, and the two routing defects it fixed.
#include <gtest/gtest.h>

#include <unistd.h>

#include <algorithm>
#include <filesystem>
#include <set>

#include "data_dir.h"
#include "fixture_dir.h"
#include "tools/tiny_m5.h"
#include "blocks/agent/convert.h"
#include "blocks/agent/episode.h"
#include "blocks/agent/evaluate.h"
#include "blocks/agent/protocol.h"
#include "blocks/agent/session.h"
#include "blocks/agent/study.h"
#include "blocks/agent/task.h"
#include "blocks/learn/model_dir.h"
#include "blocks/learn/model_io.h"
#include "blocks/learn/region_classifier.h"
#include "blocks/learn/train.h"
#include "blocks/sim/simulator.h"

namespace blocks::agent {
namespace test_agent {

namespace fs = std::filesystem;
using learn::Quantity;
using learn::RegionName;

const fs::path& TinyM5Dir() {
  static const fs::path dir = testing::CachedFixture("tiny_m5", testing::BuildTinyM5);
  return dir;
}

const ModelSet& TinyM5() {
  // Models trained in memory and saved without a training log or checkpoints: not a training run's
  // folder, so it is loaded as one whose training cannot be told finished.
  static const ModelSet m = ModelSet::Load(TinyM5Dir(), [] {
    LoadOptions o;
    o.allow_unfinished = true;
    return o;
  }());
  return m;
}

// Four blocks on the table, one per quadrant, none near the centre lines.
learn::World HandMadeBoard() {
  learn::World w;
  w.num_blocks = 4;
  w.xyz.leftCols(4) << 0.5, -0.5, 0.45, -0.3,  //
      0.0762, 0.0762, 0.0762, 0.0762,          //
      0.5, 0.45, -0.4, -0.6;
  return w;
}

EpisodeRequest HandMadeRequest(const std::string& advice, std::optional<Quantity> about) {
  EpisodeRequest r;
  r.world = HandMadeBoard();
  r.context.name = "hand-made";
  r.context.instruction = "Move the block in the upper right to the lower left.";
  r.context.gold = GoldMove{r.world.xyz.col(0), Eigen::Vector3d(-0.55, 0.0762, -0.2), 0};
  if (!advice.empty()) {
    GivenAdvice g;
    g.text.text = advice;
    g.text.kind = KindOfText(advice);
    g.about = about;
    r.advice.push_back(g);
  }
  return r;
}

TEST(Agent, AnAdvisedMoveOnAHandMadeSceneEndsInsideTheAdvisedRegion) {
  EpisodeRequest req = HandMadeRequest("The target is in the lower left.", Quantity::kTarget);
  req.advice[0].text.named_region = learn::RegionSet{{learn::RegionOf(RegionName::kLowerLeft)}};
  const EpisodeResult e = RunEpisode(TinyM5(), req, FollowSettings{});
  const MoveRecord& r = e.record;
  ASSERT_EQ(r.target.advice.size(), 1u);
  EXPECT_TRUE(r.source.advice.empty());
  EXPECT_TRUE(r.target.advice[0].followed);
  EXPECT_TRUE(r.physics.placed_in_advised_region);
  EXPECT_TRUE(r.physics.placement_found);
  EXPECT_LT(r.physics.rest.x(), 0.0) << "at rest in the lower left";
  EXPECT_LT(r.physics.rest.z(), 0.0) << "at rest in the lower left";
  EXPECT_NEAR(r.physics.rest.y(), 0.0762, 0.01) << "on the table: the lower left quadrant holds a clear spot";
  EXPECT_EQ(r.physics.fallen, 0);
  EXPECT_EQ(r.RestInAdvisedRegion(), std::optional<bool>(true));
  EXPECT_EQ(e.after.blocks.size(), 4u);
  // Without following, the one-epoch network's own advised point is used as it is.
  FollowSettings off;
  off.enabled = false;
  const MoveRecord n = RunEpisode(TinyM5(), req, off).record;
  EXPECT_FALSE(n.target.advice[0].followed);
  EXPECT_FALSE(n.physics.placed_in_advised_region);
  EXPECT_EQ(n.target.prediction, n.target.advice[0].network);
}

// A grounding model that places a region on no point of the board (here: every point outside):
// a person's generated advice is then kept unfollowed and counted, not the end of a run (a table's
// M9 row once stopped on one such square); typed advice is refused by name.
TEST(Agent, AdviceWhoseRegionHoldsNoPointOfTheBoardIsNotFollowed) {
  const fs::path dir = testing::CachedFixture("tiny_m5_nowhere", [](const fs::path& d) {
    testing::BuildTinyM5With(d, [](learn::GroundingModel* g) { g->params.out.b << 100.0f, -100.0f; });  // (outside, inside)
  });
  LoadOptions o;
  o.allow_unfinished = true;
  const ModelSet models = ModelSet::Load(dir, o);
  EpisodeRequest req = HandMadeRequest("The target is in the lower left.", Quantity::kTarget);
  req.advice[0].text.origin = AdviceOrigin::kPerson;
  req.advice[0].text.named_region = learn::RegionSet{{learn::RegionOf(RegionName::kLowerLeft)}};
  const MoveRecord r = RunEpisode(models, req, FollowSettings{}).record;
  ASSERT_EQ(r.target.advice.size(), 1u);
  EXPECT_FALSE(r.target.advice[0].followed);
  EXPECT_EQ(r.target.prediction, r.target.advice[0].network) << "the network's point kept";
  // The same through the evaluation: counted.
  const learn::Split train = learn::LoadSplit(testing::DataDir(), "train");
  learn::Split few = train;
  few.examples.resize(9);  // (a move's instructions)
  few.moves = {{0, 9}};
  few.tasks.clear();
  PairRun run;
  run.protocol = Protocol::kRestrictive;
  run.mode = AdviceMode::kAlways;
  const PairEval ev = EvaluatePair(models, few, run);
  EXPECT_EQ(ev.target.advised, 9);
  EXPECT_EQ(ev.target.unfollowable, 9);
  EXPECT_EQ(ev.target.followed_moved, 0);
  EXPECT_EQ(ev.target.errors, ev.target.network_errors);
  // Typed advice the agent cannot follow is an error naming it.
  req.advice[0].text.origin = AdviceOrigin::kTyped;
  req.advice[0].text.named_region.reset();
  try {
    RunEpisode(models, req, FollowSettings{});
    ADD_FAILURE() << "typed advice that cannot be followed was accepted";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("The target is in the lower left."), std::string::npos) << e.what();
  }
}

TEST(Agent, ABlockChoiceSourceGraspsItsLikeliestBlockNotTheBlockNearestItsMeanReadout) {
  const learn::World w = HandMadeBoard();
  MovePlan plan;
  plan.source.about = Quantity::kSource;
  // The mean readout of 55% block 0 and 45% block 3 lies nearer block 2 than either.
  plan.source.unadvised.prediction = 0.55 * w.xyz.col(0) + 0.45 * w.xyz.col(3);
  plan.source.unadvised.likeliest = w.xyz.col(0);
  plan.target.unadvised.prediction = Eigen::Vector3d(-0.1, 0.0762, 0.1);
  sim::Simulator s(sim::WorldModel{}, ToSimPositions(w));
  ASSERT_EQ(s.ChooseSourceBlock(ToSim(plan.source.point())), 2) << "the premise: the mean is nearest block 2";
  EXPECT_EQ(RunMove(s, plan, MoveContext{}).physics.grasped_block, 0);
  // Advice about the source replaces the network's choice: its point is grasped.
  plan.source.steps.push_back(AdvisedStep{});
  plan.source.steps.back().point = w.xyz.col(3);
  EXPECT_EQ(plan.source.GraspPoint(), w.xyz.col(3));
}

TEST(Agent, ARecordRoundTripsThroughItsJson) {
  EpisodeRequest req = HandMadeRequest("The target is in the lower left.", Quantity::kTarget);
  req.advice[0].text.named_region = learn::RegionSet{{learn::RegionOf(RegionName::kLowerLeft)}};
  MoveRecord r = RunEpisode(TinyM5(), req, FollowSettings{}).record;
  r.images = {"before.png", "after.png"};
  const nlohmann::json j = ToJson(r);
  const MoveRecord back = MoveRecordFromJson(j);
  EXPECT_EQ(ToJson(back), j);
  EXPECT_EQ(back.target.advice[0].named_region->parts.at(0).x_max, 0.0);
  EXPECT_EQ(back.physics.rest, r.physics.rest);
  EXPECT_DOUBLE_EQ(back.PlacementErrorVsGold(), r.PlacementErrorVsGold());
  // A record of the wrong shape names the field.
  nlohmann::json bad = j;
  bad["physics"].erase("rest_position");
  try {
    MoveRecordFromJson(bad);
    ADD_FAILURE() << "accepted a record without physics.rest_position";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("physics.rest_position"), std::string::npos) << e.what();
  }
  bad = j;
  bad["target"]["advice"][0]["kind"] = "sideways";
  EXPECT_THROW(MoveRecordFromJson(bad), std::runtime_error);
}

TEST(Agent, TargetAdviceInAHeldOutPhrasingReachesTheTargetModel) {
  // "The block's region is the ..." is a held-out paraphrase used for either coordinate; a person
  // advising the target says so. (Before the agent layer, the text was routed by its words, to
  // the source model.)
  const EpisodeResult e = RunEpisode(TinyM5(), HandMadeRequest("The block's region is the lower left.", Quantity::kTarget),
                                     FollowSettings{});
  ASSERT_EQ(e.record.target.advice.size(), 1u);
  EXPECT_TRUE(e.record.source.advice.empty());
  EXPECT_LT(e.record.physics.rest.x(), 0.0);
  EXPECT_LT(e.record.physics.rest.z(), 0.0);
  // Typed with no subject given, the words decide: "block" names the block to move.
  const EpisodeResult typed =
      RunEpisode(TinyM5(), HandMadeRequest("The block's region is the lower left.", std::nullopt), FollowSettings{});
  EXPECT_EQ(typed.record.source.advice.size(), 1u);
  // Every sentence the person says about the target goes to the target model.
  const learn::Split dev = learn::LoadSplit(testing::DataDir(), "dev");
  std::vector<const learn::Example*> exs;
  for (size_t i = 0; i < 40; ++i) exs.push_back(&dev.examples[i]);
  RestrictivePerson person(AdviceMode::kAlways, 2);
  const auto plans = PlanWithSource(TinyM5().Coordinate(Quantity::kTarget), exs, &person, FollowSettings{});
  int block_phrasing = 0;
  for (const auto& p : plans) {
    ASSERT_EQ(p.steps.size(), 1u);
    EXPECT_EQ(p.about, Quantity::kTarget);
    block_phrasing += p.steps[0].advice.text().find("block's region") != std::string::npos;
  }
  EXPECT_GT(block_phrasing, 0) << "the sample holds the ambiguous phrasing";
}

TEST(AdviceSources, TheRestrictivePersonNamesTheGoldQuadrantOnceWhereThePredictionIsWrong) {
  const learn::Split dev = learn::LoadSplit(testing::DataDir(), "dev");
  std::vector<const learn::Example*> exs;
  for (const auto& ex : dev.examples) exs.push_back(&ex);
  const CoordinateModel m = TinyM5().Coordinate(Quantity::kSource);
  const auto unadvised = PredictUnadvised(m, exs);
  RestrictivePerson person(AdviceMode::kWhenWrong, 1);
  const auto all = learn::AllRestrictiveSentences(learn::SentenceSet::kTest);
  const std::set<std::string> held_out(all.begin(), all.end());
  int given = 0, wrong = 0;
  for (size_t i = 0; i < exs.size(); ++i) {
    CoordinatePlan p;
    p.about = Quantity::kSource;
    p.unadvised = unadvised[i];
    const RegionName gold = learn::QuadrantOf(exs[i]->source);
    const bool is_wrong = learn::QuadrantOf(p.point()) != gold;
    wrong += is_wrong;
    const auto t = person.Next({*exs[i], Quantity::kSource, p, 0});
    EXPECT_EQ(t.has_value(), is_wrong) << i;
    if (!t) continue;
    ++given;
    EXPECT_EQ(t->origin, AdviceOrigin::kPerson);
    EXPECT_EQ(t->kind, AdviceKind::kRestrictive);
    ASSERT_TRUE(t->named_region);
    EXPECT_TRUE(t->named_region->Contains(exs[i]->source));
    EXPECT_EQ(held_out.count(t->text), 1u) << t->text << ": not a held-out paraphrase";
    const auto words = learn::Tokenize(t->text);
    auto has = [&](const char* a, const char* b) {
      return std::find(words.begin(), words.end(), a) != words.end() || std::find(words.begin(), words.end(), b) != words.end();
    };
    EXPECT_TRUE(exs[i]->source.z() >= 0 ? has("upper", "top") : has("lower", "bottom")) << t->text;
    EXPECT_TRUE(has(exs[i]->source.x() >= 0 ? "right" : "left", "-")) << t->text;
    EXPECT_FALSE(person.Next({*exs[i], Quantity::kSource, p, 1}).has_value()) << "advice is given once";
  }
  EXPECT_EQ(given, wrong);
  EXPECT_GT(given, 0);
  // Through the evaluation: the same count, and following puts every advised point inside.
  RestrictivePerson again(AdviceMode::kWhenWrong, 1);
  const CoordinateEval ev = EvaluateCoordinate(m, dev, &again, FollowSettings{});
  EXPECT_EQ(ev.advised, wrong);
  EXPECT_EQ(ev.inside, ev.advised) << "followed advice lands in the advised quadrant";
  EXPECT_LT(ev.error.mean, ev.without.mean);
}

TEST(AdviceSources, TheCorrectivePersonPointsTowardsGoldAlongTheFartherAxis) {
  EXPECT_EQ(learn::DirectionTowards({0, 0, 0}, {0.5, 0, 0.2}), learn::Direction::kRight);
  EXPECT_EQ(learn::DirectionTowards({0, 0, 0}, {-0.5, 0, 0.2}), learn::Direction::kLeft);
  EXPECT_EQ(learn::DirectionTowards({0, 0, 0}, {0.1, 0, 0.3}), learn::Direction::kUp);
  EXPECT_EQ(learn::DirectionTowards({0, 0, 0.4}, {0.1, 0, -0.3}), learn::Direction::kDown);
  const learn::World board = HandMadeBoard();
  learn::Example ex = learn::ExampleFor(board, "Move it.");
  ex.source = Eigen::Vector3d(-0.5, 0.0762, -0.5);
  CoordinatePlan p;
  p.about = Quantity::kSource;
  p.unadvised.prediction = Eigen::Vector3d(0.4, 0.0762, -0.45);  // lower right: wrong quadrant, gold is to the left
  CorrectivePerson person(AdviceMode::kWhenWrong, 3);
  const auto t = person.Next({ex, Quantity::kSource, p, 0});
  ASSERT_TRUE(t);
  EXPECT_EQ(t->kind, AdviceKind::kCorrective);
  EXPECT_TRUE(learn::IsCorrectiveAdvice(t->text)) << t->text;
  EXPECT_NE(t->text.find("left"), std::string::npos) << t->text;
  EXPECT_FALSE(person.Next({ex, Quantity::kSource, p, 1}));
  p.unadvised.prediction = Eigen::Vector3d(-0.1, 0.0762, -0.1);  // right quadrant: no advice
  EXPECT_FALSE(person.Next({ex, Quantity::kSource, p, 0}));
  // The corrective reading moves the point the way the person said.
  const Advice a = ReadAdvice(TinyM5().Coordinate(Quantity::kSource), *t, Quantity::kSource);
  CoordinateAdvice held;
  held.Add(a);
  const CoordinatePlan moved = PlanOne(TinyM5().Coordinate(Quantity::kSource), board, "Move the block.", held, {});
  EXPECT_LT(moved.point().x(), moved.unadvised.prediction.x());
}

TEST(AdviceSources, RetryTriesTheNextQuadrantOnlyWhenThePersonSaysSo) {
  learn::World w;
  w.num_blocks = 3;
  w.xyz.leftCols(3) << -0.5, 0.5, 0.5,  //
      0.0762, 0.0762, 0.0762,           //
      0.5, 0.5, -0.5;
  learn::Example ex = learn::ExampleFor(w, "Move it.");
  ex.target = Eigen::Vector3d(0.5, 0.0762, -0.5);  // lower right
  CoordinatePlan p;
  p.about = Quantity::kTarget;
  p.unadvised.block_probs = Eigen::VectorXd::Zero(20);
  p.unadvised.block_probs.head(3) << 0.2, 0.5, 0.3;  // upper right, then lower right, then upper left
  p.unadvised.prediction = Eigen::Vector3d(0.3, 0.0762, 0.3);
  RetrySource retry;
  const auto first = retry.Next({ex, Quantity::kTarget, p, 0});
  ASSERT_TRUE(first);
  EXPECT_EQ(first->origin, AdviceOrigin::kSelfGenerated);
  EXPECT_EQ(first->text, "The target is in the upper right.");
  // The advised prediction lands in the upper right, the gold is in the lower right: "retry".
  AdvisedStep s;
  s.point = Eigen::Vector3d(0.4, 0.0762, 0.4);
  p.steps.push_back(s);
  const auto second = retry.Next({ex, Quantity::kTarget, p, 1});
  ASSERT_TRUE(second);
  EXPECT_EQ(second->origin, AdviceOrigin::kRetry);
  EXPECT_EQ(second->text, "The target is in the lower right.");
  // Right quadrant now: no more.
  p.steps.back().point = Eigen::Vector3d(0.4, 0.0762, -0.4);
  EXPECT_FALSE(retry.Next({ex, Quantity::kTarget, p, 2}));
  p.steps.back().point = Eigen::Vector3d(-0.4, 0.0762, 0.4);
  EXPECT_FALSE(retry.Next({ex, Quantity::kTarget, p, 2})) << "two tries by default";
  EXPECT_EQ(RetrySource::NextQuadrant(w, p.unadvised, {RegionName::kUpperRight, RegionName::kLowerRight}),
            std::optional<RegionName>(RegionName::kUpperLeft));
}

TEST(AdviceSources, TheTopTwoQuadrantsAreAHalfOrAChoiceOfTwoDiagonalOnes) {
  const AdviceText half = TopTwoSource::SentenceFor(RegionName::kUpperLeft, RegionName::kLowerLeft, Quantity::kTarget);
  EXPECT_EQ(half.text, "The target is in the left half.");
  ASSERT_EQ(half.named_region->parts.size(), 1u);
  EXPECT_EQ(half.named_region->parts[0].x_max, 0.0);
  EXPECT_EQ(TopTwoSource::SentenceFor(RegionName::kLowerRight, RegionName::kLowerLeft, Quantity::kSource).text,
            "The block is in the bottom half.");
  const AdviceText diagonal = TopTwoSource::SentenceFor(RegionName::kUpperRight, RegionName::kLowerLeft, Quantity::kTarget);
  EXPECT_EQ(diagonal.text, "The target is in the upper right or the lower left.");
  EXPECT_EQ(diagonal.named_region->parts.size(), 2u);
  // Grounded as a disjunction: inside either quadrant, followed into the nearer one, never read
  // by the network.
  const learn::GroundedAdvice g(*TinyM5().restrictive(), diagonal.text);
  ASSERT_TRUE(g.understood()) << g.reason();
  EXPECT_TRUE(g.disjunction());
  const auto p = g.InsideProbability({{0.5, 0.0762, 0.5}, {-0.5, 0.0762, -0.5}, {0.5, 0.0762, -0.5}, {-0.5, 0.0762, 0.5}});
  EXPECT_GT(p[0], 0.9);
  EXPECT_GT(p[1], 0.9);
  EXPECT_LT(p[2], 0.1);
  EXPECT_LT(p[3], 0.1);
  CoordinateAdvice held;
  held.Add(ReadAdvice(TinyM5().Coordinate(Quantity::kTarget), diagonal, Quantity::kTarget));
  const CoordinatePlan plan = PlanOne(TinyM5().Coordinate(Quantity::kTarget), HandMadeBoard(), "Move it to the corner.", held, {});
  ASSERT_EQ(plan.steps.size(), 1u);
  EXPECT_EQ(plan.steps[0].network, plan.unadvised.prediction) << "no network reads a disjunction";
  EXPECT_TRUE(diagonal.named_region->Contains(plan.point())) << plan.point().transpose();
  EXPECT_FALSE(learn::GroundedAdvice(*TinyM5().restrictive(), "The target is in the upper right or the florp.").understood());
}

TEST(AdviceSources, RetryAndTopTwoReadTheRegionClassifier) {
  const learn::Split train = learn::LoadSplit(testing::DataDir(), "train");
  learn::RegionTrainConfig c;
  c.epochs = 2;
  c.model.embed = 8;
  c.model.hidden = 8;
  c.max_train_moves = 10;
  learn::RegionClassifierModel classifier;
  learn::TrainRegionClassifierInMemory(c, Quantity::kTarget, train, &classifier);
  const learn::Example& ex = train.examples[0];
  const auto ranking = QuadrantRanker(classifier).Rank(ex);
  ASSERT_EQ(ranking.size(), 4u);
  CoordinatePlan p;
  p.about = Quantity::kTarget;
  p.unadvised = PredictUnadvised(TinyM5().Coordinate(Quantity::kTarget), {&ex})[0];
  RetrySource retry(2, QuadrantRanker(classifier));
  const auto first = retry.Next({ex, Quantity::kTarget, p, 0});
  ASSERT_TRUE(first);
  EXPECT_TRUE(first->named_region->Contains(
      Eigen::Vector3d((learn::RegionOf(ranking[0]).x_min + learn::RegionOf(ranking[0]).x_max) / 2, 0,
                      (learn::RegionOf(ranking[0]).z_min + learn::RegionOf(ranking[0]).z_max) / 2)));
  TopTwoSource top{QuadrantRanker(classifier)};
  const auto two = top.Next({ex, Quantity::kTarget, p, 0});
  ASSERT_TRUE(two);
  EXPECT_EQ(two->text, TopTwoSource::SentenceFor(ranking[0], ranking[1], Quantity::kTarget).text);
  EXPECT_FALSE(top.Next({ex, Quantity::kTarget, p, 1})) << "said once";
  // Through the planner: every example gets the advice, retry at most once.
  std::vector<const learn::Example*> exs;
  for (size_t i = 0; i < 27; ++i) exs.push_back(&train.examples[i]);
  CoordinateModel m = TinyM5().Coordinate(Quantity::kTarget);
  m.regions = &classifier;
  const auto source = MakeAdviceSource(Protocol::kRetry, AdviceMode::kWhenWrong, 1, m);
  const auto plans = PlanWithSource(m, exs, source.get(), FollowSettings{});
  int retried = 0;
  for (size_t i = 0; i < exs.size(); ++i) {
    ASSERT_EQ(plans[i].steps.size(), 1u);
    const bool again = plans[i].steps[0].advice.given.origin == AdviceOrigin::kRetry;
    retried += again;
  }
  EXPECT_EQ(retried, static_cast<RetrySource*>(source.get())->retries());
  EXPECT_THROW(MakeAdviceSource(Protocol::kTopTwo, AdviceMode::kWhenWrong, 1, TinyM5().Coordinate(Quantity::kTarget)),
               std::invalid_argument)
      << "no classifier";
}

// A no-person pair as `blocks train auto` writes it: one epoch of the reference-mixture heads on a
// few training moves, small layers.
void BuildTinyAuto(const fs::path& d) {
  fs::create_directories(d);
  const learn::ModelDir layout(d);
  const learn::Split train = learn::LoadSplit(testing::DataDir(), "train");
  learn::TrainConfig c;
  c.name = "auto";
  c.auto_model = true;
  c.auto_features = learn::BlockFeatureSet::kRelational;
  c.epochs = 1;
  c.model.embed = 16;
  c.model.hidden = 16;
  c.model.board_features = 8;
  c.max_train_moves = 20;
  for (const auto q : learn::kQuantities) {
    learn::BaselineModel m;
    learn::TrainBaselineInMemory(c, q, train, &m);
    learn::SaveBaselineModel(layout.Model(q), m);
  }
}

TEST(AdviceSources, AnAdvisorSelfGeneratesM7ToM9sAdviceFromItsQuadrantMassAndItsPrediction) {
  static const fs::path advisor_dir = testing::CachedFixture("tiny_auto", BuildTinyAuto);
  LoadOptions lo;
  lo.allow_unfinished = true;  // (a hand-made folder, as above)
  lo.advisor_dir = advisor_dir.string();
  const ModelSet m = ModelSet::Load(TinyM5Dir(), lo);
  EXPECT_NE(m.Fingerprint().find(",advisor_source="), std::string::npos) << m.Fingerprint();
  const learn::Split test = learn::LoadSplit(testing::DataDir(), "test");
  std::vector<const learn::Example*> exs;
  for (size_t i = 0; i < 30; ++i) exs.push_back(&test.examples[i * 7]);
  for (const auto q : learn::kQuantities) {
    const CoordinateModel c = m.Coordinate(q);
    ASSERT_NE(c.advisor, nullptr);
    // The belief is the advisor's block mass where each block's proposal lands (one example at a
    // time, as the sources ask: a batch's rounding could reorder near ties).
    const QuadrantRanker ranker = QuadrantRanker::For(c, Protocol::kRetry);
    std::vector<learn::BaselinePredictor::Breakdown> parts;
    std::vector<std::array<double, learn::kNumQuadrants>> probs;
    for (const learn::Example* ex : exs) {
      parts.push_back(c.advisor->PredictBreakdowns({ex})[0]);
      probs.push_back(ranker.Probabilities({ex})[0]);
      std::array<double, learn::kNumQuadrants> want{};
      for (int k = 0; k < ex->world.num_blocks; ++k)
        want[static_cast<size_t>(learn::QuadrantIndex(learn::QuadrantOf(parts.back().proposals.col(k))))] +=
            parts.back().block_probs(k);
      for (int j = 0; j < learn::kNumQuadrants; ++j) EXPECT_NEAR(probs.back()[static_cast<size_t>(j)], want[static_cast<size_t>(j)], 1e-9);
    }
    EXPECT_EQ(ranker.Probabilities(exs).size(), exs.size());
    // M7 and M8 through the planner: the first advice is the advisor's best quadrant, then its two best.
    const auto retry = MakeAdviceSource(Protocol::kRetry, AdviceMode::kWhenWrong, 1, c);
    const auto plans = PlanWithSource(c, exs, retry.get(), FollowSettings{});
    auto top = MakeAdviceSource(Protocol::kTopTwo, AdviceMode::kWhenWrong, 1, c);
    for (size_t i = 0; i < exs.size(); ++i) {
      const auto ranked = learn::RankedQuadrants(probs[i]);
      ASSERT_GE(plans[i].steps.size(), 1u);
      // The retry replaces the first advice: the second best quadrant, only where the person said so.
      const AdvisedStep& held = plans[i].steps[0];
      const bool retried = held.advice.given.origin == AdviceOrigin::kRetry;
      EXPECT_EQ(held.advice.text(), RetrySource::SentenceFor(ranked[retried ? 1 : 0].first, q, AdviceOrigin::kSelfGenerated).text) << i;
      CoordinatePlan p;
      p.about = q;
      const auto two = top->Next({*exs[i], q, p, 0});
      ASSERT_TRUE(two);
      EXPECT_EQ(two->text, TopTwoSource::SentenceFor(ranked[0].first, ranked[1].first, q).text) << i;
    }
    // Prepared in one batched pass (as PlanWithSource does), the advice is the same; an example
    // changed at the same address is not served what was prepared for it.
    auto prepared = MakeAdviceSource(Protocol::kTopTwo, AdviceMode::kWhenWrong, 1, c);
    prepared->Prepare(exs);
    for (size_t i = 0; i < exs.size(); ++i) {
      CoordinatePlan p;
      p.about = q;
      EXPECT_EQ(prepared->Next({*exs[i], q, p, 0})->text, top->Next({*exs[i], q, p, 0})->text) << i;
    }
    learn::Example changed = *exs[0];
    PreparedByExample<int> memo;
    memo.Put(changed, 7);
    ASSERT_NE(memo.Find(changed), nullptr);
    EXPECT_EQ(*memo.Find(changed), 7);
    changed.instruction += " now";
    EXPECT_EQ(memo.Find(changed), nullptr);
    changed.instruction = exs[0]->instruction;
    changed.world.xyz(0, 0) += 0.01;
    EXPECT_EQ(memo.Find(changed), nullptr);
    EXPECT_EQ(memo.Find(*exs[1]), nullptr);
    // M9: the square is centred at the advisor's prediction, not the network's own.
    InputSpecificSource squares(1, c.advisor);
    InputSpecificSource own(1);
    int differ = 0;
    for (size_t i = 0; i < exs.size(); ++i) {
      CoordinatePlan p;
      p.about = q;
      p.unadvised = PredictUnadvised(c, {exs[i]})[0];
      const auto a = squares.Next({*exs[i], q, p, 0});
      ASSERT_TRUE(a);
      EXPECT_EQ(a->text, InputSpecificSource::SentenceFor(parts[i].prediction, q, 1).text) << i;
      differ += a->text != own.Next({*exs[i], q, p, 0})->text;
    }
    EXPECT_GT(differ, 0) << "the advisor's squares are the network's own";
  }
  // interactive's "retry": the advisor's most likely quadrant other than the one rejected, on an
  // example where the network's own ranking would say another.
  const CoordinateModel target = m.Coordinate(Quantity::kTarget);
  const learn::Example* pick = nullptr;
  std::optional<RegionName> want;
  for (const learn::Example* ex : exs) {
    const auto unadvised = PredictUnadvised(target, {ex})[0];
    const RegionName rejected = learn::QuadrantOf(unadvised.prediction);
    std::optional<RegionName> advisor;
    for (const RegionName q : QuadrantRanker(*target.advisor).Rank(*ex))
      if (!advisor && q != rejected) advisor = q;
    if (advisor != RetrySource::NextQuadrant(ex->world, unadvised, {rejected})) {
      pick = ex;
      want = advisor;
      break;
    }
  }
  ASSERT_NE(pick, nullptr) << "no example tells the advisor's retry from the network's own";
  Session session(m, pick->world, FollowSettings{});
  session.SetInstruction(pick->instruction);
  const auto retried = session.Retry();
  ASSERT_TRUE(retried && want);
  EXPECT_EQ(retried->text(), RetrySource::SentenceFor(*want, Quantity::kTarget, AdviceOrigin::kRetry).text);
  // An advisor speaks before any advice exists: a pair trained for advice is refused, by name, and
  // so is a folder that is not there.
  LoadOptions bad;
  bad.allow_unfinished = true;  // (a hand-made folder, as above)
  bad.advisor_dir = TinyM5Dir().string();
  try {
    ModelSet::Load(TinyM5Dir(), bad);
    ADD_FAILURE() << "an advice-taking advisor was accepted";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("an advisor takes no advice"), std::string::npos) << e.what();
  }
  bad.advisor_dir = (TinyM5Dir() / "nowhere").string();
  try {
    ModelSet::Load(TinyM5Dir(), bad);
    ADD_FAILURE() << "a missing advisor folder was accepted";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("nowhere: no such advisor model directory"), std::string::npos) << e.what();
  }
}

TEST(Session, AdviceAboutEachCoordinateHoldsUntilTheMoveIsExecuted) {
  Session s(TinyM5(), HandMadeBoard(), FollowSettings{});
  EXPECT_EQ(s.Classify("the target is in the lower right"), LineKind::kInstruction) << "no instruction yet";
  s.SetInstruction("Move the block in the upper left to the lower right.");
  EXPECT_EQ(s.Classify("the block you should move is in the upper left"), LineKind::kRestrictiveAdvice);
  const Advice& a = s.Advise("the block you should move is in the upper left");
  EXPECT_EQ(a.about, Quantity::kSource);
  const Advice& b = s.Advise("the target is in the lower right");
  EXPECT_EQ(b.about, Quantity::kTarget);
  ASSERT_NE(s.plan().source.restrictive(), nullptr) << "source advice kept after target advice";
  ASSERT_NE(s.plan().target.restrictive(), nullptr);
  const MoveRecord r = s.Go();
  ASSERT_EQ(r.source.advice.size(), 1u);
  ASSERT_EQ(r.target.advice.size(), 1u);
  EXPECT_LT(r.source.prediction.x(), 0.0) << "the followed source advice: upper left";
  EXPECT_GT(r.source.prediction.z(), 0.0);
  EXPECT_EQ(r.physics.grasped_block, 1) << "the upper-left block";
  EXPECT_GT(r.physics.rest.x(), 0.0);
  EXPECT_LT(r.physics.rest.z(), 0.0);
  EXPECT_FALSE(s.has_instruction());
  EXPECT_THROW(s.Go(), std::invalid_argument);
}

TEST(Session, LinesAreTakenForWhatTheyRead) {
  Session s(TinyM5(), HandMadeBoard(), FollowSettings{});
  EXPECT_EQ(s.Classify("  "), LineKind::kEmpty);
  EXPECT_EQ(s.Classify("quit"), LineKind::kQuit);
  EXPECT_EQ(s.Classify("GO"), LineKind::kGo);
  EXPECT_EQ(s.Classify("retry"), LineKind::kRetry);
  EXPECT_THROW(s.Advise("in the lower left"), std::invalid_argument) << "advice needs an instruction";
  s.SetInstruction("Move the top block to the left.");
  EXPECT_EQ(s.Classify("move it down"), LineKind::kCorrectiveAdvice);
  EXPECT_EQ(s.Classify("In the upper right."), LineKind::kRestrictiveAdvice);
  EXPECT_EQ(s.Classify("florp"), LineKind::kRestrictiveAdvice) << "meant as advice; Advise says why not";
  EXPECT_THROW(s.Advise("florp"), std::invalid_argument);
  EXPECT_EQ(s.Classify("Move the block on the far right onto the stack in the middle"), LineKind::kInstruction);
  const RegionName rejected = learn::QuadrantOf(s.plan().target.point());
  const auto retried = s.Retry();
  ASSERT_TRUE(retried);
  EXPECT_EQ(retried->given.origin, AdviceOrigin::kRetry);
  ASSERT_TRUE(retried->given.named_region);
  const learn::Region& named = retried->given.named_region->parts.at(0);
  EXPECT_NE(learn::QuadrantOf(Eigen::Vector3d((named.x_min + named.x_max) / 2, 0, (named.z_min + named.z_max) / 2)), rejected)
      << "retry leaves the rejected quadrant";
  EXPECT_TRUE(retried->given.named_region->Contains(s.plan().target.point())) << "and follows the new one";
  EXPECT_THROW(s.SetInstruction(" "), std::invalid_argument);
}

TEST(StudySession, EveryStepIsAnEventNumberedInOrderWithWhatWasShown) {
  const learn::Split dev = learn::LoadSplit(testing::DataDir(), "dev");
  std::vector<nlohmann::json> lines;
  const int index = dev.tasks[0].moves[2].begin + 4;  // task 0, move 2, instruction set 4
  StudySession s(TinyM5(), dev, index, FollowSettings{}, {{"participant", "p"}, {"session", "s1"}},
                 [&](const nlohmann::json& l) { lines.push_back(l); });
  ASSERT_EQ(lines.size(), 1u);
  EXPECT_EQ(lines[0]["event"], "start");
  EXPECT_EQ(lines[0]["board"]["move"], 2);
  EXPECT_EQ(lines[0]["board"]["instruction_set"], 4);
  const auto corpus = s.CorpusMove();
  ASSERT_TRUE(corpus);
  EXPECT_EQ(corpus->instruction, dev.examples[static_cast<size_t>(index)].instruction);

  nlohmann::json e = s.Instruct("", true);
  EXPECT_EQ(e["from"], "corpus");
  EXPECT_EQ(e["text"], corpus->instruction);
  ASSERT_TRUE(e["gold"].is_object());
  s.Commit(e);
  // Advice read and used; the reading names the word it read past.
  e = s.Advise("the target is in the lower left zork");
  EXPECT_EQ(e["used"], true);
  EXPECT_EQ(e["reading"]["ignored_words"], nlohmann::json::array({"zork"}));
  EXPECT_FALSE(e["reading"]["cells"].empty());
  EXPECT_NE(e["before"]["target"], e["after"]["target"]);
  s.Commit(e);
  // Refused advice is an event with its reason, and changes nothing.
  e = s.Advise("not in the upper right");
  EXPECT_EQ(e["used"], false);
  EXPECT_NE(e["reading"]["refusal"].get<std::string>().find("negat"), std::string::npos) << e["reading"].dump();
  EXPECT_EQ(e["before"], e["after"]);
  s.Commit(e);
  e = s.Advise("florp");
  EXPECT_EQ(e["used"], false);
  EXPECT_FALSE(e["reading"]["refusal"].get<std::string>().empty());
  e = s.Advise("move it down a bit");
  EXPECT_EQ(e["reading"]["kind"], "corrective");
  ASSERT_TRUE(e["reading"].contains("corrected_to"));
  EXPECT_EQ(e["reading"]["corrected_to"], e["after"]["target"]) << "the reading shows where the advice moves it";
  s.Commit(e);
  e = s.Advise("retry");
  EXPECT_EQ(e["event"], "retry");
  EXPECT_EQ(e["used"], true);
  s.Commit(e);
  EXPECT_THROW(s.Advise(std::string(kMaxAdviceTextChars + 1, 'a')), std::invalid_argument);
  EXPECT_THROW(s.Instruct(std::string(kMaxInstructionChars + 1, 'a'), false), std::invalid_argument);

  Session::Executed x;
  e = s.Go(Frames::kAnimate, &x);
  EXPECT_FALSE(x.frames.empty());
  ASSERT_TRUE(x.record.gold);
  EXPECT_TRUE(e["record"].contains("model_error"));
  EXPECT_EQ(e["record"]["gold"]["block"], dev.tasks[0].moves[2].moved_block);
  s.Commit(e);
  // The next move on the same board is the task's next recorded one, in the same instruction set.
  const auto next = s.CorpusMove();
  ASSERT_TRUE(next);
  EXPECT_EQ(next->move, 3);
  EXPECT_EQ(next->instruction, dev.examples[static_cast<size_t>(dev.tasks[0].moves[3].begin + 4)].instruction);
  EXPECT_THROW(s.Advise("in the lower left"), std::invalid_argument) << "no instruction after the move";
  e = s.Instruct("Move the red block to the left.", false);
  EXPECT_TRUE(e["gold"].is_null());
  s.Commit(e);
  s.Commit(s.Go(Frames::kNone, nullptr));
  EXPECT_EQ(s.CorpusMove()->move, 3) << "a typed move is not the corpus's: its move is still to come";
  s.Commit(s.End("done"));

  for (size_t i = 0; i < lines.size(); ++i) {
    EXPECT_EQ(lines[i]["seq"], i);
    EXPECT_EQ(lines[i]["participant"], "p");
    EXPECT_TRUE(lines[i]["time"].is_string());
  }
  const nlohmann::json sum = SummarizeStudyLog(lines);
  EXPECT_EQ(sum["moves"], 2);
  EXPECT_EQ(sum["gold_moves"], 1);
  EXPECT_EQ(sum["instructions"], 2);
  EXPECT_EQ(sum["advice"], 3);
  EXPECT_EQ(sum["retries"], 1);
  EXPECT_EQ(sum["advice_refused"], 1);
  EXPECT_EQ(sum["ended"], "done");
  EXPECT_DOUBLE_EQ(sum["target_error_mean"].get<double>(), x.record.ModelError(Quantity::kTarget));
  EXPECT_THROW(StudySession(TinyM5(), dev, static_cast<int>(dev.examples.size()), FollowSettings{}, {}, [](const nlohmann::json&) {}),
               std::invalid_argument);
}

TEST(StudySession, TheReaderOfTypedAdviceSaysWhyItRefuses) {
  const AdviceReading none = ReadTypedAdvice(TinyM5(), "   ").reading;
  EXPECT_FALSE(none.understood);
  EXPECT_EQ(none.refusal, "empty advice");
  const AdviceReading unknown = ReadTypedAdvice(TinyM5(), "glorp the blarg").reading;
  EXPECT_FALSE(unknown.understood);
  EXPECT_NE(unknown.refusal.find("no region or direction word"), std::string::npos) << unknown.refusal;
  EXPECT_EQ(unknown.ignored_words, (std::vector<std::string>{"glorp", "blarg"}));
  const AdviceReading source = ReadTypedAdvice(TinyM5(), "the block you should move is in the upper right").reading;
  EXPECT_TRUE(source.understood);
  EXPECT_EQ(source.about, Quantity::kSource);
  EXPECT_TRUE(source.about_named);
  for (const learn::Region& c : source.cells) EXPECT_GT(c.x_max, -0.3) << "upper right cells";
  LoadOptions lo;
  lo.allow_unfinished = true;  // (a hand-made folder, as above)
  const AdviceReading m2 = ReadTypedAdvice(ModelSet::Load(TinyM5Dir(), lo), "move it up").reading;
  EXPECT_TRUE(m2.understood);
  EXPECT_FALSE(m2.corrected_to) << "no current point given";
}

// The advice a person previews is the advice the session uses: read once, its grounded reading
// applied as it is (the same object, not a second reading of the text).
TEST(StudySession, TypedAdviceIsReadOnceAndAppliedAsRead) {
  Session s(TinyM5(), HandMadeBoard(), FollowSettings{});
  s.SetInstruction("Move the block in the upper left to the lower right.");
  TypedAdviceRead read = ReadTypedAdvice(TinyM5(), "the target is in the lower right", &s.plan());
  ASSERT_TRUE(read.advice.has_value()) << read.reading.refusal;
  ASSERT_NE(read.advice->grounded, nullptr);
  const learn::GroundedAdvice* grounded = read.advice->grounded.get();
  const Advice& applied = s.Apply(std::move(*read.advice));
  EXPECT_EQ(applied.grounded.get(), grounded) << "the session read the text again";
  ASSERT_NE(s.plan().target.restrictive(), nullptr);
  // A refused reading carries no advice to apply, and applying without an instruction is refused.
  EXPECT_FALSE(ReadTypedAdvice(TinyM5(), "glorp the blarg", &s.plan()).advice.has_value());
  Session fresh(TinyM5(), HandMadeBoard(), FollowSettings{});
  TypedAdviceRead again = ReadTypedAdvice(TinyM5(), "the target is in the lower right");
  ASSERT_TRUE(again.advice.has_value());
  EXPECT_THROW(fresh.Apply(std::move(*again.advice)), std::invalid_argument);
}

TEST(Agent, AGoldReplayLandsOnTheRecordedTarget) {
  const learn::Split dev = learn::LoadSplit(testing::DataDir(), "dev");
  const GoldReplay g = ReplayGoldMove(dev.examples[0], "dev");
  EXPECT_LT(g.rest_error, 0.25);
  EXPECT_EQ(g.record.physics.grasped_block, dev.examples[0].moved_block);
  EXPECT_TRUE(g.record.source.advice.empty());
}

TEST(WholeTasks, TheLoaderKeepsEachTasksStatesAndMoves) {
  const learn::Split test = learn::LoadSplit(testing::DataDir(), "test");
  ASSERT_EQ(test.tasks.size(), 8u);
  for (const learn::Task& t : test.tasks) {
    ASSERT_EQ(t.states.size(), 11u) << t.name;
    ASSERT_EQ(t.moves.size(), 10u) << t.name;
    for (const auto& m : t.moves) {
      ASSERT_EQ(m.end - m.begin, 9) << t.name;
      const learn::Example& ex = test.examples[static_cast<size_t>(m.begin)];
      EXPECT_EQ(ex.task, t.name);
      EXPECT_EQ(ex.moved_block, m.moved_block);
      EXPECT_EQ((ex.source - t.states[static_cast<size_t>(m.start)].xyz.col(m.moved_block)).norm(), 0.0);
      EXPECT_EQ((ex.target - t.states[static_cast<size_t>(m.finish)].xyz.col(m.moved_block)).norm(), 0.0);
    }
  }
}

TEST(WholeTasks, GoldMovesInOneSimulatorEndOnTheRecordedFinalState) {
  const learn::Split dev = learn::LoadSplit(testing::DataDir(), "dev");
  const TaskRun run = RunTask(dev, 0, TaskMover{});
  ASSERT_EQ(run.moves.size(), 10u);
  ASSERT_EQ(run.states.size(), 11u);
  EXPECT_LT(run.FinalDriftMax(), 0.25);
  for (const auto& m : run.moves) {
    EXPECT_EQ(m.record.physics.grasped_block, m.record.gold->block) << m.record.name;
    EXPECT_LT(m.record.PlacementErrorVsGold(), 0.25) << m.record.name;
  }
  // The board is carried over: each move starts where the previous one left the blocks.
  EXPECT_NE(sim::HashState(run.states[0]), sim::HashState(run.states[10]));
  const TaskSummary s = SummarizeTasks({run});
  EXPECT_EQ(s.runs_within_0_25, 1);
  EXPECT_EQ(s.drift_mean_by_move.size(), 10u);
  EXPECT_THROW(RunTask(dev, 4, TaskMover{}), std::invalid_argument);
}

TEST(WholeTasks, AModelsMovesChangeTheBoardTheNextInstructionIsReadOn) {
  const learn::Split dev = learn::LoadSplit(testing::DataDir(), "dev");
  TaskMover mover;
  mover.models = &TinyM5();
  mover.protocol = Protocol::kRestrictive;
  mover.instruction_set = 3;
  const TaskRun run = RunTask(dev, 1, mover);
  ASSERT_EQ(run.moves.size(), 10u);
  const learn::Task& task = dev.tasks[1];
  for (size_t m = 0; m < run.moves.size(); ++m) {
    const MoveRecord& r = run.moves[m].record;
    EXPECT_EQ(r.instruction, dev.examples[static_cast<size_t>(task.moves[m].begin + 3)].instruction);
    // The gold source is where the recorded block is now, on the board the model left.
    EXPECT_LT((r.gold->source - FromSim(run.states[m].blocks[static_cast<size_t>(r.gold->block)].position)).norm(), 1e-12);
    EXPECT_EQ((r.gold->target - task.states[static_cast<size_t>(task.moves[m].finish)].xyz.col(r.gold->block)).norm(), 0.0);
  }
  // A one-epoch model misplaces blocks: the board drifts from the recorded one.
  EXPECT_GT(run.FinalDriftMax(), 0.25);
  mover.instruction_set = 9;
  EXPECT_THROW(RunTask(dev, 1, mover), std::invalid_argument);
}

}  // namespace test_agent
}  // namespace blocks::agent
