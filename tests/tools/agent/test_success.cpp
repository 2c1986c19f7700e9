// The success of a move, defined once (agent/success.h): the gold block moved and at rest within 1
// block length of the gold target; the rates over moves with their intervals, and a summary's.
#include <gtest/gtest.h>

#include "blocks/agent/episode.h"
#include "blocks/agent/success.h"
#include "blocks/learn/metric.h"

namespace test_success {

using blocks::agent::MoveRecord;

// A record of task `task`'s move `move` whose block `grasped` came to rest `off` block lengths from the gold target.
MoveRecord Record(int index, const std::string& task, int move, int grasped, double off) {
  MoveRecord r;
  r.name = "dev " + std::to_string(index);
  r.index = index;
  r.task = task;
  r.move = move;
  r.gold = blocks::agent::GoldMove{Eigen::Vector3d(0.1, 0.0762, 0.1), Eigen::Vector3d(0.3, 0.0762, -0.2), 4};
  r.physics.grasped_block = grasped;
  r.physics.rest = r.gold->target + Eigen::Vector3d(off * blocks::learn::kBlockSide, 0, 0);
  return r;
}

TEST(Success, TheRightBlockWithinOneBlockLengthOfTheGoldTarget) {
  EXPECT_TRUE(blocks::agent::Succeeded(Record(0, "t", 0, 4, 0.2)));
  EXPECT_TRUE(blocks::agent::Succeeded(Record(0, "t", 0, 4, 0.999)));
  EXPECT_FALSE(blocks::agent::Succeeded(Record(0, "t", 0, 4, 1.01))) << "the right block, too far";
  EXPECT_FALSE(blocks::agent::Succeeded(Record(0, "t", 0, 3, 0.2))) << "another block put down at the gold target";
  EXPECT_TRUE(blocks::agent::RightBlock(Record(0, "t", 0, 4, 5)));
  EXPECT_FALSE(blocks::agent::RightBlock(Record(0, "t", 0, 3, 0)));
  MoveRecord no_gold = Record(0, "t", 0, 4, 0);
  no_gold.gold.reset();
  EXPECT_THROW(blocks::agent::Succeeded(no_gold), std::logic_error);
}

TEST(Success, RatesResampleMovesAndTheSummaryReportsThem) {
  // Two moves of three instructions: one all succeeding, one with the wrong block each time.
  std::vector<MoveRecord> records;
  for (int i = 0; i < 3; ++i) records.push_back(Record(i, "a", 0, 4, 0.1));
  for (int i = 3; i < 6; ++i) records.push_back(Record(i, "a", 1, 2, 0.1));
  const blocks::learn::Clusters c = blocks::agent::MoveClustersOf(records);
  ASSERT_EQ(c, (blocks::learn::Clusters{{0, 3}, {3, 6}}));
  const auto points = blocks::agent::SuccessPoints(records);
  EXPECT_EQ(points, (std::vector<double>{100, 100, 100, 0, 0, 0}));
  const blocks::agent::RateEstimate r = blocks::agent::EstimateRate(points, c);
  EXPECT_EQ(r.count, 3);
  EXPECT_EQ(r.n, 6);
  EXPECT_DOUBLE_EQ(r.percent, 50);
  // Resampling the two moves: 0, 50 or 100 per draw; the interval spans them.
  EXPECT_DOUBLE_EQ(r.ci95.lo, 0);
  EXPECT_DOUBLE_EQ(r.ci95.hi, 100);
  // The summary, records in any order.
  std::swap(records[0], records[5]);
  const blocks::agent::RunSummary s = blocks::agent::Summarize(records);
  EXPECT_EQ(s.success.count, 3);
  EXPECT_DOUBLE_EQ(s.success.percent, 50);
  EXPECT_EQ(s.right_block.count, s.grasped_gold_block);
  const nlohmann::json j = blocks::agent::ToJson(s);
  EXPECT_EQ(j["success"]["count"], 3);
  EXPECT_EQ(j["success"]["ci95"], nlohmann::json::array({0.0, 100.0}));
  EXPECT_EQ(blocks::agent::ToJson(records[1])["physics"]["success"], true);
  EXPECT_EQ(blocks::agent::ToJson(records[3])["physics"]["right_block"], false);
}

}  // namespace test_success
