// Defects a hostile test found, each as the user met them: through the program.
#include <gtest/gtest.h>

#include <signal.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include <array>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <set>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "cli_run.h"
#include "data_dir.h"
#include "fixture_dir.h"

namespace test_reliability {

namespace fs = std::filesystem;

using blocks::testing::Blocks;
using blocks::testing::CliRun;
using blocks::testing::CountLines;
using blocks::testing::Spawn;
using blocks::testing::WaitGone;

std::string DataFlag() { return " --data " + blocks::testing::DataDir().string(); }

fs::path Temp(const std::string& name) { return blocks::testing::FreshTemp("blocks_rel_", name); }

// A one-epoch baseline and a short-trained M5 with its grounding model, once per test binary.
const fs::path& Models() {
  static const fs::path dir = blocks::testing::CachedFixture("reliability_models", [](const fs::path& d) {
    EXPECT_EQ(Blocks("train baseline --epochs 1 --out " + (d / "m2").string() + DataFlag()).code, 0);
    EXPECT_EQ(Blocks("train grounding --kind restrictive --steps 3000 --coordinate-scale 200 --final-lr 0.01 --eval-points 100 "
                     "--out " + (d / "g").string()).code, 0);
    EXPECT_EQ(Blocks("train advice --protocol M5 --epochs 1 --grounding " + (d / "g" / "restrictive.blkm").string() + " --out " +
                     (d / "m5").string() + DataFlag()).code, 0);
  });
  return dir;
}



TEST(Reliability, TwoSimulateRunsOnOneFolderTheSecondIsRefusedNamingTheFirst) {
  const fs::path out = Temp("sim_twice");
  // With images the first run takes ~20 s: it is still running when the second starts, even on a
  // loaded machine (without them it could finish the 360 episodes first and the second resume).
  const std::string args =
      "simulate --split dev --jobs 1 --images --models " + (Models() / "m2").string() + " --out " + out.string() + DataFlag();
  const int first = Spawn(args);
  ASSERT_GT(first, 0);
  blocks::testing::WaitForLines(out / "episodes.jsonl", 5, first);
  const CliRun second = Blocks(args);
  EXPECT_EQ(second.code, 2) << second.output;
  EXPECT_NE(second.output.find("in use by another run (pid " + std::to_string(first) + ")"), std::string::npos) << second.output;
  WaitGone(first);
  // No episode written twice.
  std::set<int> seen;
  std::ifstream in(out / "episodes.jsonl");
  std::string line;
  size_t lines = 0;
  while (std::getline(in, line)) {
    ++lines;
    seen.insert(nlohmann::json::parse(line)["index"].get<int>());
  }
  EXPECT_EQ(lines, 360u);
  EXPECT_EQ(seen.size(), 360u);
  fs::remove_all(out);
}

TEST(Reliability, TwoTrainingRunsOnOneOutputTheSecondIsRefusedNamingTheFirst) {
  const fs::path out = Temp("train_twice");
  struct Case {
    std::string args;
    fs::path lock;     // holds the first run's pid once it has the output
    std::string what;  // the output the refusal names
  };
  const std::vector<Case> cases = {
      {"train baseline --epochs 30 --out " + (out / "m2").string() + DataFlag(), out / "m2" / ".lock", (out / "m2").string()},
      {"train regions --epochs 30 --out " + (out / "regions").string() + DataFlag(), out / "regions" / ".lock",
       (out / "regions").string()},
      {"train grounding --kind restrictive --steps 200000 --out " + (out / "g").string(), out / "g" / "restrictive.blkm.lock",
       (out / "g" / "restrictive.blkm").string()}};
  for (const Case& c : cases) {
    const int first = Spawn(c.args);
    ASSERT_GT(first, 0);
    blocks::testing::WaitForLines(c.lock, 1, first);
    ASSERT_EQ(kill(first, 0), 0) << "the first run ended early: " << c.args;
    const CliRun second = Blocks(c.args);
    EXPECT_EQ(second.code, 2) << second.output;
    EXPECT_NE(second.output.find(c.what + " is in use by another run (pid " + std::to_string(first) + ")"), std::string::npos)
        << second.output;
    kill(first, SIGKILL);
    WaitGone(first);
  }
  // Another output file of the same folder is not locked out: the corrective model trains beside.
  const int first = Spawn(cases[2].args);
  ASSERT_GT(first, 0);
  blocks::testing::WaitForLines(cases[2].lock, 1, first);
  const CliRun other = Blocks("train grounding --kind corrective --steps 500 --out " + (out / "g").string());
  EXPECT_EQ(other.code, 0) << other.output;
  kill(first, SIGKILL);
  WaitGone(first);
  fs::remove_all(out);
}

TEST(Reliability, ResumeRefusesEpisodesItDidNotWrite) {
  const fs::path out = Temp("sim_foreign");
  fs::create_directories(out);
  std::ofstream(out / "episodes.jsonl") << "{}\n";
  CliRun r = Blocks("simulate --split dev --models " + (Models() / "m2").string() + " --out " + out.string() + DataFlag());
  EXPECT_EQ(r.code, 2);
  EXPECT_NE(r.output.find("was not written by simulate"), std::string::npos) << r.output;
  // A run of other models in the folder is refused too.
  fs::remove_all(out);
  ASSERT_EQ(Blocks("simulate --split dev --shard 0/40 --models " + (Models() / "m2").string() + " --out " + out.string() + DataFlag()).code, 0);
  r = Blocks("simulate --split dev --shard 0/40 --protocol M5 --models " + (Models() / "m5").string() + " --out " + out.string() + DataFlag());
  EXPECT_EQ(r.code, 2);
  EXPECT_NE(r.output.find("holds another run"), std::string::npos) << r.output;
  fs::remove_all(out);
}

// simulate takes every protocol the agent knows (M9 was missing from its list), and one these
// models cannot serve is refused before the output folder is touched.
TEST(Reliability, SimulateTakesEveryProtocolAndRefusesAnUnservableOneWritingNothing) {
  const fs::path out = Temp("sim_m9");
  CliRun r = Blocks("simulate --split dev --shard 0/40 --protocol M9 --models " + (Models() / "m5").string() + " --out " +
                    out.string() + DataFlag());
  EXPECT_EQ(r.code, 2) << r.output;
  EXPECT_NE(r.output.find("input-specific squares"), std::string::npos) << r.output;
  EXPECT_FALSE(fs::exists(out)) << "nothing is written for a refused run";
  r = Blocks("simulate --split dev --shard 0/40 --protocol M10 --models " + (Models() / "m5").string() + " --out " + out.string());
  EXPECT_EQ(r.code, 2);
  EXPECT_NE(r.output.find("M9"), std::string::npos) << "the list of protocols names M9: " << r.output;
}

TEST(Reliability, MergeRefusesIncompleteShardsUnlessTold) {
  const fs::path s0 = Temp("shard0"), s1 = Temp("shard1"), merged = Temp("merged");
  const std::string m = " --models " + (Models() / "m2").string() + DataFlag();
  ASSERT_EQ(Blocks("simulate --split dev --shard 0/2 --out " + s0.string() + m).code, 0);
  ASSERT_EQ(Blocks("simulate --split dev --shard 1/2 --out " + s1.string() + m).code, 0);
  // Shard 0 cut short, as an interrupted run leaves it (whole lines).
  {
    std::ifstream in(s0 / "episodes.jsonl");
    std::string line, kept;
    for (int i = 0; i < 120 && std::getline(in, line); ++i) kept += line + "\n";
    in.close();
    std::ofstream(s0 / "episodes.jsonl") << kept;
  }
  CliRun r = Blocks("merge " + s0.string() + " " + s1.string() + " --out " + merged.string());
  EXPECT_EQ(r.code, 2);
  EXPECT_NE(r.output.find("60 of 360 episodes are missing"), std::string::npos) << r.output;
  r = Blocks("merge " + s0.string() + " " + s1.string() + " --allow-partial --out " + merged.string());
  EXPECT_EQ(r.code, 0) << r.output;
  EXPECT_NE(r.output.find("warning"), std::string::npos) << r.output;
  EXPECT_EQ(CountLines(merged / "episodes.jsonl"), 300u);
  r = Blocks("merge " + s1.string() + " " + s1.string() + " --out " + Temp("merged2").string());
  EXPECT_EQ(r.code, 2);
  EXPECT_NE(r.output.find("a shard given twice"), std::string::npos) << r.output;
  // A line of the wrong schema is named by file and line (it used to be read through operator[]
  // on a const json: undefined behaviour).
  {
    std::ifstream in(s1 / "episodes.jsonl");
    std::string first, line, rest;
    std::getline(in, first);
    std::getline(in, line);
    while (std::getline(in, line)) rest += line + "\n";
    in.close();
    std::ofstream(s1 / "episodes.jsonl") << first << "\n" << R"({"index": "seven", "split": 3})" << "\n" << rest;
  }
  const fs::path merged3 = Temp("merged3");
  r = Blocks("merge " + s1.string() + " --allow-partial --out " + merged3.string());
  EXPECT_EQ(r.code, 2);
  EXPECT_NE(r.output.find("episodes.jsonl:2: not an episode record"), std::string::npos) << r.output;
  EXPECT_FALSE(fs::exists(merged3));
  for (const auto& d : {s0, s1, merged}) fs::remove_all(d);
}

TEST(Reliability, AdviceThatNegatesOrNamesTwoRegionsIsRefusedAndHyphensAreWords) {
  const fs::path out = Temp("advice_ep");
  const std::string e = "episode --split test --index 0 --models " + (Models() / "m5").string() + DataFlag() + " --out " + out.string();
  CliRun r = Blocks(e + " --advice \"The target is not in the upper left.\"");
  EXPECT_EQ(r.code, 2);
  EXPECT_NE(r.output.find("negates"), std::string::npos) << r.output;
  r = Blocks(e + " --advice \"the upper left and the lower right\"");
  EXPECT_EQ(r.code, 2);
  EXPECT_NE(r.output.find("two regions"), std::string::npos) << r.output;
  r = Blocks(e + " --advice \"The target is in the lower-left.\"");
  EXPECT_EQ(r.code, 0) << r.output;
  EXPECT_NE(r.output.find("restrictive advice about the target"), std::string::npos) << r.output;
  // `ground` reads a direction as corrective advice, and fails when it does not understand.
  r = Blocks("ground --models " + (Models() / "g").string() + " --advice \"move it to the left a bit\" --point 0,0.0762,0");
  EXPECT_EQ(r.code, 2) << r.output;
  EXPECT_NE(r.output.find("corrective advice"), std::string::npos) << r.output;
  r = Blocks("ground --models " + (Models() / "g").string() + " --advice \"florp\" --point 0,0.0762,0");
  EXPECT_EQ(r.code, 2) << r.output;
  EXPECT_NE(r.output.find("not understood"), std::string::npos) << r.output;
  fs::remove_all(out);
}

TEST(Reliability, RenderValidatesTheSceneAsEpisodeDoes) {
  const fs::path f = Temp("overlap.json");
  std::ofstream(f) << R"({"format": "blocks-scene-1", "blocks": [{"position": [0, 0.0762, 0]}, {"position": [0.05, 0.0762, 0]}]})";
  CliRun r = Blocks("render --scene " + f.string() + " --out " + Temp("render_overlap").string());
  EXPECT_EQ(r.code, 2);
  EXPECT_NE(r.output.find("overlap"), std::string::npos) << r.output;
  std::ofstream(f) << R"({"format": "blocks-scene-1", "blocks": [{"position": [1.5, 0.0762, 0]}]})";
  r = Blocks("render --scene " + f.string() + " --out " + Temp("render_off").string());
  EXPECT_EQ(r.code, 2);
  EXPECT_NE(r.output.find("off the table"), std::string::npos) << r.output;
  fs::remove(f);
}

TEST(Reliability, AKilledEpisodeLeavesTheOldFolderOrTheNewOneNeverAMix) {
  const fs::path out = Temp("killed_ep");
  const std::string e = "episode --split test --models " + (Models() / "m2").string() + DataFlag() + " --out " + out.string();
  ASSERT_EQ(Blocks(e + " --index 0").code, 0);
  for (int k = 0; k < 12; ++k) {
    const int pid = Spawn(e + " --index " + std::to_string(90 * (k % 8)));
    usleep(static_cast<useconds_t>(20000 * k));  // a different moment of the run each time
    kill(pid, SIGKILL);
    WaitGone(pid);
    // Whatever the moment: a whole episode folder, its record naming its own images.
    ASSERT_TRUE(fs::exists(out / "episode.json")) << "kill " << k;
    const auto rec = nlohmann::json::parse(std::ifstream(out / "episode.json"));
    for (const auto& img : rec["images"]) EXPECT_TRUE(fs::exists(img.get<std::string>())) << img;
    int files = 0;
    for (const auto& f : fs::directory_iterator(out)) {
      ++files;
      EXPECT_EQ(f.path().string().find(".tmp."), std::string::npos) << f.path();
    }
    EXPECT_EQ(files, 4) << "episode.json and three images";
  }
  // The killed runs' temporary folders are cleaned by the next run.
  ASSERT_EQ(Blocks(e + " --index 1").code, 0);
  for (const auto& f : fs::directory_iterator(out.parent_path()))
    EXPECT_EQ(f.path().filename().string().rfind(out.filename().string() + ".tmp.", 0), std::string::npos) << f.path();
  // A folder that is not an episode folder is never replaced.
  const fs::path mine = Temp("not_an_episode");
  fs::create_directories(mine);
  std::ofstream(mine / "notes.txt") << "mine";
  const CliRun r = Blocks("episode --split test --index 0 --models " + (Models() / "m2").string() + DataFlag() + " --out " + mine.string());
  EXPECT_EQ(r.code, 2);
  EXPECT_TRUE(fs::exists(mine / "notes.txt"));
  fs::remove_all(out);
  fs::remove_all(mine);
}

// kill -9 at any moment of simulate: each episode is one write() of a whole line, a torn last
// line (the kill landing inside a write, simulated here by appending half a record) is cut off
// on resume, and the resumed run ends with every episode exactly once.
TEST(Reliability, ASimulateKilledWithSigkillResumesWithNothingLostOrDuplicated) {
  const fs::path out = Temp("sim_killed");
  const std::string run = "simulate --split dev --jobs 2 --models " + (Models() / "m2").string() + " --out " + out.string() + DataFlag();
  for (int k = 0; k < 3; ++k) {
    const int pid = Spawn(run);
    ASSERT_GT(pid, 0);
    blocks::testing::WaitForLines(out / "episodes.jsonl", static_cast<size_t>(30 * (k + 1)), pid);
    kill(pid, SIGKILL);
    WaitGone(pid);
  }
  const size_t before = CountLines(out / "episodes.jsonl");
  ASSERT_LT(before, 360u) << "the runs should have been killed before the end";
  std::ofstream(out / "episodes.jsonl", std::ios::app) << R"({"index": 5, "split": "dev", "instruc)";
  const CliRun r = Blocks(run);
  ASSERT_EQ(r.code, 0) << r.output;
  std::ifstream in(out / "episodes.jsonl");
  std::set<int> seen;
  size_t lines = 0;
  for (std::string line; std::getline(in, line); ++lines) seen.insert(nlohmann::json::parse(line).at("index").get<int>());
  EXPECT_EQ(lines, 360u);
  EXPECT_EQ(seen.size(), 360u) << "no episode lost or duplicated";
  EXPECT_TRUE(fs::exists(out / "summary.json"));
  fs::remove_all(out);
}

