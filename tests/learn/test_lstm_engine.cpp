// The single-sequence inference engine against the packed training LSTM, and across thread counts.
#include <gtest/gtest.h>

#include <thread>

#include "blocks/learn/baseline.h"
#include "blocks/learn/lstm_engine.h"

namespace blocks::learn {
namespace test_lstm_engine {

struct Fixture {
  LstmParams<float> lstm;
  MatF word_gates;  // (4H, V)
  std::vector<std::vector<int>> sequences;
};

Fixture MakeFixture(int hidden, int vocab, unsigned seed) {
  Fixture f;
  Rng rng(seed);
  f.lstm.Resize(8, hidden);
  f.lstm.InitUniform(&rng);
  MatF table(8, vocab);
  FillUniform(&table, -1, 1, &rng);
  f.word_gates = f.lstm.wx * table;
  f.word_gates.colwise() += f.lstm.b.col(0);
  for (int len : {1, 2, 7, 31})
    for (int k = 0; k < 3; ++k) {
      std::vector<int> s;
      for (int t = 0; t < len; ++t) s.push_back(static_cast<int>(rng.Next() % static_cast<std::uint64_t>(vocab)));
      f.sequences.push_back(s);
    }
  return f;
}

// The reference: the packed LSTM the training loop uses, one sequence at a time.
VecF Reference(const Fixture& f, const std::vector<int>& ids) {
  std::vector<int> order, packed;
  const PackedLayout layout = PackSequences({ids}, &order, &packed);
  MatF gates(f.word_gates.rows(), layout.total);
  for (size_t i = 0; i < packed.size(); ++i) gates.col(static_cast<Eigen::Index>(i)) = f.word_gates.col(packed[i]);
  LstmCache<float> cache;
  LstmForwardProjected(f.lstm, std::move(gates), layout, &cache);
  MatF last;
  GatherLastHidden(cache, order, {ids}, &last);
  return last.col(0);
}

TEST(LstmEngine, MatchesThePackedLstmAndIsBitIdenticalAcrossThreadCounts) {
  for (const int hidden : {1, 5, 64, 256}) {
    const Fixture f = MakeFixture(hidden, 13, 3 + static_cast<unsigned>(hidden));
    LstmEngine one(f.lstm, f.word_gates, 1), two(f.lstm, f.word_gates, 2);
    EXPECT_EQ(two.threads(), hidden >= 2 ? 2 : 1);
    for (const auto& s : f.sequences) {
      const VecF a = one.LastHidden(s), b = two.LastHidden(s), ref = Reference(f, s);
      ASSERT_EQ(a.size(), hidden);
      // Float tolerance: the only difference from the reference is the GEMV's row blocking.
      Eigen::Index worst = 0;
      const float diff = (a - ref).cwiseAbs().maxCoeff(&worst);
      EXPECT_LT(diff, 1e-5f) << "H " << hidden << " length " << s.size() << " unit " << worst << ": engine "
                             << a(worst) << " vs packed " << ref(worst);
      EXPECT_TRUE((a.array() == b.array()).all()) << "H " << hidden << " length " << s.size();
    }
  }
}

TEST(LstmEngine, ConcurrentCallersTakeTurns) {
  const Fixture f = MakeFixture(64, 11, 9);
  LstmEngine engine(f.lstm, f.word_gates, 2);
  std::vector<VecF> expected;
  for (const auto& s : f.sequences) expected.push_back(engine.LastHidden(s));
  int mismatches = 0;
  auto run = [&](int* bad) {
    for (int rep = 0; rep < 20; ++rep)
      for (size_t i = 0; i < f.sequences.size(); ++i)
        if (!(engine.LastHidden(f.sequences[i]).array() == expected[i].array()).all()) ++*bad;
  };
  int other = 0;
  std::thread t(run, &other);
  run(&mismatches);
  t.join();
  EXPECT_EQ(mismatches + other, 0);
}

TEST(LstmEngine, RejectsEmptySequencesAndOutOfRangeIds) {
  const Fixture f = MakeFixture(8, 5, 2);
  LstmEngine engine(f.lstm, f.word_gates, 2);
  EXPECT_ANY_THROW(engine.LastHidden({}));
  EXPECT_ANY_THROW(engine.LastHidden({1, 5}));
  EXPECT_ANY_THROW(engine.LastHidden({-1}));
  EXPECT_EQ(engine.LastHidden({1, 4}).size(), 8);  // still usable after a rejected call
}

TEST(LstmEngine, PredictorSingleInstructionMatchesTheBatchForAnyThreadCount) {
  BaselineModel m;
  m.vocabulary = Vocabulary::FromWords({Vocabulary::kUnknownWord, "move", "the", "block", "left", "of", "stack"});
  m.config.vocab = m.vocabulary.size();
  m.config.embed = 8;
  m.config.hidden = 32;
  m.config.board_features = 4;
  Rng rng(5);
  m.params.Init(m.config, &rng);
  Example ex;
  ex.world.num_blocks = 3;
  ex.world.xyz.leftCols(3) << 0.1, -0.3, 0.5, 0.0762, 0.0762, 0.2286, 0.2, 0.4, -0.6;
  ex.instruction = "Move the block left of the stack";
  ex.source.setZero();
  ex.target.setZero();
  const BaselinePredictor p1(m, 1), p2(m, 2);
  const Eigen::Vector3d a = p1.Predict(ex.world, ex.instruction), b = p2.Predict(ex.world, ex.instruction);
  const Eigen::Vector3d batched = p1.Predict(std::vector<const Example*>{&ex, &ex}).col(0);
  EXPECT_EQ(a, b);
  EXPECT_LT((a - batched).cwiseAbs().maxCoeff(), 1e-5) << a.transpose() << " vs " << batched.transpose();
  EXPECT_THROW(BaselinePredictor(m, 0), std::invalid_argument);
}

}  // namespace test_lstm_engine
}  // namespace blocks::learn
