// Predictions files (the format `blocks score` reads), as a hostile user would write them, and the
// environment the Python bindings step: its records are the episode layer's own.
#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <fstream>

#include "data_dir.h"
#include "blocks/agent/convert.h"
#include "blocks/agent/environment.h"
#include "blocks/learn/json_strict.h"
#include "blocks/agent/predictions.h"
#include "blocks/agent/task.h"
#include "temp_dir.h"

namespace blocks::agent {
namespace test_predictions {

namespace fs = std::filesystem;

const learn::Split& Dev() {
  static const learn::Split split = learn::LoadSplit(testing::DataDir(), "dev");
  return split;
}

fs::path WriteFile(const std::string& name, const std::string& text) {
  const fs::path p = blocks::testing::FreshTemp("blocks_pred_", name);
  std::ofstream(p, std::ios::binary) << text;
  return p;
}

// Every dev instruction predicted at its gold points, except where `edit` changes a line.
std::string GoldLines(const std::function<std::string(int, const std::string&)>& edit = nullptr) {
  std::string all;
  for (size_t i = 0; i < Dev().examples.size(); ++i) {
    const auto& ex = Dev().examples[i];
    const std::string line = PredictionLine("dev", static_cast<int>(i), ex.source, ex.target, std::nullopt);
    all += edit ? edit(static_cast<int>(i), line) : line;
  }
  return all;
}

std::string ErrorOf(const std::string& text, bool allow_partial = false) {
  try {
    ReadPredictions(WriteFile("case.jsonl", text), Dev(), allow_partial);
  } catch (const std::exception& e) {
    return e.what();
  }
  return "";
}

TEST(Predictions, GoldPointsScoreZeroAndRoundTripToTheBit) {
  const PredictionSet set = ReadPredictions(WriteFile("gold.jsonl", GoldLines()), Dev(), false);
  EXPECT_EQ(set.Count(), 360);
  const PredictionScore s = ScorePredictions(set, Dev());
  EXPECT_EQ(s.source.mean, 0.0);
  EXPECT_EQ(s.target.mean, 0.0);
  // Awkward doubles survive the text: the file holds the shortest form that reads back exactly.
  const Eigen::Vector3d odd(0.1 + 0.2, 1.0 / 3.0, -std::nextafter(0.7, 1.0));
  const std::string line = PredictionLine("dev", 0, odd, odd, odd);
  const PredictionSet one = ReadPredictions(WriteFile("odd.jsonl", line), Dev(), true);
  EXPECT_EQ(one.by_index[0]->source, odd);
  EXPECT_EQ(*one.by_index[0]->grasp, odd);
}

TEST(Predictions, EveryBadLineIsRefusedNamingItsLine) {
  auto at = [](int bad, const std::string& replacement) {
    return GoldLines([&](int i, const std::string& line) { return i == bad ? replacement : line; });
  };
  const struct {
    std::string text, expected;
  } cases[] = {
      {at(3, "{\"split\": \"dev\", \"index\": 3, \"source\": [0, 0.07, 0], \"target\": [0, 0.07\n"), ":4: not a JSON line"},
      {at(3, "{\"split\": \"dev\", \"index\": 3, \"index\": 4, \"source\": [0, 0.07, 0], \"target\": [0, 0.07, 0]}\n"),
       ":4: not a JSON line: the key \"index\" is given twice"},
      {at(3, "{\"split\": \"dev\", \"index\": 3, \"source\": [0, 0.07, 0], \"target\": [0, 0.07, 0], \"targte\": 1}\n"),
       ":4: unknown field \"targte\""},
      {at(3, "{\"split\": \"test\", \"index\": 3, \"source\": [0, 0.07, 0], \"target\": [0, 0.07, 0]}\n"),
       ":4: a prediction for split \"test\", not for dev"},
      {at(3, "{\"split\": \"dev\", \"index\": 360, \"source\": [0, 0.07, 0], \"target\": [0, 0.07, 0]}\n"),
       ":4: index 360 outside the dev split (0..359)"},
      {at(3, "{\"split\": \"dev\", \"index\": 2, \"source\": [0, 0.07, 0], \"target\": [0, 0.07, 0]}\n"),
       ":4: index 2 is predicted twice (first on line 3)"},
      {at(3, "{\"split\": \"dev\", \"index\": 3.5, \"source\": [0, 0.07, 0], \"target\": [0, 0.07, 0]}\n"),
       ":4: \"index\" is 3.5, not a whole number"},
      {at(3, "{\"split\": \"dev\", \"index\": 3, \"source\": [NaN, 0.07, 0], \"target\": [0, 0.07, 0]}\n"), ":4: not a JSON line"},
      {at(3, "{\"split\": \"dev\", \"index\": 3, \"source\": [null, 0.07, 0], \"target\": [0, 0.07, 0]}\n"),
       ":4: \"source\"[0] is null, not a number"},
      {at(3, "{\"split\": \"dev\", \"index\": 3, \"source\": [1e999, 0.07, 0], \"target\": [0, 0.07, 0]}\n"),
       ":4: not a JSON line: [json.exception.out_of_range.406] number overflow parsing '1e999'"},
      {at(3, "{\"split\": \"dev\", \"index\": 3, \"source\": [0, 0.07, 0], \"target\": [1e308, 0.07, 0]}\n"),
       "is not a coordinate on the table"},
      {at(3, "{\"split\": \"dev\", \"index\": 3, \"source\": [0, 0.07], \"target\": [0, 0.07, 0]}\n"),
       ":4: \"source\" must be [x, y, z]"},
      {at(3, "{\"split\": \"dev\", \"index\": 3, \"target\": [0, 0.07, 0]}\n"), ":4: no \"source\" field"},
      {at(3, "[1, 2, 3]\n"), ":4: not a JSON object"},
      // Cut at a line boundary: 359 lines, the missing ones named.
      {at(359, ""), "1 of 360 dev instructions have no prediction (first: 359)"},
      {GoldLines().substr(0, GoldLines().size() - 1), ":360: the file ends without a newline"},
      {"", "360 of 360 dev instructions have no prediction (first: 0, 1, 2, 3, 4, ...)"},
      // Found by a hostile pass: nesting too deep to print crashed the message; a NUL hid trailing garbage.
      {at(3, "{\"split\": \"dev\", \"index\": 3, \"source\": " + std::string(100000, '[') + std::string(100000, ']') +
                 ", \"target\": [0, 0.07, 0]}\n"),
       ":4: \"source\" must be [x, y, z] (three numbers, metres), not an array of 1 values"},
      {at(3, std::string("{\"split\": \"dev\", \"index\": 3, \"source\": [0, 0.07, 0], \"target\": [0, 0.07, 0]}") + '\0' +
                 " garbage {{\n"),
       ":4: a NUL byte at column 77"},
      {at(3, "{\"split\": \"dev\", \"index\": 3.0, \"source\": [0, 0.07, 0], \"target\": [0, 0.07, 0]}\n"),
       ":4: \"index\" is 3.0, not a whole number (write it without a decimal point)"},
      {at(3, "{\"split\": \"dev\", \"index\": 18446744073709551621, \"source\": [0, 0.07, 0], \"target\": [0, 0.07, 0]}\n"),
       ":4: index 1.8446744073709552e+19 outside the dev split (0..359)"},
  };
  for (const auto& c : cases) {
    const std::string e = ErrorOf(c.text);
    EXPECT_NE(e.find(c.expected), std::string::npos) << "expected \"" << c.expected << "\", got \"" << e << "\"";
  }
  EXPECT_NE(ErrorOf("\n\n", true).find("no predictions"), std::string::npos);
  try {
    ReadPredictions(fs::temp_directory_path(), Dev(), true);
    ADD_FAILURE() << "a directory was read";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("is a directory"), std::string::npos) << e.what();
  }
  EXPECT_NE(ErrorOf("x", true).find("ends without a newline"), std::string::npos);
}

TEST(Predictions, APartialFileIsScoredOnlyWhenAllowedAndOffBoardPointsAreCountedNotDropped) {
  const std::string text = GoldLines([](int i, const std::string& line) {
    if (i % 2 == 1) return std::string();
    if (i == 4) return std::string("{\"split\": \"dev\", \"index\": 4, \"source\": [5, 0.07, 0], \"target\": [0, -2, 0]}\n");
    return line;
  });
  EXPECT_NE(ErrorOf(text).find("180 of 360 dev instructions have no prediction (first: 1, 3, 5, 7, 9, ...)"), std::string::npos);
  const PredictionSet set = ReadPredictions(WriteFile("half.jsonl", text), Dev(), true);
  EXPECT_EQ(set.Count(), 180);
  const PredictionScore s = ScorePredictions(set, Dev());
  ASSERT_EQ(s.indices.size(), 180u);
  EXPECT_EQ(s.source_off_board, std::vector<int>{4});
  EXPECT_EQ(s.target_off_board, std::vector<int>{4});
  EXPECT_NEAR(s.source_errors[2], learn::BlockDistance({5, 0.07, 0}, Dev().examples[4].source), 1e-12);
  EXPECT_GT(s.source.mean, 0.0);
}

TEST(JsonStrict, DuplicateKeysAreRefusedAtEveryDepthAndSiblingsMayShareKeys) {
  EXPECT_NO_THROW(learn::ParseJsonStrict(R"({"a": {"x": 1}, "b": {"x": 2}, "c": [{"x": 1}, {"x": 2}]})"));
  EXPECT_THROW(learn::ParseJsonStrict(R"({"a": 1, "a": 2})"), std::runtime_error);
  EXPECT_THROW(learn::ParseJsonStrict(R"({"a": [{"x": 1, "y": 2, "x": 3}]})"), std::runtime_error);
  EXPECT_THROW(learn::ParseJsonStrict(R"({"a": 1)"), std::runtime_error);
}

TEST(WorldFromPoints, ABoardOffTheTableOrWithNaNIsRefusedNamingTheBlock) {
  EXPECT_EQ(WorldFromPoints({{0, 0.0762, 0}, {0.3, 0.0762, 0}}).num_blocks, 2);
  const std::pair<std::vector<Eigen::Vector3d>, std::string> bad[] = {
      {{}, "1..20 blocks, not 0"},
      {std::vector<Eigen::Vector3d>(21, Eigen::Vector3d(0, 0.0762, 0)), "not 21"},
      {{{0, 0.0762, 0}, {std::nan(""), 0.0762, 0}}, "block 1 at (nan"},
      {{{0, 0.0762, 0}, {0, 0.0762, 5}}, "block 1 at (0, 0.0762, 5) is not on the table"},
      {{{0, 0.0, 0}}, "block 0 at (0, 0, 0)"},
  };
  for (const auto& [points, expected] : bad) {
    try {
      WorldFromPoints(points);
      ADD_FAILURE() << "accepted; expected " << expected;
    } catch (const std::invalid_argument& e) {
      EXPECT_NE(std::string(e.what()).find(expected), std::string::npos) << e.what();
    }
  }
}

TEST(Environment, AOneMoveEpisodeRecordsWhatRunEpisodeRecords) {
  Environment env(Dev(), {});
  EXPECT_THROW(env.Step(GoldPlan(Dev().examples[0])), std::logic_error);
  EXPECT_THROW(env.Reset(360), std::invalid_argument);
  const EnvObservation o = env.Reset(37);
  const learn::Example& ex = Dev().examples[37];
  EXPECT_EQ(o.instruction, ex.instruction);
  EXPECT_EQ(o.board.xyz, ex.world.xyz);
  const MovePlan plan = PointPlan({0.1, 0.0762, -0.2}, {0.4, 0.0762, 0.3});
  const EnvStep s = env.Step(plan, "some/models");
  MoveContext c = ContextOf(ex, "dev", 37);
  c.models = "some/models";
  EpisodeResult e = RunEpisode(ex.world, plan, c);
  nlohmann::json a = ToJson(s.record), b = ToJson(e.record);
  a["physics"].erase("wall_seconds");
  b["physics"].erase("wall_seconds");
  EXPECT_EQ(a, b);
  EXPECT_EQ(s.reward, -e.record.PlacementErrorVsGold());
  EXPECT_TRUE(s.terminated);
  EXPECT_THROW(env.Step(plan), std::logic_error);
}

TEST(Environment, AWholeTaskOfGoldMovesEndsWhereRunTaskEnds) {
  const TaskRun run = RunTask(Dev(), 2, TaskMover{});
  Environment env(Dev(), {.whole_task = true, .instruction_set = 4});
  env.Reset(2);
  size_t m = 0;
  for (; !env.Terminated(); ++m) {
    ASSERT_LT(m, run.moves.size());
    const learn::Example& ex = env.Current();
    EXPECT_EQ(env.CurrentIndex(), Dev().tasks[2].moves[m].begin + 4);
    const EnvStep s = env.Step(GoldPlan(ex));
    EXPECT_EQ(s.record.physics.rest.x(), run.moves[m].record.physics.rest.x()) << "move " << m;
    EXPECT_EQ(s.record.physics.rest.z(), run.moves[m].record.physics.rest.z()) << "move " << m;
    EXPECT_EQ(s.drift, run.moves[m].drift) << "move " << m;
    EXPECT_EQ(s.observation.board.xyz, WorldFromState(run.states[m + 1]).xyz) << "move " << m;
  }
  EXPECT_EQ(m, run.moves.size());
}

}  // namespace test_predictions
}  // namespace blocks::agent