TEST(Reliability, InteractiveSaysWhatItTookALineToBe) {
  const fs::path script = Temp("script.txt"), images = Temp("interactive");
  std::ofstream(script) << "the target is in the lower left\nMove the top block to the left.\nquit\n";
  const CliRun r = Blocks("interactive --models " + (Models() / "m5").string() + " --split dev --index 0 --out " +
                          images.string() + DataFlag() + " < " + script.string());
  EXPECT_EQ(r.code, 0) << r.output;
  EXPECT_NE(r.output.find("reads like advice, but there is no instruction yet"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("instruction: Move the top block to the left."), std::string::npos) << r.output;
  fs::remove(script);
  fs::remove_all(images);
}

TEST(Reliability, OverlongAndEmptyInstructionsAndBadCommandLinesAreErrors) {
  const fs::path out = Temp("long_ep");
  const std::string e = "episode --split test --index 0 --models " + (Models() / "m2").string() + DataFlag() + " --out " + out.string();
  CliRun r = Blocks(e + " --instruction \"" + std::string(5000, 'a') + "\"");
  EXPECT_EQ(r.code, 2);
  EXPECT_NE(r.output.find("characters (at most"), std::string::npos) << r.output.substr(0, 300);
  r = Blocks(e + " --instruction \"\"");
  EXPECT_EQ(r.code, 2);
  EXPECT_NE(r.output.find("--instruction is empty"), std::string::npos) << r.output;
  r = Blocks("eval --split nope --models x");
  EXPECT_EQ(r.code, 2) << r.output;
  EXPECT_EQ(Blocks("--help").code, 0);
  EXPECT_EQ(Blocks("score --help").code, 0);
  // An unknown command with --help was answered as if it were one.
  r = Blocks("nosuch --help");
  EXPECT_EQ(r.code, 2);
  EXPECT_NE(r.output.find("'nosuch' is not a command"), std::string::npos) << r.output;
  EXPECT_FALSE(fs::exists(out));
}

// NaN passed CLI::Range (it compares with < and >) and some float options had no
// check, so `--advice-fraction nan` trained as no advice and `--final-lr nan` ended in an internal
// check. Every floating-point option of every command: NaN, infinities and absurd values are refused
// at option parsing (exit 2, nothing written), the message naming the flag and the value.
TEST(Reliability, EveryFloatOptionRefusesNanInfinityAndOutOfRangeValuesNamingTheFlag) {
  const fs::path out = Temp("float_options");
  // Otherwise valid command lines, short, so that a value let through fails the test quickly.
  const std::string o = " --out " + out.string();
  const std::string grounding = "train grounding --kind restrictive --steps 10 --eval-points 100" + o;
  const std::string baseline = "train baseline --epochs 1" + o, automatic = "train auto --epochs 1" + o;
  const std::string advice = "train advice --protocol M4 --epochs 1" + o, regions = "train regions --epochs 1" + o;
  const std::string eval = "eval --split dev --models " + out.string();  // (eval has no --out)
  const struct {
    std::string command;
    const char* flag;
  } options[] = {{grounding, "--coordinate-scale"}, {grounding, "--final-lr"},
                 {grounding + " --centred-squares --square-sampling symmetric", "--square-word-dropout"},
                 {eval, "--follow-margin"},
                 {baseline, "--lr"}, {baseline, "--weight-average"}, {baseline, "--loss-scale"},
                 {automatic, "--lr"}, {automatic, "--weight-average"}, {automatic, "--source-sigma"},
                 {automatic, "--target-sigma"}, {automatic, "--source-readout-loss"},
                 {automatic, "--target-readout-loss"}, {automatic, "--target-source-aux"},
                 {automatic, "--word-dropout"}, {automatic, "--dropout"},
                 {advice, "--lr"}, {advice, "--weight-average"}, {advice, "--advice-fraction"},
                 {advice + " --centred-squares", "--square-jitter"}, {advice + " --select-with-follow", "--follow-margin"},
                 {regions, "--lr"}, {regions, "--dropout"}};
  const auto expect_refused = [&](const std::string& args, const std::string& message) {
    const CliRun r = Blocks(args + DataFlag());
    EXPECT_EQ(r.code, 2) << args << ": " << r.output.substr(0, 400);
    EXPECT_NE(r.output.find(message), std::string::npos) << args << ": " << r.output.substr(0, 400);
    EXPECT_FALSE(fs::exists(out)) << args << ": nothing is trained or written";
    fs::remove_all(out);
  };
  for (const auto& c : options) expect_refused(c.command + " " + c.flag + " nan", std::string(c.flag) + ": 'nan' is not a finite number");
  // Infinities and finite values out of range, on a few.
  expect_refused(advice + " --advice-fraction inf", "--advice-fraction: 'inf' is not a finite number");
  expect_refused(baseline + " --loss-scale=-inf", "--loss-scale: '-inf' is not a finite number");
  expect_refused(baseline + " --lr 1e999", "--lr: '1e999' is not a finite number");
  expect_refused(grounding + " --coordinate-scale 1e308", "--coordinate-scale: 1e308 is not in (0, 10000]");
  expect_refused(grounding + " --final-lr 1.5", "--final-lr: 1.5 is not in [0, 1]");
  expect_refused(baseline + " --lr 5", "--lr: 5 is not in (0, 1]");
  expect_refused(baseline + " --weight-average 1", "--weight-average: 1 is not in [0, 0.99999]");
  expect_refused(advice + " --advice-fraction 2", "--advice-fraction: 2 is not in [0, 1]");
  expect_refused(eval + " --follow-margin 1e300", "--follow-margin: 1e300 is not in [0, 0.8]");
  expect_refused(automatic + " --target-sigma 1e9", "--target-sigma: 1e9 is not in [0.01, 100]");
}

// ---- Runs, folders, the corpus and JSON files -------------------------

std::string ReadAll(const fs::path& f) {
  std::ifstream in(f, std::ios::binary);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

// A copy of the corpus folder to damage (the shared one is read-only), with or without its SHA256SUMS.
fs::path CorpusCopy(const std::string& name, bool with_sums) {
  const fs::path d = Temp(name);
  fs::create_directories(d);
  for (const char* f : {"trainset_blank.json.gz", "devset_blank.json.gz", "testset_blank.json.gz"})
    fs::copy_file(blocks::testing::DataDir() / f, d / f);
  if (with_sums) fs::copy_file(blocks::testing::DataDir() / "SHA256SUMS", d / "SHA256SUMS");
  for (const auto& e : fs::directory_iterator(d)) fs::permissions(e.path(), fs::perms::owner_write, fs::perm_options::add);
  return d;
}

// `merge --out T` replaced a finished test run's 720 episodes by the shards' while run.json
// still described T's run; `merge s0 s1 --out s0` rewrote one of its own inputs.
TEST(Reliability, MergeNeverReplacesAnotherRunNorWritesIntoItsInputs) {
  const fs::path root = Temp("merge_out");
  const fs::path s0 = root / "s0", s1 = root / "s1", run = root / "run", merged = root / "merged";
  const std::string m = " --models " + (Models() / "m2").string() + DataFlag();
  ASSERT_EQ(Blocks("simulate --split dev --shard 0/2 --out " + s0.string() + m).code, 0);
  ASSERT_EQ(Blocks("simulate --split dev --shard 1/2 --out " + s1.string() + m).code, 0);
  ASSERT_EQ(Blocks("simulate --split dev --shard 0/3 --out " + run.string() + m).code, 0);
  const std::string run_episodes = ReadAll(run / "episodes.jsonl"), s0_episodes = ReadAll(s0 / "episodes.jsonl");
  const std::string shards = "merge " + s0.string() + " " + s1.string() + " --out ";
  CliRun r = Blocks(shards + run.string());
  EXPECT_EQ(r.code, 2) << r.output;
  EXPECT_NE(r.output.find(run.string() + " holds a simulate run"), std::string::npos) << r.output;
  EXPECT_EQ(ReadAll(run / "episodes.jsonl"), run_episodes) << "the run's episodes are untouched";
  // Into one of its inputs, however spelled: as given, with "..", through a symlink.
  fs::create_directory_symlink(s0, root / "link");
  for (const fs::path& out : {s0, root / "s1" / ".." / "s0", root / "link", s0 / "inside", root}) {
    r = Blocks(shards + out.string());
    EXPECT_EQ(r.code, 2) << out << ": " << r.output;
    EXPECT_NE(r.output.find("shard"), std::string::npos) << r.output;
  }
  r = Blocks("merge " + (root / "link").string() + " " + s1.string() + " --out " + s0.string());
  EXPECT_EQ(r.code, 2) << r.output;
  r = Blocks("merge " + s0.string() + " " + (root / "link").string() + " --out " + merged.string());
  EXPECT_EQ(r.code, 2) << r.output;
  EXPECT_NE(r.output.find("are one folder"), std::string::npos) << r.output;
  EXPECT_EQ(ReadAll(s0 / "episodes.jsonl"), s0_episodes) << "the shard is untouched";
  EXPECT_FALSE(fs::exists(s0 / "inside"));
  // A folder of the user's own is never replaced.
  const fs::path mine = root / "mine";
  fs::create_directories(mine);
  std::ofstream(mine / "notes.txt") << "mine";
  r = Blocks(shards + mine.string());
  EXPECT_EQ(r.code, 2) << r.output;
  EXPECT_TRUE(fs::exists(mine / "notes.txt"));
  // A new folder, then the same merge again (in any order of its shards): an earlier merge of the
  // very same inputs is replaced; one of other shards is not.
  r = Blocks(shards + merged.string());
  ASSERT_EQ(r.code, 0) << r.output;
  EXPECT_EQ(CountLines(merged / "episodes.jsonl"), 360u);
  r = Blocks("merge " + s1.string() + " " + s0.string() + " --out " + merged.string());
  EXPECT_EQ(r.code, 0) << r.output;
  r = Blocks("merge " + s0.string() + " --allow-partial --out " + merged.string());
  EXPECT_EQ(r.code, 2) << r.output;
  EXPECT_NE(r.output.find("is a merge of other shards"), std::string::npos) << r.output;
  EXPECT_EQ(CountLines(merged / "episodes.jsonl"), 360u);
  // And the merged folder is not a shard to simulate into.
  r = Blocks("simulate --split dev --shard 0/2 --out " + merged.string() + m);
  EXPECT_EQ(r.code, 2) << r.output;
  EXPECT_NE(r.output.find("holds another run: a merge run"), std::string::npos) << r.output;
  fs::remove_all(root);
}

// A merged folder had no pictures; it carries the shards' images and
// animations, and its records and `blocks view` name the merged copies.
TEST(Reliability, MergeCarriesTheShardsImagesAndAnimations) {
  const fs::path root = Temp("merge_images");
  const fs::path s0 = root / "s0", s1 = root / "s1", merged = root / "merged";
  const std::string m = " --images --animate --models " + (Models() / "m2").string() + DataFlag();
  ASSERT_EQ(Blocks("simulate --split dev --shard 0/120 --out " + s0.string() + m).code, 0);
  ASSERT_EQ(Blocks("simulate --split dev --shard 1/120 --out " + s1.string() + m).code, 0);
  const CliRun r = Blocks("merge " + s0.string() + " " + s1.string() + " --allow-partial --out " + merged.string());
  ASSERT_EQ(r.code, 0) << r.output;
  std::ifstream in(merged / "episodes.jsonl");
  int episodes = 0;
  for (std::string line; std::getline(in, line); ++episodes) {
    const auto rec = nlohmann::json::parse(line);
    const int i = rec["index"].get<int>();
    ASSERT_EQ(rec["images"].size(), 2u) << line.substr(0, 200);
    for (const auto& [k, ext] : {std::pair{0, ".png"}, std::pair{1, ".gif"}}) {
      const fs::path img = rec["images"][k].get<std::string>();
      EXPECT_EQ(img, merged / "images" / ("episode_" + std::to_string(i) + ext));
      ASSERT_TRUE(fs::exists(img)) << img;
      const fs::path shard = (i % 120 == 0 ? s0 : s1) / "images" / img.filename();
      EXPECT_EQ(ReadAll(img), ReadAll(shard)) << img;
    }
  }
  EXPECT_EQ(episodes, 6);
  const CliRun v = Blocks("view " + merged.string());
  ASSERT_EQ(v.code, 0) << v.output;
  const std::string page = ReadAll(merged / "view" / "data.js");  // the viewer's rows
  EXPECT_NE(page.find("images/episode_0.png"), std::string::npos);
  EXPECT_NE(page.find("images/episode_241.gif"), std::string::npos);
  fs::remove_all(root);
}

// `train baseline --epochs 5` killed with SIGKILL after an epoch or two; eval, episode,
// simulate, task and interactive then ran on the epoch-N files as if the training had finished.
TEST(Reliability, ModelsOfAKilledTrainingAreRefusedNamingTheEpochsUnlessAllowed) {
  const fs::path root = Temp("killed_train");
  const fs::path u = root / "u";
  const std::string train = "train baseline --epochs 5 --threads 2 --out " + u.string() + DataFlag();
  const int pid = Spawn(train);
  ASSERT_GT(pid, 0);
  // Both models' first epochs checkpointed, then the kill, mid-way through a later epoch.
  for (int i = 0; i < blocks::testing::kWaitSeconds * 100 && kill(pid, 0) == 0 &&
                  !(fs::exists(u / "source.ckpt") && fs::exists(u / "target.ckpt"));
       ++i)
    usleep(10000);
  kill(pid, SIGKILL);
  WaitGone(pid);
  ASSERT_TRUE(fs::exists(u / "source.blkm") && fs::exists(u / "target.blkm")) << "the kill came before the first models";
  ASSERT_FALSE(fs::exists(u / "train_log.json")) << "the training finished before the kill";
  const std::string models = " --models " + u.string() + DataFlag();
  const std::vector<std::string> uses = {
      "eval --split dev" + models,
      "episode --split dev --index 0 --out " + (root / "ep").string() + models,
      "simulate --split dev --shard 0/40 --out " + (root / "sim").string() + models,
      "task --split dev --index 0 --no-images --out " + (root / "task").string() + models,
      "interactive --split dev --index 0 < /dev/null" + models};
  for (const auto& use : uses) {
    CliRun r = Blocks(use);
    EXPECT_EQ(r.code, 2) << use << ": " << r.output;
    EXPECT_NE(r.output.find(u.string() + ": the training of its models did not finish (source model: "), std::string::npos)
        << use << ": " << r.output;
    EXPECT_NE(r.output.find(" of 5 epochs done"), std::string::npos) << r.output;
    EXPECT_NE(r.output.find("no train_log.json"), std::string::npos) << r.output;
    EXPECT_NE(r.output.find("--allow-unfinished"), std::string::npos) << r.output;
    r = Blocks(use + " --allow-unfinished");
    EXPECT_EQ(r.code, 0) << use << ": " << r.output;
    EXPECT_NE(r.output.find("warning: " + u.string() + ": the training of its models did not finish"), std::string::npos)
        << use << ": " << r.output;
  }
  // (simulate --whole-tasks loads its models through the same check: refused too, not run here for time.)
  CliRun w = Blocks("simulate --split dev --whole-tasks --out " + (root / "whole").string() + models);
  EXPECT_EQ(w.code, 2) << w.output;
  EXPECT_NE(w.output.find("did not finish"), std::string::npos) << w.output;
  // The same train command finishes it; then it is used without a word.
  ASSERT_EQ(Blocks(train).code, 0);
  CliRun r = Blocks(uses[0]);
  EXPECT_EQ(r.code, 0) << r.output;
  EXPECT_EQ(r.output.find("did not finish"), std::string::npos) << r.output;
  // A later run asking for more epochs, killed: the log of the earlier 5 no longer covers the models.
  const int more = Spawn("train baseline --epochs 60 --threads 2 --out " + u.string() + DataFlag());
  const auto stamp = fs::last_write_time(u / "target.ckpt");
  for (int i = 0; i < blocks::testing::kWaitSeconds * 100 && kill(more, 0) == 0 && fs::last_write_time(u / "target.ckpt") == stamp; ++i)
    usleep(10000);
  kill(more, SIGKILL);
  WaitGone(more);
  r = Blocks(uses[0]);
  EXPECT_EQ(r.code, 2) << r.output;
  EXPECT_NE(r.output.find("of 60 epochs done"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("train_log.json is of an earlier run of 5 epochs"), std::string::npos) << r.output;
  fs::remove_all(root);
}

// `simulate` and `simulate --whole-tasks` into one folder overwrote each other's summary.json.
TEST(Reliability, ASimulateAndAWholeTaskRunNeverShareAFolder) {
  const fs::path root = Temp("two_runs");
  const fs::path single = root / "single", whole = root / "whole";
  const std::string m = " --split dev --jobs 2 --models " + (Models() / "m2").string() + DataFlag();
  ASSERT_EQ(Blocks("simulate --shard 0/40 --out " + single.string() + m).code, 0);
  const std::string summary = ReadAll(single / "summary.json");
  CliRun r = Blocks("simulate --whole-tasks --out " + single.string() + m);
  EXPECT_EQ(r.code, 2) << r.output;
  EXPECT_NE(r.output.find(single.string() + " holds another run: a simulate run"), std::string::npos) << r.output;
  EXPECT_EQ(ReadAll(single / "summary.json"), summary);
  EXPECT_FALSE(fs::exists(single / "tasks.json"));
  ASSERT_EQ(Blocks("simulate --whole-tasks --out " + whole.string() + m).code, 0);
  const std::string tasks = ReadAll(whole / "tasks.json");
  r = Blocks("simulate --shard 0/40 --out " + whole.string() + m);
  EXPECT_EQ(r.code, 2) << r.output;
  EXPECT_NE(r.output.find(whole.string() + " holds another run: a simulate --whole-tasks run"), std::string::npos) << r.output;
  EXPECT_FALSE(fs::exists(whole / "episodes.jsonl"));
  // The same whole-task run again writes its own folder again; another model's is refused.
  EXPECT_EQ(Blocks("simulate --whole-tasks --out " + whole.string() + m).code, 0);
  EXPECT_EQ(ReadAll(whole / "tasks.json"), tasks);
  r = Blocks("simulate --whole-tasks --protocol M5 --out " + whole.string() + " --split dev --models " + (Models() / "m5").string() +
             DataFlag());
  EXPECT_NE(r.output.find("holds another run"), std::string::npos) << r.output;
  EXPECT_EQ(r.code, 2) << r.output;
  EXPECT_EQ(ReadAll(whole / "tasks.json"), tasks);
  // A folder of an older version (its files without run.json) is not taken over either.
  fs::remove(whole / "run.json");
  r = Blocks("simulate --shard 0/40 --out " + whole.string() + m);
  EXPECT_EQ(r.code, 2) << r.output;
  EXPECT_NE(r.output.find("holds another run's files (summary.json, tasks.json)"), std::string::npos) << r.output;
  fs::remove_all(root);
}

// A dev file cut to its first two tasks loaded 180 of 360 instructions with exit 0, and
// SHA256SUMS beside the data was read only by fetch_data.sh.
TEST(Reliability, AShortOrDamagedCorpusIsRefusedOrAtLeastCounted) {
  const fs::path d = CorpusCopy("short_corpus", true);
  ASSERT_EQ(blocks::testing::RunShell("zcat " + (blocks::testing::DataDir() / "devset_blank.json.gz").string() + " | head -n 2 | gzip > " +
                                      (d / "devset_blank.json.gz").string()).code, 0);
  CliRun r = Blocks("data stats --data " + d.string());
  EXPECT_EQ(r.code, 2) << r.output;
  EXPECT_NE(r.output.find((d / "devset_blank.json.gz").string() + ": its SHA-256 ("), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("--no-verify"), std::string::npos) << r.output;
  r = Blocks("data verify --data " + d.string());
  EXPECT_EQ(r.code, 2) << r.output;
  EXPECT_NE(r.output.find("devset_blank.json.gz     MISMATCH"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("devset_blank.json.gz: 180 instructions in 20 moves, published 360 in 40"), std::string::npos) << r.output;
  // --no-verify before or after the command's name: loaded, with the counts against the published ones.
  for (const std::string& args : {"--no-verify data stats --data " + d.string(), "data stats --no-verify --data " + d.string(),
                                  "eval --no-verify --split dev --models " + (Models() / "m2").string() + " --data " + d.string()}) {
    r = Blocks(args);
    EXPECT_EQ(r.code, 0) << args << ": " << r.output;
    EXPECT_NE(r.output.find("warning: " + (d / "devset_blank.json.gz").string() +
                            ": 180 instructions in 20 moves, the published dev split has 360 in 40 (not verified: --no-verify)"),
              std::string::npos)
        << args << ": " << r.output;
  }
  // Without SHA256SUMS the short file is not silent either.
  fs::remove(d / "SHA256SUMS");
  r = Blocks("data stats --data " + d.string());
  EXPECT_EQ(r.code, 0) << r.output;
  EXPECT_NE(r.output.find("the published dev split has 360 in 40 (not verified: no SHA256SUMS beside it)"), std::string::npos)
      << r.output;
  r = Blocks("data verify --data " + d.string());
  EXPECT_EQ(r.code, 2) << r.output;
  EXPECT_NE(r.output.find("no SHA256SUMS"), std::string::npos) << r.output;
  // The published corpus verifies.
  r = Blocks("data verify" + DataFlag());
  EXPECT_EQ(r.code, 0) << r.output;
  EXPECT_NE(r.output.find("corpus verified"), std::string::npos) << r.output;
  r = Blocks("data stats" + DataFlag());
  EXPECT_EQ(r.code, 0) << r.output;
  EXPECT_EQ(r.output.find("warning"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("720 instructions in 80 moves (published: 720 in 80), verified against SHA256SUMS"), std::string::npos)
      << r.output;
  fs::remove_all(d);
}

// SHA256SUMS naming a FIFO or /dev/zero made `data verify` read forever; "../" and absolute names
// were hashed and printed.
TEST(Reliability, DataVerifyReadsOnlyRegularFilesNamedPlainlyInsideTheDataFolder) {
  const fs::path d = CorpusCopy("sums_corpus", true);
  const std::string sums = ReadAll(d / "SHA256SUMS");
  const std::string zeros(64, '0');
  ASSERT_EQ(mkfifo((d / "fifo").c_str(), 0644), 0);
  fs::create_symlink("/dev/zero", d / "zero");
  std::ofstream(d / "SHA256SUMS", std::ios::trunc) << sums << zeros << "  fifo\n" << zeros << "  zero\n";
  const std::string verify = "timeout 60 " + std::string(BLOCKS_BINARY) + " data verify --data " + d.string();
  CliRun r = blocks::testing::RunShell(verify);
  EXPECT_EQ(r.code, 2) << r.output;
  EXPECT_NE(r.output.find("SHA256SUMS:7: " + (d / "fifo").string() + ": not a regular file (a FIFO)"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("SHA256SUMS:8: " + (d / "zero").string() + ": a symbolic link, not a regular file"), std::string::npos)
      << r.output;
  for (const std::string& name : {std::string("../../../../etc/passwd"), std::string("/etc/passwd"), std::string("sub/x"),
                                  std::string(".."), std::string("a\tb")}) {
    std::ofstream(d / "SHA256SUMS", std::ios::trunc) << sums << zeros << "  " << name << "\n";
    r = blocks::testing::RunShell(verify);
    EXPECT_EQ(r.code, 2) << name << ": " << r.output;
    EXPECT_NE(r.output.find("SHA256SUMS:7: '"), std::string::npos) << name << ": " << r.output;
    EXPECT_NE(r.output.find("is not a plain file name inside the data folder"), std::string::npos) << name << ": " << r.output;
    EXPECT_EQ(r.output.find("root:"), std::string::npos) << r.output;
  }
  // A name listed twice, and a malformed line: named by line, for every command that verifies.
  std::ofstream(d / "SHA256SUMS", std::ios::trunc) << sums << sums.substr(0, sums.find('\n') + 1);
  r = blocks::testing::RunShell(verify);
  EXPECT_EQ(r.code, 2) << r.output;
  EXPECT_NE(r.output.find("SHA256SUMS:7: devset.json.gz is listed twice (first on line 1)"), std::string::npos) << r.output;
  std::ofstream(d / "SHA256SUMS", std::ios::trunc) << sums << zeros << " devset.json.gz\n";
  r = Blocks("data stats --data " + d.string());
  EXPECT_EQ(r.code, 2) << r.output;
  EXPECT_NE(r.output.find("SHA256SUMS:7: not a checksum line"), std::string::npos) << r.output;
  fs::remove_all(d);
}

// A split holding a task twice, or a test task copied into dev, was loaded as it was (at most a
// count warning that never said "twice"); cv pooled the copy into both a fold's held-out and training sets.
TEST(Reliability, ATaskTwiceInTheCorpusIsRefusedNamingBothPlaces) {
  const fs::path d = CorpusCopy("twice_corpus", false);
  const std::string dev = (d / "devset_blank.json.gz").string(), test = (d / "testset_blank.json.gz").string();
  const std::string data = blocks::testing::DataDir().string();
  ASSERT_EQ(blocks::testing::RunShell("(zcat " + data + "/devset_blank.json.gz; zcat " + data + "/devset_blank.json.gz | head -n 1) | gzip > " + dev).code, 0);
  CliRun r = Blocks("--no-verify data stats --data " + d.string());
  EXPECT_EQ(r.code, 2) << r.output;
  EXPECT_NE(r.output.find(dev + ":5: task 'final_2' is given twice in the split (first at line 1)"), std::string::npos) << r.output;
  // A test task copied into dev (the counts then are not the published ones either way).
  ASSERT_EQ(blocks::testing::RunShell("(zcat " + data + "/devset_blank.json.gz; zcat " + data + "/testset_blank.json.gz | sed -n 3p) | gzip > " + dev).code, 0);
  const std::string both = test + ":3: task 'final_6' is also in the dev split (" + dev + ":5, the same name)";
  for (const std::string& args : {std::string("data stats"), std::string("data verify"),
                                  "cv --folds 2 --epochs 1 --out " + (d / "cv").string()}) {
    r = Blocks("--no-verify " + args + " --data " + d.string());
    EXPECT_EQ(r.code, 2) << args << ": " << r.output;
    EXPECT_NE(r.output.find(both), std::string::npos) << args << ": " << r.output;
  }
  EXPECT_FALSE(fs::exists(d / "cv" / "models"));
  fs::remove_all(d);
}

// `eval --models D D` (or D and a copy of D) reported one model as "2 seeds, +- 0.00"; `compare
// --model-a` averaged a file's duplicated rows as seeds.
TEST(Reliability, OneModelGivenTwiceIsRefusedByEvalAndCompare) {
  const fs::path dir = Temp("twice_models");
  fs::create_directories(dir);
  const fs::path m2 = Models() / "m2", copy = dir / "m2_copy", rows = dir / "rows.json";
  fs::copy(m2, copy, fs::copy_options::recursive);
  for (const std::string& second : {m2.string() + "/", m2.string() + "/../m2", copy.string()}) {
    const CliRun r = Blocks("eval --split dev --models " + m2.string() + " " + second + DataFlag());
    EXPECT_EQ(r.code, 2) << second << ": " << r.output;
    EXPECT_NE(r.output.find("--models: " + m2.string() + " and " + second), std::string::npos) << r.output;
    EXPECT_EQ(r.output.find("2 seeds"), std::string::npos) << r.output;
  }
  EXPECT_NE(Blocks("eval --split dev --models " + m2.string() + " " + copy.string() + DataFlag()).output.find("hold the same models"),
            std::string::npos);
  CliRun r = Blocks("eval --split dev --models " + m2.string() + " --json " + rows.string() + DataFlag());
  ASSERT_EQ(r.code, 0) << r.output;
  nlohmann::json j = nlohmann::json::parse(std::ifstream(rows));
  // The same row twice (as an eval of D D wrote it), then under another folder's name (a copy).
  j["rows"].push_back(j["rows"][0]);
  std::ofstream(dir / "twice.json") << j.dump();
  j["rows"][1]["dir"] = copy.string();
  std::ofstream(dir / "copy.json") << j.dump();
  for (const char* f : {"twice.json", "copy.json"}) {
    r = Blocks("compare " + rows.string() + " " + (dir / f).string() + " --model-b M2");
    EXPECT_EQ(r.code, 2) << f << ": " << r.output;
    EXPECT_NE(r.output.find("--model-b M2: " + (dir / f).string() + " holds one model twice (rows 0 and 1"), std::string::npos)
        << r.output;
  }
  fs::remove_all(dir);
}

// `compare` took per-instruction errors of 1e308: its intervals overflowed and --json wrote
// "ci95": [-1.0, null].
TEST(Reliability, CompareRefusesAbsurdPerInstructionErrorsNamingTheIndex) {
  const fs::path dir = Temp("absurd_errors");
  fs::create_directories(dir);
  const fs::path rows = dir / "rows.json", out = dir / "diff.json";
  CliRun r = Blocks("eval --split dev --models " + (Models() / "m2").string() + " --json " + rows.string() + DataFlag());
  ASSERT_EQ(r.code, 0) << r.output;
  for (const double absurd : {1e308, 1e7}) {
    nlohmann::json j = nlohmann::json::parse(std::ifstream(rows));
    j["rows"][0]["target"]["errors"][7] = absurd;
    // Its stated figures made to agree, as a careful forger would.
    std::vector<double> v = j["rows"][0]["target"]["errors"].get<std::vector<double>>();
    double sum = 0;
    for (const double e : v) sum += e;
    j["rows"][0]["target"]["mean"] = sum / static_cast<double>(v.size());
    std::ofstream(dir / "absurd.json", std::ios::trunc) << j.dump();
    r = Blocks("compare " + rows.string() + " " + (dir / "absurd.json").string() + " --json " + out.string());
    EXPECT_EQ(r.code, 2) << r.output;
    EXPECT_NE(r.output.find((dir / "absurd.json").string() + ": rows[0].target.errors[7] is not a distance (finite, 0 to 1e6 block "
                                                           "lengths)"),
              std::string::npos)
        << r.output;
    EXPECT_FALSE(fs::exists(out));
  }
  // Within the bound: compared, and no figure is written as null.
  r = Blocks("compare " + rows.string() + " " + rows.string() + " --json " + out.string());
  EXPECT_EQ(r.code, 0) << r.output;
  EXPECT_EQ(ReadAll(out).find("null"), std::string::npos) << ReadAll(out);
  fs::remove_all(dir);
}

// `render --view both --out D`, then a render of another board `--view top --out D`, left the
// first board's perspective.png beside the second's top.png.
TEST(Reliability, ARenderFolderHoldsOneRendersFilesOnly) {
  const fs::path dir = Temp("render_folder");
  fs::create_directories(dir);
  const fs::path out = dir / "r";
  CliRun r = Blocks("render --split dev --index 1 --view both --width 64 --height 64 --out " + out.string() + DataFlag());
  ASSERT_EQ(r.code, 0) << r.output;
  EXPECT_TRUE(fs::exists(out / "perspective.png"));
  r = Blocks("render --split dev --index 5 --view top --width 64 --height 64 --out " + out.string() + "/" + DataFlag());
  ASSERT_EQ(r.code, 0) << r.output;
  std::set<std::string> files;
  for (const auto& e : fs::directory_iterator(out)) files.insert(e.path().filename().string());
  EXPECT_EQ(files, (std::set<std::string>{"render.json", "top.png"}));
  const auto record = nlohmann::json::parse(std::ifstream(out / "render.json"));
  EXPECT_EQ(record["index"], 5);
  EXPECT_EQ(record["views"], nlohmann::json::array({"top"}));
  for (const auto& e : fs::directory_iterator(dir)) EXPECT_EQ(e.path().filename(), "r") << "left beside it: " << e.path();
  // A folder of anything else is refused, never emptied; a failed render leaves the earlier one.
  const fs::path mine = dir / "mine";
  fs::create_directories(mine);
  std::ofstream(mine / "notes.txt") << "mine";
  r = Blocks("render --split dev --index 5 --out " + mine.string() + DataFlag());
  EXPECT_EQ(r.code, 2) << r.output;
  EXPECT_NE(r.output.find(mine.string() + " exists and is not an output folder of this command (no render.json)"), std::string::npos)
      << r.output;
  EXPECT_EQ(ReadAll(mine / "notes.txt"), "mine");
  r = Blocks("render --split dev --index 5 --width 0 --out " + out.string() + DataFlag());
  EXPECT_EQ(r.code, 2) << r.output;
  EXPECT_TRUE(fs::exists(out / "top.png"));
  EXPECT_EQ(Blocks("render --split dev --index 5 --out ." + DataFlag()).code, 2);
  fs::remove_all(dir);
}

// A name that is not UTF-8 in JSON output gave nlohmann's raw "type_error.316"; an index past
// int64 in a predictions file or a record was reported as -1 (or another number); "--shard 01/2"
// claimed a folder as another run than "1/2".
TEST(Reliability, NamesThatAreNotUtf8HugeIndicesAndShardSpellingsAreHandledAsGiven) {
  const fs::path dir = Temp("as_given");
  fs::create_directories(dir);
  const fs::path odd = dir / "m2\xff";
  fs::copy(Models() / "m2", odd, fs::copy_options::recursive);
  CliRun r = Blocks("eval --split dev --models '" + odd.string() + "' --json " + (dir / "e.json").string() + DataFlag());
  EXPECT_EQ(r.code, 0) << r.output;
  EXPECT_EQ(r.output.find("type_error"), std::string::npos) << r.output;
  const std::string written = ReadAll(dir / "e.json");
  EXPECT_TRUE(nlohmann::json::accept(written));
  EXPECT_NE(written.find("m2\xef\xbf\xbd"), std::string::npos) << "the byte is written as U+FFFD";
  r = Blocks("episode --models " + (Models() / "m2").string() + " --split dev --index 3 --size 64 --instruction 'move the \xff block' --out " +
             (dir / "ep").string() + DataFlag());
  EXPECT_EQ(r.code, 0) << r.output;
  EXPECT_TRUE(nlohmann::json::accept(ReadAll(dir / "ep" / "episode.json")));
  for (const char* index : {"18446744073709551615", "99999999999"}) {
    std::ofstream(dir / "p.jsonl", std::ios::trunc) << "{\"split\": \"dev\", \"index\": " << index
                                                    << ", \"source\": [0, 0.0762, 0], \"target\": [0, 0.0762, 0]}\n";
    r = Blocks("score --split dev --predictions " + (dir / "p.jsonl").string() + " --out " + (dir / "s").string() + DataFlag());
    EXPECT_EQ(r.code, 2) << r.output;
    EXPECT_NE(r.output.find("p.jsonl:1: index " + std::string(index) + " outside the dev split (0..359)"), std::string::npos) << r.output;
  }
  r = Blocks("simulate --models " + (Models() / "m2").string() + " --split dev --shard 0/90 --out " + (dir / "sim").string() + DataFlag());
  ASSERT_EQ(r.code, 0) << r.output;
  for (const char* shard : {"00/90", "+0/90", "0/090", " 0/90"}) {
    r = Blocks("simulate --models " + (Models() / "m2").string() + " --split dev --shard '" + shard + "' --out " + (dir / "sim").string() + DataFlag());
    EXPECT_EQ(r.code, 2) << shard << ": " << r.output;
    EXPECT_NE(r.output.find("written in digits without leading zeros"), std::string::npos) << r.output;
  }
  // A record's index past int: named as written, by the line, never narrowed.
  const std::string log = ReadAll(dir / "sim" / "episodes.jsonl");
  nlohmann::json first = nlohmann::json::parse(log.substr(0, log.find('\n')));
  first["index"] = 99999999999;
  std::ofstream(dir / "sim" / "episodes.jsonl", std::ios::trunc) << first.dump() << log.substr(log.find('\n'));
  r = Blocks("simulate --models " + (Models() / "m2").string() + " --split dev --shard 0/90 --out " + (dir / "sim").string() + DataFlag());
  EXPECT_EQ(r.code, 2) << r.output;
  EXPECT_NE(r.output.find("episodes.jsonl:1: not an episode record: record: field 'index' = 99999999999 is not a whole number"),
            std::string::npos)
      << r.output;
  fs::remove_all(dir);
}

// A key given twice took the last value without a word, in every JSON file read.
TEST(Reliability, AKeyGivenTwiceIsRefusedWithFileAndLineInEveryJsonFile) {
  const fs::path root = Temp("dup_keys");
  fs::create_directories(root);
  const auto expect_refused = [](const std::string& args, const std::string& message) {
    const CliRun r = Blocks(args);
    EXPECT_EQ(r.code, 2) << args << ": " << r.output;
    EXPECT_NE(r.output.find(message), std::string::npos) << args << ": " << r.output;
  };
  // Scenes: a block's "position", the top-level "blocks", an instruction's "text".
  const fs::path scene = root / "scene.json";
  std::ofstream(scene) << "{\"format\": \"blocks-scene-1\",\n \"blocks\": [{\"position\": [0, 0.0762, 0],\n"
                          "             \"position\": [0.3, 0.0762, 0]}]}\n";
  expect_refused("render --scene " + scene.string() + " --out " + (root / "r").string(),
                 scene.string() + ":3: the key \"position\" is given twice in one object (first at line 2)");
  std::ofstream(scene) << "{\"format\": \"blocks-scene-1\", \"blocks\": [{\"position\": [0, 0.0762, 0]}],\n"
                          " \"blocks\": [{\"position\": [0.3, 0.0762, 0]}]}\n";
  expect_refused("render --scene " + scene.string() + " --out " + (root / "r").string(),
                 scene.string() + ":2: the key \"blocks\" is given twice");
  std::ofstream(scene) << "{\"format\": \"blocks-scene-1\", \"blocks\": [{\"position\": [0, 0.0762, 0]}],\n"
                          " \"instructions\": [{\"text\": \"move it left\", \"text\": \"move it right\"}]}\n";
  expect_refused("episode --scene " + scene.string() + " --models " + (Models() / "m2").string() + " --out " + (root / "e").string(),
                 scene.string() + ":2: the key \"text\" is given twice");
  EXPECT_FALSE(fs::exists(root / "r") || fs::exists(root / "e"));
  // The corpus: a task's "states" twice (second line of the file).
  const fs::path corpus = CorpusCopy("dup_corpus", false);
  ASSERT_EQ(blocks::testing::RunShell("zcat " + (blocks::testing::DataDir() / "devset_blank.json.gz").string() +
                                      " | sed '2s/^{/{\"states\": [], /' | gzip > " + (corpus / "devset_blank.json.gz").string())
                .code,
            0);
  expect_refused("data stats --data " + corpus.string(), (corpus / "devset_blank.json.gz").string() + ":2: the key \"states\" is given twice");
  // run.json (a resume), episodes.jsonl (merge), summary.json (view), train_log.json (every use of the models).
  const fs::path sim = root / "sim";
  const std::string simulate = "simulate --split dev --shard 0/40 --out " + sim.string() + " --models " + (Models() / "m2").string() + DataFlag();
  ASSERT_EQ(Blocks(simulate).code, 0);
  const std::string run = ReadAll(sim / "run.json"), summary = ReadAll(sim / "summary.json");
  std::ofstream(sim / "run.json") << run.substr(0, run.rfind('}')) << ",\n  \"split\": \"test\"\n}\n";
  expect_refused(simulate, (sim / "run.json").string() + ":");
  expect_refused(simulate, "the key \"split\" is given twice");
  std::ofstream(sim / "run.json") << run;
  std::ofstream(sim / "summary.json") << summary.substr(0, summary.rfind('}')) << ",\n  \"split\": \"test\"\n}\n";
  expect_refused("view " + sim.string(), "summary.json:");
  expect_refused("view " + sim.string(), "the key \"split\" is given twice");
  std::ofstream(sim / "summary.json") << summary;
  {
    std::ifstream in(sim / "episodes.jsonl");
    std::string first, second, rest, line;
    std::getline(in, first);
    std::getline(in, second);
    while (std::getline(in, line)) rest += line + "\n";
    in.close();
    std::ofstream(sim / "episodes.jsonl") << first << "\n{\"index\": 1, " << second.substr(1) << "\n" << rest;
  }
  expect_refused("merge " + sim.string() + " --allow-partial --out " + (root / "merged").string(),
                 (sim / "episodes.jsonl").string() + ":2: not an episode record: the key \"index\" is given twice");
  const fs::path copy = root / "m2";
  fs::copy(Models() / "m2", copy);
  const std::string log = ReadAll(copy / "train_log.json");
  std::ofstream(copy / "train_log.json") << "{\"epochs\": 7,\n" << log.substr(log.find('{') + 1);
  expect_refused("eval --split dev --models " + copy.string() + DataFlag(), (copy / "train_log.json").string() + ":");
  expect_refused("eval --split dev --models " + copy.string() + DataFlag(), "the key \"epochs\" is given twice");
  fs::remove_all(root);
  fs::remove_all(corpus);
}

// A scene instruction of 2,001 characters rendered; `table --epochs 0`
// trained the whole recipe; a byte-identical copy of the models at another path was refused on resume.
TEST(Reliability, LongInstructionsZeroEpochsAndCopiedModelsAreHandled) {
  const fs::path root = Temp("smaller");
  fs::create_directories(root);
  const fs::path scene = root / "long.json";
  std::ofstream(scene) << R"({"format": "blocks-scene-1", "blocks": [{"position": [0, 0.0762, 0]}], "instructions": [{"text": ")"
                       << std::string(2001, 'a') << "\"}]}\n";
  CliRun r = Blocks("render --scene " + scene.string() + " --out " + (root / "r").string());
  EXPECT_EQ(r.code, 2) << r.output.substr(0, 300);
  EXPECT_NE(r.output.find("instructions[0]: the instruction has 2001 characters (at most 2000)"), std::string::npos)
      << r.output.substr(0, 300);
  EXPECT_FALSE(fs::exists(root / "r"));
  for (const char* flag : {"--epochs 0", "--grounding-steps 0"}) {
    r = Blocks("table --out " + (root / "t").string() + " " + flag + DataFlag());
    EXPECT_EQ(r.code, 2) << flag << ": " << r.output;
    EXPECT_NE(r.output.find("0 is not at least 1 (leave"), std::string::npos) << r.output;
  }
  EXPECT_FALSE(fs::exists(root / "t" / "models")) << "nothing trained";
  // Resume with a byte-identical copy of the models at another path: the same run (fingerprints).
  const fs::path sim = root / "sim", copy = root / "m2_copy";
  const std::string args = "simulate --split dev --shard 0/4 --out " + sim.string() + DataFlag();
  ASSERT_EQ(Blocks(args + " --models " + (Models() / "m2").string()).code, 0);
  {
    std::ifstream in(sim / "episodes.jsonl");
    std::string kept, line;
    for (int i = 0; i < 30 && std::getline(in, line); ++i) kept += line + "\n";
    in.close();
    std::ofstream(sim / "episodes.jsonl") << kept;  // as an interrupted run leaves it
  }
  fs::copy(Models() / "m2", copy);
  r = Blocks(args + " --models " + copy.string());
  EXPECT_EQ(r.code, 0) << r.output;
  EXPECT_NE(r.output.find("the same models (every fingerprint equal) at another path"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("90 episodes, 30 already done, 60 to run"), std::string::npos) << r.output;
  EXPECT_EQ(CountLines(sim / "episodes.jsonl"), 90u);
  // Models that differ are still another run.
  r = Blocks(args + " --models " + (Models() / "m5").string() + " --protocol M5");
  EXPECT_EQ(r.code, 2) << r.output;
  fs::remove_all(root);
}

// A scene's gold target at x = 1e308 gave `model_error.target: null`, one 5 m off
// the board a 37.9 block-length error; `ground --point 1e308,0,0` printed NaN, and at (5, 0, 5)
// "move it left" moved the point right. Points must lie in the table's box.
TEST(Reliability, GoldPointsAndGroundPointsOffTheTableAreRefusedNamingThem) {
  const fs::path scene = Temp("far_target.json"), out = Temp("far_ep");
  for (const std::string x : {"1e308", "5.0"}) {
    std::ofstream(scene) << R"({"format": "blocks-scene-1", "blocks": [{"position": [0, 0.0762, 0]}, {"position": [0.4, 0.0762, 0.4]}],
      "instructions": [{"text": "Move the block on the left onto the other one.", "source": [0, 0.0762, 0], "target": [)" << x
                         << R"(, 0.0762, 0]}]})";
    const CliRun r = Blocks("episode --models " + (Models() / "m2").string() + " --scene " + scene.string() + " --out " + out.string());
    EXPECT_EQ(r.code, 2) << r.output;
    EXPECT_NE(r.output.find(scene.string() + ": instructions[0].target ("), std::string::npos) << r.output;
    EXPECT_NE(r.output.find("outside the table's box"), std::string::npos) << r.output;
    EXPECT_FALSE(fs::exists(out));
  }
  for (const std::string point : {"1e308,0,0", "5,0,5", "0,-1,0", "0,9,0"}) {
    const CliRun r = Blocks("ground --models " + (Models() / "m5").string() + " --advice 'The target is in the lower left.' --point " + point);
    EXPECT_EQ(r.code, 2) << point << ": " << r.output;
    EXPECT_NE(r.output.find("--point '" + point + "': ("), std::string::npos) << r.output;
    EXPECT_EQ(r.output.find("nan"), std::string::npos) << r.output;
  }
  EXPECT_EQ(Blocks("ground --models " + (Models() / "m5").string() + " --advice 'The target is in the lower left.' --point 0.9,0,-0.9").code, 0)
      << "the table's corner is on the table";
  fs::remove(scene);
}

// Emoji, Chinese, zero-width spaces or "!!!" all got the same all-unknown guess,
// exit 0; in `interactive` a lone NUL byte ran as an empty instruction and binary garbage became
// the instruction. Now: how many words were known, and none is refused unless allowed.
TEST(Reliability, AnInstructionWithNoKnownWordIsRefusedUnlessAllowedAndBinaryLinesAreNotRun) {
  const fs::path out = Temp("unknown_ep");
  const std::string e = "episode --split test --index 0 --models " + (Models() / "m2").string() + DataFlag() + " --out " + out.string();
  for (const std::string text : {"\xF0\x9F\x99\x82\xF0\x9F\x99\x82", "\xE5\xB7\xA6\xE4\xB8\x8B", "!!!", "\xE2\x80\x8B\xE2\x80\x8B", "florp zibble"}) {
    const CliRun r = Blocks(e + " --instruction '" + text + "'");
    EXPECT_EQ(r.code, 2) << text << ": " << r.output;
    EXPECT_NE(r.output.find("has no word these models know"), std::string::npos) << r.output;
    EXPECT_NE(r.output.find("--allow-unknown-words"), std::string::npos) << r.output;
    EXPECT_FALSE(fs::exists(out));
  }
  CliRun r = Blocks(e + " --instruction 'florp zibble' --allow-unknown-words");
  EXPECT_EQ(r.code, 0) << r.output;
  EXPECT_NE(r.output.find("instruction: 0 of 2 words known (unknown: florp, zibble)"), std::string::npos) << r.output;
  r = Blocks(e + " --instruction 'Move the florp block onto the stack.'");
  EXPECT_EQ(r.code, 0) << r.output;
  EXPECT_NE(r.output.find("instruction: 6 of 7 words known (unknown: florp)"), std::string::npos) << r.output;
  // interactive: a NUL byte, bytes that are not UTF-8, then an instruction of unknown words only.
  const fs::path script = Temp("binary.txt"), images = Temp("interactive_bin");
  {
    std::ofstream f(script, std::ios::binary);
    f << std::string(1, '\0') << "\n" << "\xff\xfe\x01garbage\x80\n" << "florp\n" << "Move the top block to the left.\nquit\n";
  }
  r = Blocks("interactive --models " + (Models() / "m2").string() + " --split dev --index 0 --out " + images.string() + DataFlag() + " < " +
             script.string());
  EXPECT_EQ(r.code, 0) << r.output;
  EXPECT_NE(r.output.find("not used: this line is not text: it holds a NUL byte"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("not used: this line is not text: it is not UTF-8 text"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("error: the instruction \"florp\" has no word these models know"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("instruction: Move the top block to the left. (7 of 7 words known)"), std::string::npos) << r.output;
  EXPECT_EQ(r.output.find("instruction: florp"), std::string::npos) << r.output;
  fs::remove(script);
  fs::remove_all(images);
  fs::remove_all(out);
}

// "The lower upper left" was read as the lower left; a phrasal verb ("wind up
// in", "set it down in") was a second region and refused; "over on the right" was corrective; in
// `interactive` a new instruction was taken as advice; nothing said what region was understood.
TEST(Reliability, AdviceIsReadAsItsWordsSayAndWhatWasReadIsPrinted) {
  const fs::path out = Temp("advice_ep");
  const std::string e = "episode --split test --index 0 --models " + (Models() / "m5").string() + DataFlag() + " --out " + out.string();
  CliRun r = Blocks(e + " --advice 'It should wind up in the lower left.'");
  EXPECT_EQ(r.code, 0) << r.output;
  EXPECT_NE(r.output.find("advice \"It should wind up in the lower left.\": read as the lower left (ignored: should, wind, up); "
                          "restrictive advice about the target, grounded as \"In the lower left.\""),
            std::string::npos)
      << r.output;
  r = Blocks(e + " --advice 'Set it down in the top right.'");
  EXPECT_EQ(r.code, 0) << r.output;
  EXPECT_NE(r.output.find("read as the upper right (ignored: set, down)"), std::string::npos) << r.output;
  r = Blocks(e + " --advice 'Over on the right.'");
  EXPECT_EQ(r.code, 0) << r.output;
  EXPECT_NE(r.output.find("read as the right half (ignored: over); restrictive advice"), std::string::npos) << r.output;
  r = Blocks(e + " --advice 'The target lies in the lower left.'");  // one of the language's own sentences: grounded as it is
  EXPECT_EQ(r.code, 0) << r.output;
  EXPECT_NE(r.output.find("read as the lower left (ignored: lies); restrictive advice about the target"), std::string::npos) << r.output;
  EXPECT_EQ(r.output.find("grounded as"), std::string::npos) << r.output;
  fs::remove_all(out);  // (a refusal leaves an earlier episode's folder as it was)
  for (const std::string bad : {"the lower upper left", "The left right corner.", "Stack the block on the top right block."}) {
    r = Blocks(e + " --advice '" + bad + "'");
    EXPECT_EQ(r.code, 2) << bad << ": " << r.output;
    EXPECT_NE(r.output.find("advice \"" + bad + "\" not understood: it "), std::string::npos) << r.output;
    EXPECT_FALSE(fs::exists(out)) << bad;
  }
  fs::remove_all(out);
  const fs::path script = Temp("advice.txt"), images = Temp("interactive_adv");
  std::ofstream(script) << "Move the top block to the left.\nit should wind up in the lower left\nthe lower upper left\n"
                           "Stack the block on the top right block.\ngo\nquit\n";
  r = Blocks("interactive --models " + (Models() / "m5").string() + " --split dev --index 0 --out " + images.string() + DataFlag() + " < " +
             script.string());
  EXPECT_EQ(r.code, 0) << r.output;
  EXPECT_NE(r.output.find("understood: restrictive advice about the target, read as the lower left (ignored: should, wind, up)"),
            std::string::npos) << r.output;
  EXPECT_NE(r.output.find("advice \"the lower upper left\" not understood: it contradicts itself"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("this reads like an instruction, not advice: taken as a new instruction"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("instruction: Stack the block on the top right block."), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("executed: block"), std::string::npos) << r.output;
  fs::remove(script);
  fs::remove_all(images);
}

}  // namespace test_reliability
