// The advice reader on a held-out phrasing set (tests/learn/data/heldout_advice.tsv, written
// before the reader was changed and never trained on): the share of phrasings read right, where
// a region is read right when the grounding model classifies at least 95% of a 20 x 20 grid of
// board points as the expected region does, a correction when it is corrective advice in the
// expected direction, a refusal when the reader refuses; a refusal where a reading was expected
// counts as wrong. The grounding model: $BLOCKS_HELDOUT_GROUNDING (a restrictive.blkm, for
// measuring a real model) or one trained here with the demo's recipe.
#include <gtest/gtest.h>

#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <map>
#include <sstream>

#include "fixture_dir.h"
#include "blocks/learn/advice.h"
#include "blocks/learn/advice_reader.h"
#include "blocks/learn/grounding.h"

namespace blocks::learn {
namespace test_advice_heldout {

struct Phrasing {
  int line = 0;
  std::string text, reading;
};

std::vector<Phrasing> LoadPhrasings() {
  const std::string file = std::string(BLOCKS_SOURCE_DIR) + "/tests/learn/data/heldout_advice.tsv";
  std::ifstream in(file);
  EXPECT_TRUE(in.good()) << file;
  std::vector<Phrasing> out;
  std::string line;
  int n = 0;
  bool header = true;
  while (std::getline(in, line)) {
    ++n;
    if (line.empty() || line[0] == '#') continue;
    if (header) {  // "text<TAB>reading"
      header = false;
      continue;
    }
    const auto tab = line.rfind('\t');
    EXPECT_NE(tab, std::string::npos) << file << ":" << n;
    out.push_back({n, line.substr(0, tab), line.substr(tab + 1)});
  }
  return out;
}

RegionName ParseRegion(const std::string& name) {
  static const std::map<std::string, RegionName> kNames = {
      {"upper left", RegionName::kUpperLeft}, {"upper right", RegionName::kUpperRight}, {"lower left", RegionName::kLowerLeft},
      {"lower right", RegionName::kLowerRight}, {"left", RegionName::kLeft}, {"right", RegionName::kRight},
      {"top", RegionName::kTop}, {"bottom", RegionName::kBottom}};
  const auto it = kNames.find(name);
  if (it == kNames.end()) throw std::invalid_argument("region '" + name + "'");
  return it->second;
}

const GroundingModel& Restrictive() {
  static const GroundingModel m = [] {
    if (const char* f = std::getenv("BLOCKS_HELDOUT_GROUNDING"); f != nullptr && *f) return LoadGroundingModel(f);
    // A shorter run of the demo's recipe (`blocks demo`: 6000 steps), kept between this binary's test processes.
    const auto dir = blocks::testing::CachedFixture("heldout_grounding", [](const std::filesystem::path& d) {
      GroundingTrainConfig tc;
      tc.steps = 3000;
      tc.coordinate_scale = 200;
      tc.final_lr_fraction = 0.01;
      SaveGroundingModel(d / "restrictive.blkm", TrainGrounding(GroundingKind::kRestrictive, tc, nullptr));
    });
    return LoadGroundingModel(dir / "restrictive.blkm");
  }();
  return m;
}

// What the reader makes of a corrective sentence does not depend on the corrective model's
// weights (refusal, direction): a few steps of training give the vocabulary.
const GroundingModel& Corrective() {
  static const GroundingModel m = [] {
    GroundingTrainConfig tc;
    tc.steps = 20;
    return TrainGrounding(GroundingKind::kCorrective, tc, nullptr);
  }();
  return m;
}

struct Outcome {
  bool right = false;
  double points_right = 0;  // share of the probe points (regions)
  std::string got;
};

// How typed advice is read (learn::GroundTypedAdvice, as `episode`, `interactive`, `ground` and
// Python read it): the reader, then the grounding model of the reading's kind.
Outcome Judge(const Phrasing& p) {
  const TypedAdvice a = GroundTypedAdvice(p.text, &Restrictive(), &Corrective());
  Outcome o;
  if (!a.ok()) {
    o.got = "refused: " + a.refusal;
    o.right = p.reading == "refuse";
    return o;
  }
  if (a.reading.kind == ReadingKind::kCorrection) {
    o.got = std::string("correct:") + DirectionWord(*a.reading.direction);
    o.right = o.got == p.reading;
    return o;
  }
  RegionSet expected;
  if (p.reading.rfind("region:", 0) == 0) {
    std::stringstream names(p.reading.substr(7));
    for (std::string name; std::getline(names, name, '|');) expected.parts.push_back(RegionOf(ParseRegion(name)));
  }
  // The grounding model on a grid of cell centres (none on a quadrant border).
  o.points_right = expected.parts.empty() ? 0.0 : RegionAgreement(*a.grounded, expected);
  o.got = "a region read as " + a.reading.Describe() + " (" + std::to_string(100 * o.points_right) + "% of the points as expected)";
  o.right = !expected.parts.empty() && o.points_right >= 0.95;
  return o;
}

TEST(AdviceReader, HeldOutPhrasingsAreReadRight) {
  const auto phrasings = LoadPhrasings();
  ASSERT_GE(phrasings.size(), 100u);
  int right = 0, regions = 0;
  double points = 0;
  for (const auto& p : phrasings) {
    const Outcome o = Judge(p);
    right += o.right;
    if (p.reading.rfind("region:", 0) == 0) {
      ++regions;
      points += o.points_right;
    }
    if (!o.right) std::printf("wrong (line %d): \"%s\": expected %s, got %s\n", p.line, p.text.c_str(), p.reading.c_str(), o.got.c_str());
  }
  const double share = static_cast<double>(right) / static_cast<double>(phrasings.size());
  std::printf("held-out advice: %d / %zu phrasings read right (%.1f%%); regions: %.1f%% of the probe points right over %d phrasings "
              "(refusals count as none)\n",
              right, phrasings.size(), 100 * share, 100 * points / regions, regions);
  EXPECT_GE(share, 0.97);
}

}  // namespace test_advice_heldout
}  // namespace blocks::learn
