// The `blocks` program on bad input: a clear message naming the problem, exit code 2, no crash,
// and no partly written file.
#include <gtest/gtest.h>

#include <sys/wait.h>

#include <signal.h>

#include <array>
#include <cmath>
#include <set>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <regex>
#include <vector>
#include <nlohmann/json.hpp>

#include "cli_run.h"
#include "blocks/learn/model_io.h"
#include "blocks/render/gif.h"
#include "data_dir.h"

namespace test_cli {

namespace fs = std::filesystem;

using blocks::testing::Blocks;
using blocks::testing::CliRun;
using blocks::testing::CountLines;

// The corpus as the program finds it, passed explicitly.
std::string DataFlag() { return " --data " + blocks::testing::DataDir().string(); }

fs::path Temp(const std::string& name) { return blocks::testing::FreshTemp("blocks_cli_", name); }

// PNG files in `dir`, each checked for the PNG signature.
int CountPngs(const fs::path& dir) {
  int pngs = 0;
  for (const auto& e : fs::directory_iterator(dir)) {
    std::ifstream in(e.path(), std::ios::binary);
    char magic[8] = {};
    in.read(magic, 8);
    EXPECT_EQ(std::string(magic + 1, 3), "PNG") << e.path();
    ++pngs;
  }
  return pngs;
}

TEST(Cli, MissingDataDirectoryIsNamed) {
  const CliRun r = Blocks("data stats --data /nonexistent/blocks-data");
  EXPECT_EQ(r.code, 2);
  EXPECT_NE(r.output.find("/nonexistent/blocks-data"), std::string::npos) << r.output;
}

TEST(Cli, ADemoCacheOfAnotherRecipeIsRefusedNotReused) {
  // An earlier version's (here: another seed's) quick baseline in the cache is named, not evaluated
  // as if it were the demo's.
  const fs::path cache = Temp("demo_cache");
  const CliRun t = Blocks("train baseline --out " + (cache / "demo-baseline").string() + " --epochs 1 --seed 7" + DataFlag());
  ASSERT_EQ(t.code, 0) << t.output;
  const CliRun r = Blocks("demo --cache " + cache.string() + " --out " + (cache / "out").string() +
                          " --baseline-epochs 1 --episodes 0" + DataFlag());
  EXPECT_NE(r.code, 0);
  EXPECT_NE(r.output.find((cache / "demo-baseline").string() + " holds models of another recipe"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("\"seed\":7"), std::string::npos) << "both configurations are shown: " << r.output;
  EXPECT_FALSE(fs::exists(cache / "out")) << "nothing was run on the stale models";
  fs::remove_all(cache);
}

TEST(Cli, NumbersAndTrueOrFalseOptionsAreCheckedWithTheValueNamed) {
  const fs::path out = Temp("bad_options");
  const struct {
    const char* args;
    const char* message;
  } cases[] = {// (one epoch each, so that an option let through fails quickly)
               {"train auto --epochs 1 --flip 2", "--flip: 2 not in {true,false}"},  // CLI11 alone takes 2 as true
               {"train auto --epochs 1 --attention yes", "--attention: yes not in {true,false}"},
               {"train baseline --epochs 0", "--epochs: 0 is not a positive number"},
               {"train baseline --epochs 3x", "--epochs: '3x' is not a finite number"},
               {"train baseline --epochs 1 --lr 1e999", "--lr: '1e999' is not a finite number"},
               {"render --split dev --index -1", "--index: -1 is not a number >= 0"}};
  for (const auto& c : cases) {
    const CliRun r = Blocks(std::string(c.args) + " --out " + out.string() + DataFlag());
    EXPECT_EQ(r.code, 2) << c.args;
    EXPECT_NE(r.output.find(c.message), std::string::npos) << c.args << ": " << r.output;
  }
  EXPECT_FALSE(fs::exists(out)) << "nothing is trained or written";
}

TEST(Cli, MissingModelDirectoryIsNamed) {
  const CliRun r = Blocks("eval --models /nonexistent/models --split dev" + DataFlag());
  EXPECT_EQ(r.code, 2);
  EXPECT_NE(r.output.find("/nonexistent/models"), std::string::npos) << r.output;
}

TEST(Cli, RenderRejectsBadSizesAndIndices) {
  const fs::path out = Temp("render");
  CliRun r = Blocks("render --split dev --index 0 --width 0 --out " + out.string() + DataFlag());
  EXPECT_EQ(r.code, 2) << r.output;
  EXPECT_NE(r.output.find("image size"), std::string::npos) << r.output;
  r = Blocks("render --split dev --index 99999 --out " + out.string() + DataFlag());
  EXPECT_EQ(r.code, 2);
  EXPECT_NE(r.output.find("--index 99999"), std::string::npos) << r.output;
  if (fs::exists(out)) {
    for (const auto& e : fs::directory_iterator(out)) ADD_FAILURE() << "left behind: " << e.path();
  }
  fs::remove_all(out);
}

TEST(Cli, MalformedSceneFileNamesTheField) {
  const fs::path f = Temp("scene.json");
  std::ofstream(f) << R"({"format": "blocks-scene-1", "blocks": [{"position": [0, 0.0762, 0], "weight": 2}]})";
  const CliRun r = Blocks("render --scene " + f.string() + " --out " + Temp("scene_out").string());
  EXPECT_EQ(r.code, 2);
  EXPECT_NE(r.output.find("unknown field 'weight'"), std::string::npos) << r.output;
  fs::remove(f);
}

TEST(Cli, GroundingMismatchAndUngroundableAdviceAreReported) {
  const fs::path g1 = Temp("g1"), g2 = Temp("g2"), m5 = Temp("m5");
  ASSERT_EQ(Blocks("train grounding --kind restrictive --steps 800 --coordinate-scale 50 --eval-points 100 --seed 1 --out " + g1.string()).code, 0);
  ASSERT_EQ(Blocks("train grounding --kind restrictive --steps 30 --eval-points 100 --seed 2 --out " + g2.string()).code, 0);
  CliRun r = Blocks("ground --models " + g1.string() + " --advice \"florp wibble\" --point 0.1,0.0762,0.1");
  EXPECT_EQ(r.code, 2) << "not understanding is an error";
  EXPECT_NE(r.output.find("not understood"), std::string::npos) << r.output;
  r = Blocks("ground --models " + g1.string() + " --advice \"in the top left\" --point nan,0,0");
  EXPECT_EQ(r.code, 2);
  EXPECT_NE(r.output.find("--point"), std::string::npos) << r.output;
  ASSERT_EQ(Blocks("train advice --protocol M5 --epochs 1 --grounding " + (g1 / "restrictive.blkm").string() + " --out " +
                   m5.string() + DataFlag())
                .code,
            0);
  EXPECT_EQ(Blocks("eval --split dev --models " + m5.string() + DataFlag()).code, 0);
  // The follow-from-centre ablation moves every advised prediction (the board centre lies on every
  // quadrant's border); it ablates projection only; the margin must fit on the board.
  const fs::path ablation = Temp("ablation.json");
  ASSERT_EQ(Blocks("eval --split dev --follow-from-centre --json " + ablation.string() + " --models " + m5.string() + DataFlag()).code, 0);
  int follow_rows = 0;
  const nlohmann::json ablation_rows = nlohmann::json::parse(std::ifstream(ablation))["rows"];
  for (const auto& row : ablation_rows) {
    if (!row["follow"].get<bool>()) continue;
    ++follow_rows;
    EXPECT_NE(row["model"].get<std::string>().find("+follow-from-centre"), std::string::npos) << row.dump();
    for (const char* side : {"source", "target"})
      EXPECT_EQ(row[side]["moved_by_following"], row[side]["advised"]) << side << ": " << row.dump();
  }
  EXPECT_EQ(follow_rows, 2) << "when wrong, always";
  fs::remove(ablation);
  r = Blocks("eval --split dev --follow-from-centre --follow-style condition --models " + m5.string() + DataFlag());
  EXPECT_EQ(r.code, 2);
  EXPECT_NE(r.output.find("--follow-from-centre"), std::string::npos) << r.output;
  EXPECT_NE(Blocks("eval --split dev --follow-margin 0.9 --models " + m5.string() + DataFlag()).code, 0);
  // A scripted interactive session: instruction, advice, corrective advice (first without a
  // corrective model, then with one), retry, go.
  const fs::path script = Temp("script.txt"), images = Temp("interactive"), gc = Temp("gc");
  std::ofstream(script) << "Move the top left block to the bottom right corner.\nthe target is in the lower right\n"
                           "florp\nmove it down\nretry\ngo\nquit\n";
  r = Blocks("interactive --models " + m5.string() + " --split dev --index 0 --out " + images.string() + DataFlag() + " < " +
             script.string());
  EXPECT_EQ(r.code, 0) << r.output;
  EXPECT_NE(r.output.find("corrective advice needs a corrective grounding model"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("retry: self-generated advice \"The target is in the "), std::string::npos) << r.output;
  size_t predictions = 0;
  for (size_t p = r.output.find("prediction:"); p != std::string::npos; p = r.output.find("prediction:", p + 1)) ++predictions;
  EXPECT_EQ(predictions, 3u) << r.output;
  EXPECT_NE(r.output.find("executed: block"), std::string::npos) << r.output;
  EXPECT_EQ(CountPngs(images), 4) << "prediction, advised, retried, after";
  fs::remove_all(images);
  ASSERT_EQ(Blocks("train grounding --kind corrective --steps 300 --eval-points 100 --seed 1 --out " + gc.string()).code, 0);
  std::ofstream(script) << "Move the top left block to the bottom right corner.\nmove it down\nquit\n";
  r = Blocks("interactive --models " + m5.string() + " --corrective " + (gc / "corrective.blkm").string() +
             " --split dev --index 0 --out " + images.string() + DataFlag() + " < " + script.string());
  EXPECT_EQ(r.code, 0) << r.output;
  const size_t first = r.output.find("prediction:"), second = r.output.find("prediction:", first + 1);
  ASSERT_NE(second, std::string::npos) << r.output;
  EXPECT_NE(r.output.substr(first, 80), r.output.substr(second, 80)) << "the correction moved the target";
  EXPECT_EQ(CountPngs(images), 2) << "prediction, corrected";
  r = Blocks("interactive --models " + m5.string() + " --corrective " + (g1 / "restrictive.blkm").string() +
             " --split dev --index 0 --out " + images.string() + DataFlag() + " < " + script.string());
  EXPECT_EQ(r.code, 2);
  EXPECT_NE(r.output.find("not a corrective grounding model"), std::string::npos) << r.output;
  fs::remove_all(gc);
  fs::remove_all(images);
  fs::remove(script);
  fs::copy_file(g2 / "restrictive.blkm", m5 / "restrictive.blkm", fs::copy_options::overwrite_existing);
  r = Blocks("eval --split dev --models " + m5.string() + DataFlag());
  EXPECT_EQ(r.code, 2);
  EXPECT_NE(r.output.find("does not match"), std::string::npos) << r.output;
  r = Blocks("episode --models " + m5.string() + " --split dev --index 0 --advice \"\" --out " + Temp("ep").string() + DataFlag());
  EXPECT_EQ(r.code, 2) << "mismatch is caught before any episode";
  for (const auto& p : {g1, g2, m5}) fs::remove_all(p);
}

// Regression test of the whole pipeline (prediction, advice, following, physics): episodes of the
// test split given correct quadrant advice about the target end with the block inside that quadrant.
TEST(Cli, EpisodesGivenCorrectAdviceEndInsideTheAdvisedQuadrant) {
  const fs::path g = Temp("follow_g"), m5 = Temp("follow_m5");
  ASSERT_EQ(Blocks("train grounding --kind restrictive --steps 3000 --coordinate-scale 200 --final-lr 0.01 "
                   "--eval-points 100 --seed 3 --out " + g.string()).code, 0);
  ASSERT_EQ(Blocks("train advice --protocol M5 --epochs 1 --grounding " + (g / "restrictive.blkm").string() + " --out " +
                   m5.string() + DataFlag()).code, 0);
  // One held-out paraphrase and one training template per episode.
  const std::array<std::string, 2> forms = {"Somewhere in the ", "The target is in the "};
  int moved = 0, episodes = 0;
  for (const int index : {0, 90, 180, 270, 360, 450, 540, 630}) {
    const fs::path plain = Temp("follow_plain");
    ASSERT_EQ(Blocks("episode --models " + m5.string() + " --split test --index " + std::to_string(index) + " --out " +
                     plain.string() + DataFlag()).code, 0);
    std::ifstream in0(plain / "episode.json");
    const nlohmann::json first = nlohmann::json::parse(in0);
    const double gx = first["gold"]["target"][0], gz = first["gold"]["target"][2];
    const std::string quadrant = std::string(gz >= 0 ? "upper" : "lower") + (gx >= 0 ? " right" : " left");
    for (const auto& form : forms) {
      const fs::path out = Temp("follow_ep");
      const std::string advice = form + quadrant + ".";
      const CliRun r = Blocks("episode --models " + m5.string() + " --split test --index " + std::to_string(index) +
                              " --advice \"" + advice + "\" --out " + out.string() + DataFlag());
      ASSERT_EQ(r.code, 0) << r.output;
      std::ifstream in(out / "episode.json");
      const nlohmann::json rec = nlohmann::json::parse(in);
      ASSERT_EQ(rec["target"]["advice"].size(), 1u) << advice << ": applies to the target";
      EXPECT_TRUE(rec["source"]["advice"].empty()) << advice;
      const double x = rec["physics"]["rest_position"][0], z = rec["physics"]["rest_position"][2];
      EXPECT_TRUE((x >= 0) == (gx >= 0) && (z >= 0) == (gz >= 0))
          << "test " << index << ", \"" << advice << "\": block at rest at x " << x << ", z " << z;
      moved += rec["target"]["advice"][0]["moved"].get<bool>();
      ++episodes;
      fs::remove_all(out);
    }
    fs::remove_all(plain);
  }
  EXPECT_GT(moved, 0) << "a one-epoch network's advised prediction is often outside; following must have acted";
  EXPECT_EQ(episodes, 16);
  // Advice whose words name "the block" reaches the target model when told it is about the target
  // (it used to be routed by its words to the source model). (A training phrasing: this fixture's
  // small grounding model misreads the held-out "The block's region is ...", which the advice
  // reader then refuses, as it must.)
  const fs::path out = Temp("follow_about");
  const CliRun r = Blocks("episode --models " + m5.string() + " --split test --index 90 --advice \"The block is in "
                          "the lower left.\" --advice-about target --out " + out.string() + DataFlag());
  ASSERT_EQ(r.code, 0) << r.output;
  EXPECT_NE(r.output.find("restrictive advice about the target"), std::string::npos) << r.output;
  const nlohmann::json rec = nlohmann::json::parse(std::ifstream(out / "episode.json"));
  EXPECT_EQ(rec["target"]["advice"].size(), 1u);
  EXPECT_TRUE(rec["source"]["advice"].empty());
  EXPECT_TRUE(rec["physics"]["placed_in_advised_region"].get<bool>());
  // --animate adds the move's GIF to the folder and to the record's images.
  const fs::path anim = Temp("follow_anim");
  ASSERT_EQ(Blocks("episode --models " + m5.string() + " --split test --index 90 --animate --size 256 --out " + anim.string() +
                   DataFlag()).code, 0);
  const nlohmann::json arec = nlohmann::json::parse(std::ifstream(anim / "episode.json"));
  EXPECT_EQ(arec["images"].back().get<std::string>(), (anim / "episode.gif").string());
  EXPECT_GT(blocks::render::ReadGif(anim / "episode.gif").frames.size(), 10u);
  fs::remove_all(anim);
  fs::remove_all(out);
  fs::remove_all(g);
  fs::remove_all(m5);
}


// The no-person model end to end: trained by its recipe into files of its own kind, then run by
// eval, episode, simulate and interactive from its directory.
TEST(Cli, TheNoPersonModelTrainsAndRunsInEveryCommand) {
  const fs::path models = Temp("auto_models"), ep = Temp("auto_episode"), sim = Temp("auto_sim"), images = Temp("auto_inter");
  CliRun r = Blocks("train auto --epochs 2 --out " + models.string() + DataFlag());
  ASSERT_EQ(r.code, 0) << r.output;
  for (const char* q : {"source", "target"}) {
    const auto m = blocks::learn::LoadBaselineModel(models / (std::string(q) + ".blkm"));
    EXPECT_EQ(m.name, "auto");
    EXPECT_EQ(m.config.objective, blocks::learn::HeadObjective::kReferenceMixture) << q;
    EXPECT_EQ(m.config.features, blocks::learn::BlockFeatureSet::kRelational) << q;
    EXPECT_EQ(blocks::learn::ReadTensorFile(models / (std::string(q) + ".blkm")).kind, blocks::learn::kAutoModelKind);
  }
  const auto log = nlohmann::json::parse(std::ifstream(models / "train_log.json"));
  EXPECT_EQ(log["source"]["history"].size(), 2u);
  r = Blocks("eval --split dev --models " + models.string() + DataFlag());
  ASSERT_EQ(r.code, 0) << r.output;
  EXPECT_NE(r.output.find("auto ("), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("Tan & Bansal"), std::string::npos) << r.output;
  r = Blocks("episode --models " + models.string() + " --split test --index 5 --size 128 --out " + ep.string() + DataFlag());
  ASSERT_EQ(r.code, 0) << r.output;
  const auto rec = nlohmann::json::parse(std::ifstream(ep / "episode.json"));
  EXPECT_TRUE(rec["physics"]["settled"].get<bool>()) << rec.dump();
  EXPECT_TRUE(rec["source"]["advice"].empty());
  r = Blocks("simulate --split dev --shard 0/20 --models " + models.string() + " --out " + sim.string() + DataFlag());
  ASSERT_EQ(r.code, 0) << r.output;
  EXPECT_EQ(CountLines(sim / "episodes.jsonl"), 18u);
  const fs::path script = Temp("auto_script.txt");
  std::ofstream(script) << "Move the top left block to the bottom right corner.\ngo\nquit\n";
  r = Blocks("interactive --models " + models.string() + " --split dev --index 0 --out " + images.string() + DataFlag() + " < " +
             script.string());
  EXPECT_EQ(r.code, 0) << r.output;
  EXPECT_NE(r.output.find("executed: block"), std::string::npos) << r.output;
  // A baseline-only option is refused by train auto (it has no faithful variant).
  EXPECT_EQ(Blocks("train auto --board-features 0 --epochs 1 --out " + Temp("auto_bad").string() + DataFlag()).code, 2);
  EXPECT_FALSE(fs::exists(Temp("auto_bad") / "source.blkm"));
  for (const auto& d : {models, ep, sim, images, script}) fs::remove_all(d);
}

// `blocks ensemble`: seeds of auto as one model folder that eval, episode and score-style runs take
// as any other; a folder that exists, a member of another kind, a changed member and a hostile
// ensemble.json are refused by name, and no partial folder is left.
TEST(Cli, AnEnsembleOfSeedsIsOneModelFolderAndRefusesWhatCannotBeIt) {
  const fs::path dir = Temp("ensemble");
  fs::create_directories(dir);
  const fs::path a = dir / "a", b = dir / "b", ens = dir / "ens", m2 = dir / "m2";
  for (const auto& [out, seed] : {std::pair{a, "1"}, std::pair{b, "2"}})
    ASSERT_EQ(Blocks("train auto --epochs 1 --seed " + std::string(seed) + " --out " + out.string() + DataFlag()).code, 0);
  CliRun r = Blocks("ensemble --out " + ens.string() + " --members " + a.string() + " " + b.string());
  ASSERT_EQ(r.code, 0) << r.output;
  EXPECT_NE(r.output.find("auto x2, 2 members"), std::string::npos) << r.output;
  const auto spec = nlohmann::json::parse(std::ifstream(ens / "ensemble.json"));
  EXPECT_EQ(spec["readout"], "median");
  ASSERT_EQ(spec["members"].size(), 2u);
  EXPECT_EQ(spec["members"][1]["dir"], "member-2");
  EXPECT_TRUE(fs::exists(ens / "member-2" / "target.blkm"));
  r = Blocks("eval --split dev --models " + ens.string() + " " + a.string() + " --json " + (dir / "e.json").string() + DataFlag());
  ASSERT_EQ(r.code, 0) << r.output;
  EXPECT_NE(r.output.find("auto x2 (ens)"), std::string::npos) << r.output;
  const auto rows = nlohmann::json::parse(std::ifstream(dir / "e.json"))["rows"];
  ASSERT_EQ(rows.size(), 2u);
  EXPECT_NE(rows[0]["source"]["errors"], rows[1]["source"]["errors"]) << "the ensemble is not its first member";
  r = Blocks("episode --models " + ens.string() + " --split dev --index 3 --size 96 --out " + (dir / "ep").string() + DataFlag());
  EXPECT_EQ(r.code, 0) << r.output;
  // Refusals, each naming what is wrong; none leaves a folder behind.
  r = Blocks("ensemble --out " + ens.string() + " --members " + a.string() + " " + b.string());
  EXPECT_EQ(r.code, 2);
  EXPECT_NE(r.output.find("exists"), std::string::npos) << r.output;
  ASSERT_EQ(Blocks("train baseline --epochs 1 --out " + m2.string() + DataFlag()).code, 0);
  r = Blocks("ensemble --out " + (dir / "mixed").string() + " --members " + a.string() + " " + m2.string());
  EXPECT_EQ(r.code, 2);
  EXPECT_NE(r.output.find("pools reference mixtures"), std::string::npos) << r.output;
  EXPECT_FALSE(fs::exists(dir / "mixed"));
  r = Blocks("ensemble --out " + (dir / "one").string() + " --members " + a.string());
  EXPECT_EQ(r.code, 2) << r.output;
  r = Blocks("ensemble --out " + (dir / "twice").string() + " --members " + a.string() + " " + b.string() + " " + a.string() + "/");
  EXPECT_EQ(r.code, 2);
  EXPECT_NE(r.output.find("given twice as a member (members 1 and 3)"), std::string::npos) << r.output;
  // One model under two folders (a copy) is one member, not two; an ensemble is no member, nor an advisor.
  fs::copy(a, dir / "a_copy", fs::copy_options::recursive);
  r = Blocks("ensemble --out " + (dir / "copy").string() + " --members " + a.string() + " " + (dir / "a_copy").string());
  EXPECT_EQ(r.code, 2);
  EXPECT_NE(r.output.find("the same models as ensemble member 1"), std::string::npos) << r.output;
  r = Blocks("ensemble --out " + (dir / "nested").string() + " --members " + ens.string() + " " + b.string());
  EXPECT_EQ(r.code, 2);
  EXPECT_NE(r.output.find("an ensemble folder cannot be a member"), std::string::npos) << r.output;
  r = Blocks("eval --split dev --models " + m2.string() + " --protocol M9 --advisor " + ens.string() + DataFlag());
  EXPECT_EQ(r.code, 2);
  r = Blocks("eval --split dev --models " + ens.string() + " --protocol M5" + DataFlag());
  EXPECT_EQ(r.code, 2);
  EXPECT_NE(r.output.find("needs models trained for advice (auto x2 takes none"), std::string::npos) << r.output;
  // A member whose training did not finish (its log gone) is refused without a flag ensemble does not have.
  fs::copy(b, dir / "b_unfinished", fs::copy_options::recursive);
  fs::remove(dir / "b_unfinished" / "train_log.json");
  r = Blocks("ensemble --out " + (dir / "unfinished").string() + " --members " + a.string() + " " + (dir / "b_unfinished").string());
  EXPECT_EQ(r.code, 2);
  EXPECT_NE(r.output.find("finished trainings only"), std::string::npos) << r.output;
  EXPECT_EQ(r.output.find("--allow-unfinished"), std::string::npos) << r.output;
  // A trailing slash names the same folder; a killed run's temporary folder is never written into.
  r = Blocks("ensemble --out " + (dir / "slash").string() + "/ --members " + a.string() + " " + b.string());
  EXPECT_EQ(r.code, 0) << r.output;
  EXPECT_TRUE(fs::exists(dir / "slash" / "ensemble.json"));
  r = blocks::testing::RunShell("cd " + dir.string() + " && sh -c 'mkdir -p .stale.tmp-$$/junk && exec " + std::string(BLOCKS_BINARY) +
                                " ensemble --out stale --members " + a.string() + " " + b.string() + "'");
  EXPECT_NE(r.code, 0);
  EXPECT_NE(r.output.find("a temporary folder left by an interrupted run"), std::string::npos) << r.output;
  EXPECT_FALSE(fs::exists(dir / "stale"));
  std::vector<fs::path> stale;
  for (const auto& e : fs::directory_iterator(dir))
    if (e.path().filename().string().rfind(".stale.tmp-", 0) == 0) stale.push_back(e.path());
  EXPECT_EQ(stale.size(), 1u) << "the stale folder is left as it was";
  for (const auto& p : stale) fs::remove_all(p);
  for (const auto& e : fs::directory_iterator(dir)) EXPECT_EQ(e.path().filename().string().find(".tmp-"), std::string::npos) << e.path();
  // A member replaced after the folder was written.
  fs::copy_file(b / "source.blkm", ens / "member-1" / "source.blkm", fs::copy_options::overwrite_existing);
  r = Blocks("eval --split dev --models " + ens.string() + DataFlag());
  EXPECT_EQ(r.code, 2);
  EXPECT_NE(r.output.find("member-1/source.blkm: fingerprint"), std::string::npos) << r.output;
  fs::copy_file(a / "source.blkm", ens / "member-1" / "source.blkm", fs::copy_options::overwrite_existing);
  // Hostile or damaged ensemble.json: a member outside the folder, a duplicate key, another version.
  const std::string good = nlohmann::json(spec).dump(2);
  auto with = [&](const std::string& text, const char* says) {
    std::ofstream(ens / "ensemble.json") << text;
    const CliRun bad = Blocks("eval --split dev --models " + ens.string() + DataFlag());
    EXPECT_EQ(bad.code, 2) << says;
    EXPECT_NE(bad.output.find(says), std::string::npos) << bad.output;
  };
  nlohmann::json outside = spec;
  outside["members"][0]["dir"] = "../a";
  with(outside.dump(), "is not a folder name inside");
  with(good.substr(0, good.size() - 2) + ", \"readout\": \"mean\"}", "is given twice");
  nlohmann::json v2 = spec;
  v2["version"] = 2;
  with(v2.dump(), "\"version\" 2");
  with(good.substr(0, good.size() / 2), "ensemble.json");
  std::ofstream(ens / "ensemble.json") << good;
  EXPECT_EQ(Blocks("eval --split dev --models " + ens.string() + DataFlag()).code, 0);
  // A member folder ensemble.json does not list is not ignored without a word: refused by name.
  fs::copy(a, ens / "member-3", fs::copy_options::recursive);
  r = Blocks("eval --split dev --models " + ens.string() + DataFlag());
  EXPECT_EQ(r.code, 2) << r.output;
  EXPECT_NE(r.output.find((ens / "member-3").string() + ": a folder in the ensemble that " + (ens / "ensemble.json").string() +
                          " does not list as a member"),
            std::string::npos)
      << r.output;
  fs::remove_all(ens / "member-3");
  // One ensemble given twice to eval (or a copy of it) is one model, not two seeds of it.
  fs::copy(ens, dir / "ens_copy", fs::copy_options::recursive);
  r = Blocks("eval --split dev --models " + ens.string() + " " + (dir / "ens_copy").string() + DataFlag());
  EXPECT_EQ(r.code, 2) << r.output;
  EXPECT_NE(r.output.find("hold the same models (byte-identical model files)"), std::string::npos) << r.output;
  fs::remove_all(dir);
}

// `eval` prints and writes each figure with its 95% interval over moves and the per-instruction
// errors `compare` pairs; `compare` finds nothing between a model and itself, refuses files of
// other instructions or edited figures; every test read goes on the ledger beside the models.
TEST(Cli, EvalIntervalsCompareAndTheTestLedger) {
  const fs::path dir = Temp("compare");
  fs::create_directories(dir);
  const fs::path s1 = dir / "s1", s2 = dir / "s2", a = dir / "a.json", b = dir / "b.json", both = dir / "both.json";
  for (const auto& [out, seed] : {std::pair{s1, "1"}, std::pair{s2, "2"}})
    ASSERT_EQ(Blocks("train baseline --epochs 1 --seed " + std::string(seed) + " --out " + out.string() + DataFlag()).code, 0);
  CliRun r = Blocks("eval --split dev --models " + s1.string() + " " + s2.string() + " --json " + both.string() + DataFlag());
  ASSERT_EQ(r.code, 0) << r.output;
  EXPECT_TRUE(std::regex_search(r.output, std::regex(R"(M2 \(s1\) +[0-9.]+ \[[0-9.]+, [0-9.]+\] +[0-9.]+ \[)"))) << r.output;
  EXPECT_TRUE(std::regex_search(r.output, std::regex(R"(M2 \(2 seeds, mean\+-sd\) +[0-9.]+\+-[0-9.]+ \[[0-9.]+, [0-9.]+\])"))) << r.output;
  const auto j = nlohmann::json::parse(std::ifstream(both));
  EXPECT_EQ(j["split"], "dev");
  ASSERT_EQ(j["clusters"].size(), 40u);
  EXPECT_EQ(j["clusters"][0], nlohmann::json::array({0, 9}));
  EXPECT_EQ(j["clusters"][39], nlohmann::json::array({351, 360}));
  ASSERT_EQ(j["rows"].size(), 2u);
  for (const auto& row : j["rows"])
    for (const char* q : {"source", "target"}) {
      const auto& side = row[q];
      ASSERT_EQ(side["errors"].size(), 360u) << row.dump();
      std::vector<double> e = side["errors"].get<std::vector<double>>();
      std::sort(e.begin(), e.end());
      EXPECT_DOUBLE_EQ(side["median"].get<double>(), 0.5 * (e[179] + e[180]));
      for (const char* k : {"median", "mean"}) {
        const auto& ci = side[std::string(k) + "_ci95"];
        EXPECT_LE(ci[0].get<double>(), side[k].get<double>()) << q << " " << k;
        EXPECT_LE(side[k].get<double>(), ci[1].get<double>()) << q << " " << k;
      }
    }
  ASSERT_EQ(j["aggregates"].size(), 1u);
  const auto& agg = j["aggregates"][0]["target"]["mean"];
  EXPECT_LE(agg["ci95"][0].get<double>(), agg["mean"].get<double>());
  EXPECT_LE(agg["mean"].get<double>(), agg["ci95"][1].get<double>());
  // A model against itself: no difference; the two seeds' rows of one file against one of them.
  ASSERT_EQ(Blocks("eval --split dev --models " + s1.string() + " --json " + a.string() + DataFlag()).code, 0);
  ASSERT_EQ(Blocks("eval --split dev --models " + s2.string() + " --json " + b.string() + DataFlag()).code, 0);
  const fs::path diff = dir / "diff.json";
  r = Blocks("compare " + a.string() + " " + a.string() + " --json " + diff.string());
  ASSERT_EQ(r.code, 0) << r.output;
  EXPECT_NE(r.output.find("excludes 0 (0 of 4)"), std::string::npos) << r.output;
  const auto d = nlohmann::json::parse(std::ifstream(diff));
  for (const char* q : {"source", "target"})
    for (const char* k : {"median", "mean"}) {
      EXPECT_EQ(d[q][k]["difference"], 0.0);
      EXPECT_EQ(d[q][k]["p"], 1.0);
      EXPECT_FALSE(d[q][k]["excludes_zero"].get<bool>());
    }
  r = Blocks("compare " + both.string() + " " + b.string() + " --model-a M2 --json " + diff.string());
  ASSERT_EQ(r.code, 0) << r.output;
  EXPECT_NE(r.output.find("2 rows, seeds averaged"), std::string::npos) << r.output;
  const auto d2 = nlohmann::json::parse(std::ifstream(diff));
  EXPECT_NEAR(d2["target"]["mean"]["a"].get<double>(), j["aggregates"][0]["target"]["mean"]["mean"].get<double>(), 1e-12);
  EXPECT_EQ(Blocks("compare " + a.string() + " " + b.string() + " --model-b M5").code, 2);
  // Refused: another split (both files named), an edited error, a file without clusters.
  const fs::path t = dir / "t.json", edited = dir / "edited.json";
  ASSERT_EQ(Blocks("eval --split test --models " + s1.string() + " --json " + t.string() + DataFlag()).code, 0);
  r = Blocks("compare " + a.string() + " " + t.string());
  EXPECT_EQ(r.code, 2);
  EXPECT_NE(r.output.find(a.string() + " and " + t.string() + " are of different splits (dev, test)"), std::string::npos) << r.output;
  auto e = nlohmann::json::parse(std::ifstream(a));
  e["rows"][0]["target"]["errors"][5] = e["rows"][0]["target"]["errors"][5].get<double>() + 30;
  std::ofstream(edited) << e.dump();
  r = Blocks("compare " + a.string() + " " + edited.string());
  EXPECT_EQ(r.code, 2);
  EXPECT_NE(r.output.find(edited.string() + ": rows[0].target.m"), std::string::npos) << r.output;  // (median or mean)
  EXPECT_NE(r.output.find("of its errors"), std::string::npos) << r.output;
  e["rows"][0]["target"]["errors"][5] = nullptr;
  std::ofstream(edited) << e.dump();
  r = Blocks("compare " + a.string() + " " + edited.string());
  EXPECT_NE(r.output.find("rows[0].target.errors[5] is not a distance (finite, 0 to 1e6 block lengths): null"), std::string::npos) << r.output;
  e["rows"][0]["target"]["errors"][5] = -50.0;  // a negative distance (found by a hostile pass)
  std::ofstream(edited) << e.dump();
  r = Blocks("compare " + a.string() + " " + edited.string());
  EXPECT_NE(r.output.find("rows[0].target.errors[5] is not a distance (finite, 0 to 1e6 block lengths): -50.0"), std::string::npos) << r.output;
  e.erase("clusters");
  std::ofstream(edited) << e.dump();
  r = Blocks("compare " + edited.string() + " " + a.string());
  EXPECT_NE(r.output.find(edited.string() + ": clusters is missing"), std::string::npos) << r.output;
  // The ledger: test reads only (eval, simulate), one line each, in the models' parent folder.
  const fs::path ledger = dir / "test_ledger.jsonl";
  ASSERT_EQ(CountLines(ledger), 1u) << "dev evaluations are not test reads";
  ASSERT_EQ(Blocks("simulate --split test --shard 0/80 --models " + s2.string() + " --out " + (dir / "sim").string() + DataFlag()).code, 0);
  ASSERT_EQ(CountLines(ledger), 2u);
  std::ifstream in(ledger);
  std::string line;
  std::getline(in, line);
  const auto first = nlohmann::json::parse(line);
  EXPECT_TRUE(std::regex_match(first["time"].get<std::string>(), std::regex(R"(20[0-9]{2}-[01][0-9]-[0-3][0-9]T[0-9:]{8}Z)"))) << line;
  EXPECT_NE(first["command"].get<std::string>().find("eval --split test --models " + s1.string()), std::string::npos) << line;
  EXPECT_EQ(first["models"][0]["dir"], s1.string());
  EXPECT_EQ(first["models"][0]["fingerprint"].get<std::string>().rfind("source=", 0), 0u) << line;
  EXPECT_EQ(first["rows"][0]["name"], "M2 (s1)");
  EXPECT_EQ(first["rows"][0]["target"]["mean"], nlohmann::json::parse(std::ifstream(t))["rows"][0]["target"]["mean"]);
  std::getline(in, line);
  EXPECT_EQ(nlohmann::json::parse(line)["models"][0]["dir"], s2.string());
  EXPECT_EQ(nlohmann::json::parse(line)["rows"][0]["figures"], fs::absolute(dir / "sim").lexically_normal().string()) << line;
  // A test read whose ledger line cannot be written shows and writes no test figure: nothing the
  // ledger does not count (the rows and the predictions come after the line).
  in.close();
  fs::remove(ledger);
  fs::create_directory(ledger);  // a folder where the file should be: appending fails
  const fs::path predictions = dir / "p.jsonl";
  r = Blocks("eval --split test --models " + s1.string() + " --predictions-out " + predictions.string() + DataFlag());
  EXPECT_NE(r.code, 0) << r.output;
  EXPECT_NE(r.output.find("cannot open the test ledger"), std::string::npos) << r.output;
  EXPECT_EQ(r.output.find("M2 (s1)"), std::string::npos) << "a row shown without its ledger line:\n" << r.output;
  EXPECT_FALSE(fs::exists(predictions));
  // simulate writes each episode's record as it finishes: its line goes on the ledger before the
  // first episode, so with an unwritable ledger no episode runs.
  r = Blocks("simulate --split test --shard 0/80 --models " + s2.string() + " --out " + (dir / "sim2").string() + DataFlag());
  EXPECT_NE(r.code, 0) << r.output;
  EXPECT_NE(r.output.find("cannot open the test ledger"), std::string::npos) << r.output;
  EXPECT_TRUE(!fs::exists(dir / "sim2" / "episodes.jsonl") || fs::file_size(dir / "sim2" / "episodes.jsonl") == 0) << r.output;
  fs::remove_all(dir);
}

// `blocks table` end to end on a smoke recipe (one seed, one epoch, 300 grounding steps; the numbers
// are not the recipe's): every row and variant of both tables in the issue's JSON shape, then the
// same folder again, which trains nothing and writes the same tables.
TEST(Cli, TheTableCommandWritesEveryRowAndReusesItsCache) {
  const fs::path out = Temp("table");
  const std::string smoke = " --seeds 1 --no-board --epochs 1 --grounding-steps 300" + DataFlag();
  CliRun r = Blocks("table --out " + out.string() + smoke + " --threads 2");
  ASSERT_EQ(r.code, 0) << r.output;
  // The whole run's progress: every step counted up front (3 grounding models, then M2, M4, M5,
  // M6, auto, the region classifiers and M9) and each said once as it starts, in the scheduler's
  // order (the longest chain first: the squares' model, which M9 reads, or M2, which M6 reads),
  // with the steps done so far, never fewer than on the line before, and an ETA once some work is
  // done.
  {
    const std::regex line(R"(\[([0-9]+)/10\] ([a-z0-9-]+( grounding)?): training \(([0-9]+)/10 steps done, training ETA ([^)]+)\))");
    std::set<int> counters;
    int done_before = 0, lines = 0, with_eta = 0;
    for (auto it = std::sregex_iterator(r.output.begin(), r.output.end(), line); it != std::sregex_iterator(); ++it, ++lines) {
      counters.insert(std::stoi((*it)[1]));
      const int done = std::stoi((*it)[4]);
      EXPECT_GE(done, done_before) << (*it)[0];
      if (lines == 0) {
        EXPECT_EQ(std::string((*it)[5]), "?") << (*it)[0];
      }
      with_eta += std::regex_match(std::string((*it)[5]), std::regex("[0-9][0-9hms]*"));
      done_before = done;
    }
    EXPECT_EQ(lines, 10) << r.output;
    EXPECT_EQ(counters.size(), 10u) << r.output;
    EXPECT_GE(with_eta, 5) << r.output;
    EXPECT_NE(r.output.find("[4/10] m2-seed1: training ("), std::string::npos) << r.output;
    EXPECT_NE(r.output.find("[2/10] input-specific-square grounding: training ("), std::string::npos) << r.output;
  }
  const auto t1 = nlohmann::json::parse(std::ifstream(out / "table1.json"));
  const auto t2 = nlohmann::json::parse(std::ifstream(out / "table2.json"));
  EXPECT_EQ(t1["split"], "test");
  EXPECT_EQ(t1["n"], 720);
  std::vector<std::string> rows;
  for (const auto& row : t1["rows"]) {
    rows.push_back(row["row"].get<std::string>() + " " + row["variant"].get<std::string>());
    if (row["row"] == "M1") continue;  // the paper's only
    EXPECT_EQ(row["seeds"], 1);
    for (const char* q : {"source", "target"}) {
      for (const char* k : {"median", "mean"}) {
        ASSERT_TRUE(row["ours"][q][k].is_number()) << row.dump();
        const double v = row["ours"][q][k].get<double>();
        EXPECT_TRUE(std::isfinite(v) && v >= 0 && v < 20) << rows.back() << " " << q << " " << k << " " << v;
      }
      // One seed has no spread (it was written and printed as "± 0.00").
      for (const char* k : {"median_sd", "mean_sd"}) EXPECT_TRUE(row["ours"][q][k].is_null()) << row.dump();
    }
    // Each median and mean with its 95% interval over moves, around it.
    for (const char* q : {"source", "target"})
      for (const char* k : {"median", "mean"}) {
        const auto& ci = row["ours"][q][std::string(k) + "_ci95"];
        ASSERT_TRUE(ci.is_array() && ci.size() == 2) << rows.back() << " " << q << " " << k << ": " << row.dump();
        const double point = row["ours"][q][k].get<double>();
        EXPECT_LE(ci[0].get<double>(), point) << rows.back() << " " << q << " " << k;
        EXPECT_LE(point, ci[1].get<double>()) << rows.back() << " " << q << " " << k;
        EXPECT_LT(ci[0].get<double>(), ci[1].get<double>()) << rows.back() << " " << q << " " << k;
      }
    // The paired difference against the reference row (every row but M2's).
    if (row["row"] == "M2") {
      EXPECT_FALSE(row.contains("difference")) << row.dump();
    } else {
      ASSERT_TRUE(row.contains("difference")) << rows.back();
      const auto& d = row["difference"];
      for (const char* q : {"source", "target"})
        for (const char* k : {"median", "mean"}) {
          const auto& f = d[q][k];
          EXPECT_LE(f["ci95"][0].get<double>(), f["ci95"][1].get<double>()) << rows.back();
          const double p = f["p"].get<double>();
          EXPECT_TRUE(p > 0 && p <= 1) << rows.back() << " p " << p;
          EXPECT_EQ(f["excludes_zero"].get<bool>(), f["ci95"][0].get<double>() > 0 || f["ci95"][1].get<double>() < 0) << rows.back();
        }
    }
    const double advised = row["advised"].get<double>();
    if (row["row"] == "M7" || row["row"] == "M8" || row["row"] == "M9") {
      EXPECT_EQ(advised, 720) << rows.back() << ": self-generated advice is always given";
    }
    if (row["row"] == "M7") {
      EXPECT_GT(row["retries"].get<double>(), 0) << rows.back();
    }
  }
  const std::vector<std::string> want = {
      "M1 paper", "M2 network", "M4 network", "M5 network", "M5 +follow", "M6 network", "M6 +follow",
      "M7 network", "M7 +follow", "M7 auto-advised network", "M7 auto-advised +follow",
      "M8 network", "M8 +follow", "M8 auto-advised network", "M8 auto-advised +follow",
      "M9 network", "M9 +follow", "M9 auto-advised network", "M9 auto-advised +follow", "auto network, no person"};
  EXPECT_EQ(rows, want);
  // References: +follow against the network, auto-advised against the paper's advisor, the others against M2.
  auto against = [&](size_t i) { return t1["rows"][i]["difference"]["against"].get<std::string>(); };
  EXPECT_EQ(against(3), "M2 network") << "M5 network";
  EXPECT_EQ(against(4), "M5 network") << "M5 +follow";
  EXPECT_EQ(against(10), "M7 +follow") << "M7 auto-advised +follow";
  EXPECT_EQ(against(19), "M2 network") << "auto, without board rows";
  ASSERT_EQ(t2["rows"].size(), 6u);
  for (const auto& row : t2["rows"])
    for (const char* q : {"source", "target"}) {
      const double acc = row["ours"][q].get<double>();
      EXPECT_TRUE(acc >= 0 && acc <= 1) << row.dump();
      EXPECT_TRUE(row["paper"][q].is_number()) << row.dump();
      const auto& ci = row["ours"][std::string(q) + "_ci95"];
      ASSERT_TRUE(ci.is_array()) << row.dump();
      EXPECT_LE(ci[0].get<double>(), acc) << row.dump();
      EXPECT_LE(acc, ci[1].get<double>()) << row.dump();
    }
  // Every test read is on the models' ledger, and the table counts a recipe's earlier reads.
  const fs::path ledger = out / "models" / "test_ledger.jsonl";
  EXPECT_EQ(CountLines(ledger), 1u);
  EXPECT_TRUE(std::regex_search(r.output, std::regex(R"(M2   network .* test read 0 times before)"))) << r.output;
  // Table 1's figures are shown only after Table 2 is evaluated and the ledger has the run's line:
  // a run killed while Table 2 is evaluated has shown no figure the ledger lacks.
  EXPECT_LT(r.output.find("Table 2, region classifier: test read"), r.output.find("M2   network ")) << r.output;
  EXPECT_EQ(t2["rows"][3]["variant"], "auto's quadrant mass");
  EXPECT_GE(t2["rows"][1]["ours"]["source"].get<double>(), t2["rows"][0]["ours"]["source"].get<double>()) << "top-2 holds top-1";
  std::ifstream md(out / "tables.md");
  const std::string text((std::istreambuf_iterator<char>(md)), std::istreambuf_iterator<char>());
  EXPECT_NE(text.find("| M8 2-region self-generated advice | auto-advised +follow |"), std::string::npos) << text;
  EXPECT_NE(text.find("## Table 2"), std::string::npos);
  EXPECT_NE(text.find("## Paired differences"), std::string::npos) << text;
  EXPECT_NE(text.find("| M5 | +follow | M5 network |"), std::string::npos) << text;
  EXPECT_NE(text.find("† marks a published figure"), std::string::npos) << text;
  // A cell: paper / ours [lo, hi]; one seed has no "± sd" (it was printed as "± 0.00").
  EXPECT_TRUE(std::regex_search(text, std::regex(R"(\| M2 baseline \(Bisk et al\. 2016\) \| network \| 3\.13†? / [0-9.]+ \[[0-9.]+, [0-9.]+\] \|)")))
      << text;
  EXPECT_EQ(text.find("± 0.0"), std::string::npos) << text;
  EXPECT_NE(text.find("ours: one seed [95% interval]"), std::string::npos) << text;
  // Again on one thread, Table 2 only: every model is cached, and the numbers do not depend on
  // how the evaluation was split over threads.
  r = Blocks("table --out " + out.string() + " --rows A --no-train" + smoke + " --threads 1");
  ASSERT_EQ(r.code, 0) << r.output;
  EXPECT_EQ(r.output.find(": training"), std::string::npos) << r.output;
  EXPECT_EQ(nlohmann::json::parse(std::ifstream(out / "table2_rows.json")), t2);
  EXPECT_FALSE(fs::exists(out / "table1_rows.json")) << "no Table 1 row was asked for";
  // And the whole table again: cached, the same Table 1.
  r = Blocks("table --out " + out.string() + " --no-train" + smoke + " --threads 2");
  ASSERT_EQ(r.code, 0) << r.output;
  EXPECT_NE(r.output.find("[10/10] m9-seed1: cached"), std::string::npos) << r.output;
  EXPECT_EQ(nlohmann::json::parse(std::ifstream(out / "table1.json")), t1);
  EXPECT_EQ(CountLines(ledger), 3u) << "the first run, Table 2 alone, this one";
  EXPECT_TRUE(std::regex_search(r.output, std::regex(R"(M2   network .* test read 1 time before)"))) << r.output;
  EXPECT_TRUE(std::regex_search(r.output, std::regex(R"(Table 2, region classifier: test read 2 times before)"))) << r.output;
  // A grounding model of another recipe is not reused, nor a pair trained on another grounding
  // model: each is refused by name, and nothing is written.
  const fs::path squares = out / "models" / "squares" / "restrictive.blkm";
  const blocks::learn::TensorFile kept = blocks::learn::ReadTensorFile(squares);
  blocks::learn::TensorFile other = kept;
  const auto at = other.metadata.find("\"square_word_dropout\":");
  ASSERT_NE(at, std::string::npos) << other.metadata;
  other.metadata.replace(at, other.metadata.find_first_of(",}", at) - at, "\"square_word_dropout\":0.1");
  blocks::learn::WriteTensorFile(squares, other);
  fs::remove(out / "tables_rows.md");
  r = Blocks("table --out " + out.string() + " --rows M9 --no-train" + smoke);
  EXPECT_EQ(r.code, 2) << r.output;
  EXPECT_NE(r.output.find("squares/restrictive.blkm: trained by another recipe"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("word dropout 0.1"), std::string::npos) << r.output;
  other = kept;
  other.tensors.back().value(0, 0) += 0.5f;  // the same recipe, other weights
  blocks::learn::WriteTensorFile(squares, other);
  r = Blocks("table --out " + out.string() + " --rows M9 --no-train" + smoke);
  EXPECT_EQ(r.code, 2) << r.output;
  EXPECT_NE(r.output.find("m9-seed1: trained with another grounding model"), std::string::npos) << r.output;
  EXPECT_FALSE(fs::exists(out / "tables_rows.md"));
  // A region classifier cut after training: its step is refused by the file's name (and what to do),
  // not taken as done, which would leave the failure to the tables at every rerun.
  const fs::path regions = out / "models" / "regions-seed1" / "regions_source.blkm";
  fs::copy_file(regions, out / "regions_kept.blkm");
  fs::resize_file(regions, fs::file_size(regions) / 2);
  r = Blocks("table --out " + out.string() + " --rows M7 --no-train" + smoke);
  EXPECT_EQ(r.code, 2) << r.output;
  EXPECT_NE(r.output.find(regions.string() + ": "), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("move that folder away to retrain them"), std::string::npos) << r.output;
  fs::rename(out / "regions_kept.blkm", regions);
  // M6 continues M2: an M6 pair is not reused over another M2 pair (retrained, or copied in).
  blocks::learn::WriteTensorFile(squares, kept);
  const fs::path m2 = out / "models" / "m2-seed1" / "source.blkm";
  blocks::learn::TensorFile m2_other = blocks::learn::ReadTensorFile(m2);
  m2_other.tensors.front().value(0, 0) += 0.5f;  // (the last may be empty)
  blocks::learn::WriteTensorFile(m2, m2_other);
  r = Blocks("table --out " + out.string() + " --rows M6 --no-train" + smoke);
  EXPECT_EQ(r.code, 2) << r.output;
  EXPECT_NE(r.output.find("m6-seed1: not a finished run of this recipe (another recipe"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("init_fingerprint"), std::string::npos) << r.output;
  EXPECT_FALSE(fs::exists(out / "tables_rows.md"));
  // A cached pair of another recipe is refused before anything trains: the steps found done are
  // checked first.
  fs::remove(squares);
  const std::string m2_m9 = " --rows M2 M9 --seeds 1 --no-board --epochs 1 --grounding-steps 20000 --threads 2" + DataFlag();
  const fs::path m2_dir = out / "models" / "m2-seed1";
  const fs::path ckpt = m2_dir / "source.ckpt";
  blocks::learn::TensorFile c = blocks::learn::ReadTensorFile(ckpt);
  const auto seed_at = c.metadata.find("\"seed\":1");
  ASSERT_NE(seed_at, std::string::npos) << c.metadata;
  c.metadata.replace(seed_at, 8, "\"seed\":7");
  blocks::learn::WriteTensorFile(ckpt, c);
  r = Blocks("table --out " + out.string() + m2_m9);
  EXPECT_EQ(r.code, 2) << r.output;
  EXPECT_NE(r.output.find("m2-seed1: not a finished run of this recipe (another recipe"), std::string::npos) << r.output;
  EXPECT_EQ(r.output.find(": training ("), std::string::npos) << r.output;
  EXPECT_FALSE(fs::exists(squares));
  // The squares' model trains beside the pairs: when a pair fails while it trains (here M2, whose
  // folder is a file), the table stops it and writes none (uncancelled, its 20,000 steps would
  // finish and write the file before the table ends).
  const fs::path m2_kept = out / "m2-seed1.kept";
  fs::rename(m2_dir, m2_kept);
  std::ofstream(m2_dir) << "not a folder\n";
  r = Blocks("table --out " + out.string() + m2_m9);
  EXPECT_EQ(r.code, 2) << r.output;
  EXPECT_NE(r.output.find(m2_dir.string()), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("input-specific-square grounding: training"), std::string::npos) << r.output;
  EXPECT_FALSE(fs::exists(squares)) << "the cancelled squares' model was written";
  EXPECT_EQ(r.output.find("wrote " + squares.string()), std::string::npos) << r.output;
  fs::remove(m2_dir);
  fs::rename(m2_kept, m2_dir);
  // (Last: its test reads go on the ledger counted above.)
  // `eval` on the table's own models gives the table's figures, network rows and
  // +follow rows alike (eval ran the network rows with following on, so M7's retry saw the
  // followed point; and each command seeded the person its own way). One function runs a pair.
  {
    auto row_of = [&](const std::string& row, const std::string& variant) {
      for (const auto& t1_row : t1["rows"])
        if (t1_row["row"] == row && t1_row["variant"] == variant) return t1_row["ours"];
      ADD_FAILURE() << "no row " << row << " " << variant;
      return nlohmann::json();
    };
    const fs::path models = out / "models";
    const struct {
      std::string row, dir, extra;
    } cases[] = {{"M5", "m5-seed1", ""},
                 {"M6", "m6-seed1", ""},
                 {"M7", "m5-seed1", " --protocol M7 --regions " + (models / "regions-seed1").string()}};
    for (const auto& eval_case : cases) {
      const fs::path j = out / ("eval_" + eval_case.row + ".json");
      const CliRun e = Blocks("eval --split test --models " + (models / eval_case.dir).string() + eval_case.extra + " --json " + j.string() + DataFlag());
      ASSERT_EQ(e.code, 0) << e.output;
      const auto ev = nlohmann::json::parse(std::ifstream(j));
      int compared = 0;
      for (const auto& eval_row : ev["rows"]) {
        if (eval_row["mode"] != "when-wrong") continue;
        const auto ours = row_of(eval_case.row, eval_row["follow"].get<bool>() ? "+follow" : "network");
        for (const char* q : {"source", "target"})
          for (const char* k : {"median", "mean"})
            EXPECT_DOUBLE_EQ(eval_row[q][k].get<double>(), ours[q][k].get<double>())
                << eval_case.row << " " << eval_row["model"] << " " << q << " " << k;
        ++compared;
      }
      EXPECT_EQ(compared, 2) << eval_case.row << ": the network and +follow rows";
      if (eval_case.row == "M6") {
        EXPECT_NE(e.output.find("inside \u2013 / \u2013"), std::string::npos) << "corrective advice names no region: " << e.output;
      }
    }
  }
  fs::remove_all(out);
}

TEST(Cli, SimulateSurvivesCtrlCAndResumesWithoutLosingOrDuplicatingEpisodes) {
  const fs::path models = Temp("sim_models"), out = Temp("sim_out");
  ASSERT_EQ(Blocks("train baseline --epochs 1 --out " + models.string() + DataFlag()).code, 0);
  // Start a run, interrupt it once some episodes are written.
  const std::string cmd = std::string(BLOCKS_BINARY) + " simulate --split dev --jobs 1 --models " + models.string() +
                          " --out " + out.string() + DataFlag() + " > /dev/null 2>&1 & echo $!";
  FILE* p = popen(cmd.c_str(), "r");
  ASSERT_NE(p, nullptr);
  int pid = 0;
  ASSERT_EQ(fscanf(p, "%d", &pid), 1);
  pclose(p);
  blocks::testing::WaitForLines(out / "episodes.jsonl", 20, pid);
  kill(pid, SIGINT);
  blocks::testing::WaitGone(pid);
  const size_t partial = CountLines(out / "episodes.jsonl");
  EXPECT_GE(partial, 20u);
  EXPECT_LT(partial, 360u) << "the run should have been interrupted before the end";
  // Resume.
  const CliRun r = Blocks("simulate --split dev --jobs 2 --models " + models.string() + " --out " + out.string() + DataFlag());
  ASSERT_EQ(r.code, 0) << r.output;
  EXPECT_NE(r.output.find(std::to_string(partial) + " already done"), std::string::npos) << r.output;
  std::ifstream in(out / "episodes.jsonl");
  std::set<int> seen;
  std::string line;
  size_t lines = 0;
  while (std::getline(in, line)) {
    ++lines;
    const auto k = line.find("\"index\":");
    ASSERT_NE(k, std::string::npos);
    seen.insert(std::stoi(line.substr(k + 8)));
  }
  EXPECT_EQ(lines, 360u);
  EXPECT_EQ(seen.size(), 360u) << "no episode lost or duplicated";
  EXPECT_TRUE(fs::exists(out / "summary.json"));
  EXPECT_TRUE(fs::exists(out / "error_cdf.png"));
  // Shards merge into the same set.
  const fs::path s0 = Temp("shard0"), s1 = Temp("shard1"), merged = Temp("merged");
  ASSERT_EQ(Blocks("simulate --split dev --shard 0/2 --models " + models.string() + " --out " + s0.string() + DataFlag()).code, 0);
  ASSERT_EQ(Blocks("simulate --split dev --shard 1/2 --models " + models.string() + " --out " + s1.string() + DataFlag()).code, 0);
  ASSERT_EQ(Blocks("merge " + s0.string() + " " + s1.string() + " --out " + merged.string()).code, 0);
  EXPECT_EQ(CountLines(merged / "episodes.jsonl"), 360u);
  for (const auto& d : {models, out, s0, s1, merged}) fs::remove_all(d);
}

TEST(Cli, WholeGoldTasksEndOnTheRecordedStatesAndTaskWritesAnImagePerState) {
  const fs::path json_file = Temp("whole.json"), out = Temp("task0");
  CliRun r = Blocks("replay --whole-tasks --split dev --jobs 2 --json " + json_file.string() + DataFlag());
  ASSERT_EQ(r.code, 0) << r.output;
  const auto j = nlohmann::json::parse(std::ifstream(json_file));
  EXPECT_EQ(j.at("tasks").get<int>(), 4);
  EXPECT_EQ(j.at("tasks_within_0_25").get<int>(), 4);
  ASSERT_EQ(j.at("drift_by_move").size(), 10u);
  for (const auto& d : j.at("drift_by_move")) EXPECT_LT(d.get<double>(), 0.1);
  EXPECT_TRUE(j.at("failures").empty());
  r = Blocks("task --split dev --index 2 --gold --size 128 --out " + out.string() + DataFlag());
  ASSERT_EQ(r.code, 0) << r.output;
  const auto t = nlohmann::json::parse(std::ifstream(out / "task.json"));
  EXPECT_EQ(t.at("moves").size(), 10u);
  ASSERT_EQ(t.at("images").size(), 11u);
  for (const auto& img : t.at("images")) EXPECT_TRUE(fs::exists(img.get<std::string>())) << img;
  r = Blocks("task --split dev --index 2 --out " + Temp("task_none").string() + DataFlag());
  EXPECT_EQ(r.code, 2);
  EXPECT_NE(r.output.find("either --gold or --models"), std::string::npos) << r.output;
  r = Blocks("task --split dev --index 4 --gold --out " + Temp("task_none").string() + DataFlag());
  EXPECT_EQ(r.code, 2);
  EXPECT_NE(r.output.find("task 4 outside the dev split (0..3)"), std::string::npos) << r.output;
  EXPECT_FALSE(fs::exists(Temp("task_none")));
  fs::remove_all(out);
  fs::remove(json_file);
}

// Pixels of exactly this colour: the grasped block's highlight outline (drawn unlit).
std::pair<double, double> Centroid(const blocks::render::Image& im, std::array<uint8_t, 3> c, int* count) {
  double sx = 0, sy = 0;
  *count = 0;
  for (int y = 0; y < im.height; ++y)
    for (int x = 0; x < im.width; ++x) {
      const auto p = im.At(x, y);
      if (p[0] == c[0] && p[1] == c[1] && p[2] == c[2]) sx += x, sy += y, ++*count;
    }
  return {sx / std::max(1, *count), sy / std::max(1, *count)};
}

// The animation of a move, decoded: frames from the simulator's steps at 20 per second, 512 px
// wide, held at the start and the end, 2-5 s long, and the grasped block (its highlight outline)
// is somewhere else in the last frame than in the first.
TEST(Cli, TaskAnimationsDecodeToTheMovesFramesWithTheGraspedBlockMoving) {
  const fs::path out = Temp("task_anim");
  const CliRun r = Blocks("task --split dev --index 1 --gold --animate --out " + out.string() + DataFlag());
  ASSERT_EQ(r.code, 0) << r.output;
  const auto t = nlohmann::json::parse(std::ifstream(out / "task.json"));
  ASSERT_EQ(t.at("animations").size(), 10u);
  for (const auto& a : t.at("animations")) EXPECT_TRUE(fs::exists(a.get<std::string>())) << a;
  const blocks::render::Animation a = blocks::render::ReadGif(out / "move_01.gif");
  ASSERT_GE(a.frames.size(), 15u);
  EXPECT_EQ(a.frames[0].width, 512);
  EXPECT_GT(a.frames[0].height, 512) << "the board and its caption";
  int total = 0;
  for (int d : a.delays_cs) total += d;
  EXPECT_GE(total, 200);
  EXPECT_LE(total, 500);
  EXPECT_GE(a.delays_cs.front(), 60) << "the grasp frame is held";
  EXPECT_GE(a.delays_cs.back(), 100) << "the settled board is held";
  int n0 = 0, n1 = 0;
  const auto [x0, y0] = Centroid(a.frames.front(), {255, 217, 0}, &n0);
  const auto [x1, y1] = Centroid(a.frames.back(), {255, 217, 0}, &n1);
  ASSERT_GT(n0, 20) << "the grasped block's outline in the first frame";
  ASSERT_GT(n1, 20) << "the grasped block's outline in the last frame";
  EXPECT_GT(std::hypot(x1 - x0, y1 - y0), 20) << "the grasped block did not move: (" << x0 << "," << y0 << ") -> (" << x1 << ","
                                              << y1 << ")";
  EXPECT_NE(a.frames.front().rgba, a.frames.back().rgba);
  fs::remove_all(out);
}

}  // namespace test_cli
