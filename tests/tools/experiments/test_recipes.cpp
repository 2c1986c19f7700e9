// The recipe registry (tools/experiments/recipes.h): every family at each scale, and the
// command line's recipes the same bytes as the options they stand for.
#include <gtest/gtest.h>

#include <filesystem>
#include <string>

#include "blocks/learn/train.h"
#include "cli_run.h"
#include "data_dir.h"
#include "experiments/recipes.h"

namespace test_recipes {

namespace fs = std::filesystem;
using blocks::tools::Family;
using blocks::tools::GroundingFamily;
using blocks::tools::Recipe;
using blocks::tools::Scale;

TEST(Recipes, EveryFamilyHasItsTableRecipe) {
  const blocks::tools::RecipeInputs in{3, 2, 0, "g.blkm", "m2-seed3"};
  struct Expected {
    Family family;
    const char* name;
    int epochs;
    int board_features;
    blocks::learn::AdviceProtocol protocol;
  };
  using P = blocks::learn::AdviceProtocol;
  for (const Expected& e : {Expected{Family::kM2, "M2", 60, 0, P::kNone}, Expected{Family::kM2Board, "M2-board", 60, 32, P::kNone},
                            Expected{Family::kAuto, "auto", 30, 64, P::kNone}, Expected{Family::kM4, "M4", 20, 0, P::kM4},
                            Expected{Family::kM5, "M5", 20, 0, P::kM5}, Expected{Family::kM5Board, "M5-board", 30, 32, P::kM5},
                            Expected{Family::kM6, "M6", 30, 0, P::kM6}, Expected{Family::kM9, "M9", 60, 0, P::kM5},
                            Expected{Family::kM9Board, "M9-board", 60, 32, P::kM5}}) {
    const blocks::tools::PairRecipe r = Recipe(e.family, Scale::kPaper, in);
    SCOPED_TRACE(e.name);
    EXPECT_EQ(r.config.name, e.name);
    EXPECT_EQ(r.config.epochs, e.epochs);
    EXPECT_EQ(r.config.model.board_features, e.board_features);
    EXPECT_EQ(r.protocol, e.protocol);
    EXPECT_EQ(r.config.seed, 3u);
    EXPECT_EQ(r.config.threads, 2);
    EXPECT_EQ(r.grounding.empty(), e.protocol == P::kNone || e.protocol == P::kM4);
    EXPECT_EQ(r.init_dir.empty(), e.family != Family::kM6);
    EXPECT_EQ(r.config.centred_squares, e.family == Family::kM9 || e.family == Family::kM9Board);
    EXPECT_EQ(Recipe(e.family, Scale::kSmoke, in).config.epochs, 1);
    EXPECT_EQ(Recipe(e.family, Scale::kPaper, {3, 2, 7, {}, {}}).config.epochs, 7) << "--epochs instead of the recipe's";
  }
  // The faithful M2 (Bisk's padding, ½ squared error) at the paper's scale; the demo's quick one keeps the masked defaults.
  EXPECT_EQ(Recipe(Family::kM2, Scale::kPaper, in).config.model.absent_slots, blocks::learn::AbsentSlots::kBiskPadding);
  EXPECT_EQ(Recipe(Family::kM2, Scale::kQuick, in).config.model.absent_slots, blocks::learn::AbsentSlots::kMasked);
  EXPECT_EQ(Recipe(Family::kM2, Scale::kQuick, in).config.epochs, 40);
  EXPECT_TRUE(Recipe(Family::kM6, Scale::kPaper, in).config.advise_when_wrong);
  EXPECT_EQ(blocks::tools::GroundingRecipe(GroundingFamily::kSquares, Scale::kPaper).steps, 600000);
  EXPECT_EQ(blocks::tools::GroundingRecipe(GroundingFamily::kQuadrants, Scale::kQuick).steps, 6000);
  EXPECT_EQ(blocks::tools::GroundingRecipe(GroundingFamily::kCorrective, Scale::kPaper, 123).steps, 123);
  EXPECT_EQ(blocks::tools::RegionsRecipe(Scale::kPaper, 2, 1).epochs, 60);
}

// `train grounding --recipe quadrants --scale smoke` writes the bytes of the options it stands
// for, and refuses an option of its own recipe beside it.
TEST(Recipes, TheCommandLinesRecipeIsTheOptionsItStandsFor) {
  const fs::path dir = blocks::testing::FreshTemp("blocks_recipes_", "grounding");
  const auto a = blocks::testing::Blocks("train grounding --recipe quadrants --scale smoke --eval-points 200 --out " +
                                         (dir / "recipe").string());
  ASSERT_EQ(a.code, 0) << a.output;
  const auto b = blocks::testing::Blocks("train grounding --kind restrictive --steps 500 --coordinate-scale 200 --final-lr 0.01 "
                                         "--eval-points 200 --out " + (dir / "flags").string());
  ASSERT_EQ(b.code, 0) << b.output;
  EXPECT_EQ(blocks::testing::RunShell("cmp " + (dir / "recipe/restrictive.blkm").string() + " " +
                                      (dir / "flags/restrictive.blkm").string()).code, 0);
  const auto both = blocks::testing::Blocks("train grounding --recipe squares --embed 32 --out " + (dir / "x").string());
  EXPECT_EQ(both.code, 2) << both.output;
  EXPECT_NE(both.output.find("--embed excludes --recipe"), std::string::npos) << both.output;
  EXPECT_FALSE(fs::exists(dir / "x"));
  const auto scale = blocks::testing::Blocks("train grounding --scale quick --out " + (dir / "x").string());
  EXPECT_EQ(scale.code, 2) << scale.output;
  EXPECT_NE(scale.output.find("--scale requires --recipe"), std::string::npos) << scale.output;
  fs::remove_all(dir);
}

// `train recipe` trains a family's pair as the registry has it: the same bytes as `train baseline`
// with the options the recipe stands for; a family's missing or foreign input is refused naming it.
TEST(Recipes, TrainRecipeIsTheRegistrysPair) {
  const fs::path dir = blocks::testing::FreshTemp("blocks_recipes_", "pair");
  const std::string data = " --data " + blocks::testing::DataDir().string();
  const auto a = blocks::testing::Blocks("train recipe --family m2 --scale smoke --out " + (dir / "recipe").string() + data);
  ASSERT_EQ(a.code, 0) << a.output;
  const auto b = blocks::testing::Blocks("train baseline --epochs 1 --threads 2 --out " + (dir / "flags").string() + data);
  ASSERT_EQ(b.code, 0) << b.output;
  for (const char* f : {"source.blkm", "target.blkm"})
    EXPECT_EQ(blocks::testing::RunShell("cmp " + (dir / "recipe" / f).string() + " " + (dir / "flags" / f).string()).code, 0) << f;
  const auto no_grounding = blocks::testing::Blocks("train recipe --family m5 --scale smoke --out " + (dir / "m5").string() + data);
  EXPECT_EQ(no_grounding.code, 2) << no_grounding.output;
  EXPECT_NE(no_grounding.output.find("M5 needs --grounding FILE"), std::string::npos) << no_grounding.output;
  const auto foreign = blocks::testing::Blocks("train recipe --family m2 --grounding g.blkm --out " + (dir / "x").string() + data);
  EXPECT_EQ(foreign.code, 2) << foreign.output;
  EXPECT_NE(foreign.output.find("--grounding: family m2 reads no grounding model"), std::string::npos) << foreign.output;
  const auto unknown = blocks::testing::Blocks("train recipe --family m3 --out " + (dir / "x").string());
  EXPECT_EQ(unknown.code, 2) << unknown.output;
  EXPECT_FALSE(fs::exists(dir / "x"));
  fs::remove_all(dir);
}

}  // namespace test_recipes
