// Loading the real corpus, the tokenizer, the metric and malformed-input errors.
#include <gtest/gtest.h>

#include <fstream>

#include "data_dir.h"
#include "blocks/learn/data.h"
#include "blocks/learn/json_strict.h"
#include "blocks/learn/metric.h"
#include "blocks/learn/tokenizer.h"
#include "temp_dir.h"

namespace blocks::learn {
namespace test_data {

namespace fs = std::filesystem;

using blocks::testing::DataDir;

TEST(Data, SplitCountsAreThePublishedOnes) {
  for (const auto& [name, n, moves] : std::vector<std::tuple<std::string, size_t, size_t>>{
           {"train", 2493, 277}, {"dev", 360, 40}, {"test", 720, 80}}) {
    const Split s = LoadSplit(DataDir(), name);
    EXPECT_EQ(s.examples.size(), n) << name;
    EXPECT_EQ(s.moves.size(), moves) << name;
    for (const auto& [b, e] : s.moves) EXPECT_EQ(e - b, 9) << name;
    for (const auto& ex : s.examples) {
      EXPECT_EQ(ex.world.num_blocks, 10);
      EXPECT_GT((ex.source - ex.target).norm(), 0.0);
    }
  }
}

TEST(Data, FarthestMovedBlockIsTakenInTheFinal13Quirk) {
  const Split s = LoadSplit(DataDir(), "train");
  int found = 0;
  for (const auto& ex : s.examples) {
    if (ex.task.find("final_13") != std::string::npos && ex.move == 2) {
      EXPECT_EQ(ex.moved_block, 9);
      EXPECT_GT(BlockDistance(ex.source, ex.target), 5.0);
      ++found;
    }
  }
  EXPECT_EQ(found, 9);
}

TEST(Data, BoardCentreBaselineOnTest) {
  const Split s = LoadSplit(DataDir(), "test");
  std::vector<double> es, et;
  const Eigen::Vector3d centre(0, kBlockSide / 2, 0);
  for (const auto& ex : s.examples) {
    es.push_back(BlockDistance(centre, ex.source));
    et.push_back(BlockDistance(centre, ex.target));
  }
  // Reference values computed independently (Python) from the same files.
  EXPECT_NEAR(Summarize(es).mean, 4.0580, 1e-3);
  EXPECT_NEAR(Summarize(es).median, 4.3090, 1e-3);
  EXPECT_NEAR(Summarize(et).mean, 4.0717, 1e-3);
  EXPECT_NEAR(Summarize(et).median, 4.0772, 1e-3);
}

TEST(Metric, MedianOfEvenCountIsMeanOfMiddlePair) {
  const auto s = Summarize({4.0, 1.0, 3.0, 2.0});
  EXPECT_DOUBLE_EQ(s.median, 2.5);
  EXPECT_DOUBLE_EQ(s.mean, 2.5);
  EXPECT_DOUBLE_EQ(Summarize({5.0, 1.0, 2.0}).median, 2.0);
  EXPECT_THROW(Summarize({}), std::invalid_argument);
  EXPECT_DOUBLE_EQ(BlockDistance({0, 0, 0}, {0.1524, 0, 0}), 1.0);
}

TEST(Tokenizer, LowerCasesAndSplitsPunctuation) {
  EXPECT_EQ(Tokenize("Move the block's TOP, then stop."),
            (std::vector<std::string>{"move", "the", "block", "'", "s", "top", ",", "then", "stop", "."}));
  EXPECT_TRUE(Tokenize("  \t").empty());
  const Vocabulary v = Vocabulary::Build({{"a", "b", "a"}, {"c", "a", "b"}}, 2);
  EXPECT_EQ(v.size(), 3);  // <unk>, a, b
  EXPECT_EQ(v.Id("c"), Vocabulary::kUnknown);
  EXPECT_EQ(v.Id("never"), Vocabulary::kUnknown);
  EXPECT_NE(v.Id("a"), Vocabulary::kUnknown);
}

class MalformedData : public ::testing::Test {
 protected:
  fs::path Write(const std::string& text) {
    const fs::path p = blocks::testing::FreshTemp("blocks_test_", std::to_string(::testing::UnitTest::GetInstance()->random_seed()) + "_" +
                                                                   ::testing::UnitTest::GetInstance()->current_test_info()->name() + ".jsonl");
    std::ofstream(p) << text;
    return p;
  }
  std::string ErrorOf(const std::string& text) {
    const fs::path p = Write(text);
    try {
      LoadSplitFile(p, "x");
    } catch (const std::runtime_error& e) {
      fs::remove(p);
      return e.what();
    }
    fs::remove(p);
    return "";
  }
  static std::string Task(const std::string& state0, const std::string& note) {
    return R"({"states": [)" + state0 + R"(, [[0.5, 0.0762, 0.5]]], "notes": [{"start": 0, "finish": 1, "notes": [)" +
           note + "]}]}";
  }
};

TEST_F(MalformedData, ValidFileLoads) {
  const fs::path p = Write(Task("[[0.0, 0.0762, 0.0]]", R"("move it")") + "\n");
  EXPECT_EQ(LoadSplitFile(p, "x").examples.size(), 1u);
  fs::remove(p);
}

TEST_F(MalformedData, BadJsonNamesFileAndLine) {
  const std::string e = ErrorOf(Task("[[0.0, 0.0762, 0.0]]", R"("ok")") + "\n{not json\n");
  EXPECT_NE(e.find(":2: malformed JSON"), std::string::npos) << e;
}

TEST_F(MalformedData, EmptyInstructionIsAnError) {
  const std::string e = ErrorOf(Task("[[0.0, 0.0762, 0.0]]", R"("  ")") + "\n");
  EXPECT_NE(e.find(":1: move 0: instruction 0 is empty"), std::string::npos) << e;
}

TEST_F(MalformedData, NonFiniteAndNonNumericCoordinatesAreErrors) {
  // JSON has no NaN literal; an overflowing number is the way a non-finite value arrives.
  const std::string e = ErrorOf(Task("[[1e999, 0.0762, 0.0]]", R"("a")"));
  EXPECT_NE(e.find(":1: malformed JSON"), std::string::npos) << e;
  EXPECT_NE(e.find("overflow"), std::string::npos) << e;
  EXPECT_NE(ErrorOf(Task("[[\"x\", 0.0762, 0.0]]", R"("a")")).find("non-numeric"), std::string::npos);
  EXPECT_NE(ErrorOf(Task("[[0.0, 0.0762]]", R"("a")")).find("not an [x, y, z]"), std::string::npos);
}

TEST_F(MalformedData, MissingFieldsAndBadIndicesAreErrors) {
  EXPECT_NE(ErrorOf(R"({"states": []})").find("missing array field 'notes'"), std::string::npos);
  EXPECT_NE(ErrorOf(R"({"states": [[[0,0.0762,0]]], "notes": [{"start": 0, "finish": 3, "notes": ["a"]}]})")
                .find("outside the 1 states"),
            std::string::npos);
}

TEST_F(MalformedData, AbsurdFiniteCoordinatesAndOverlongInstructionsAreErrors) {
  std::string e = ErrorOf(Task("[[1e308, 0.0762, 0.0]]", R"("a")"));
  EXPECT_NE(e.find(":1: state 0 block 0 at (1e+308, 0.0762, 0) m is outside the table's box"), std::string::npos) << e;
  e = ErrorOf(Task("[[0.0, 0.0762, 0.0], [50, -3, 50]]", R"("a")"));
  EXPECT_NE(e.find("state 0 block 1 at (50, -3, 50)"), std::string::npos) << e;
  EXPECT_NE(ErrorOf(Task("[[0.0, 0.0762, 0.0]]", "\"" + std::string(kMaxInstructionChars + 1, 'a') + "\"")).find("characters (at most"),
            std::string::npos);
}

TEST(Data, ATruncatedGzipSplitIsAnErrorNamingTheFile) {
  // The first 3306 bytes of the dev split: whole JSON lines of the first tasks, then a cut.
  const fs::path full = DataDir() / "devset_blank.json.gz";
  const fs::path cut = blocks::testing::FreshTemp("blocks_dev_", "cut.json.gz");
  {
    std::ifstream in(full, std::ios::binary);
    std::string bytes(3306, '\0');
    in.read(bytes.data(), static_cast<std::streamsize>(bytes.size()));
    std::ofstream(cut, std::ios::binary).write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
  }
  try {
    LoadSplitFile(cut, "dev");
    ADD_FAILURE() << "a truncated split loaded";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find(cut.string()), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("gzip stream ends early"), std::string::npos) << e.what();
  }
  fs::remove(cut);
}

// A key given twice is an error naming its line, in any text.
TEST(JsonStrict, AKeyGivenTwiceIsNamedWithItsLineAndTheFirstOnes) {
  EXPECT_NO_THROW(ParseJsonStrict(R"({"a": {"x": 1}, "b": {"x": 2}, "c": [{"x": 1}, {"x": 2}]})"));
  const auto reason = [](const std::string& text, const std::string& where = "", int first = 1) -> std::string {
    try {
      ParseJsonStrict(text, where, first);
    } catch (const JsonError& e) {
      return std::string(e.what()) + " @" + std::to_string(e.line());
    }
    return "parsed";
  };
  EXPECT_EQ(reason(R"({"a": 1, "a": 2})"), "the key \"a\" is given twice in one object @1");
  EXPECT_EQ(reason("{\n \"a\": [{\"x\": 1,\n   \"y\": 2,\n   \"x\": 3}]}", "f.json"),
            "f.json:4: the key \"x\" is given twice in one object (first at line 2) @4");
  EXPECT_EQ(reason(R"({"notes": [], "states": [], "states": []})", "split.json.gz", 17),
            "split.json.gz:17: the key \"states\" is given twice in one object @17");
  // Keys with escapes are compared as read; a key in a nested object is not the outer one's.
  EXPECT_EQ(reason(R"({"a": {"a": 1}, "\u0061": 2})"), "the key \"a\" is given twice in one object @1");
  EXPECT_EQ(reason(R"({"a": {"a": 1}})"), "parsed");
  // Malformed text: the line where the parser stopped.
  const std::string bad = reason("{\n\"a\": 1,\n\"b\": }", "g.json");
  EXPECT_EQ(bad.rfind("g.json:3: malformed JSON: ", 0), 0u) << bad;
  EXPECT_EQ(reason("[1e999]", "h.json").rfind("h.json:1: malformed JSON", 0), 0u) << reason("[1e999]", "h.json");
}

// SHA256SUMS beside the corpus is checked at load; a file it does not match is an
// error naming it, unless verification is skipped.
TEST(Data, TheCorpusIsCheckedAgainstItsSha256Sums) {
  const fs::path dir = blocks::testing::FreshTemp("blocks_sums_", "dir");
  fs::remove_all(dir);
  fs::create_directories(dir);
  std::ofstream(dir / "abc") << "abc";
  EXPECT_EQ(Sha256OfFile(dir / "abc"), "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad");  // FIPS 180-2
  fs::copy_file(DataDir() / "devset_blank.json.gz", dir / "devset_blank.json.gz");
  fs::permissions(dir / "devset_blank.json.gz", fs::perms::owner_write, fs::perm_options::add);
  EXPECT_EQ(LoadSplit(dir, "dev").checked, Checked::kNoSums);
  fs::copy_file(DataDir() / "SHA256SUMS", dir / "SHA256SUMS");
  fs::permissions(dir / "SHA256SUMS", fs::perms::owner_write, fs::perm_options::add);
  EXPECT_EQ(LoadSplit(dir, "dev").checked, Checked::kVerified);
  EXPECT_EQ(LoadSplit(DataDir(), "test").checked, Checked::kVerified) << "the shared corpus has its SHA256SUMS";
  // Another file under the dev split's name (whole and valid, but not the published dev split).
  fs::copy_file(DataDir() / "testset_blank.json.gz", dir / "devset_blank.json.gz", fs::copy_options::overwrite_existing);
  try {
    LoadSplit(dir, "dev");
    ADD_FAILURE() << "a file that does not match SHA256SUMS loaded";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find((dir / "devset_blank.json.gz").string() + ": its SHA-256"), std::string::npos) << e.what();
  }
  const Split unchecked = LoadSplit(dir, "dev", Verify::kSkip);  // (with a warning: 720 instructions, not 360)
  EXPECT_EQ(unchecked.checked, Checked::kSkipped);
  EXPECT_EQ(unchecked.examples.size(), 720u);
  std::ofstream(dir / "SHA256SUMS", std::ios::app) << "not a checksum line\n";
  try {
    ReadSha256Sums(dir);
    ADD_FAILURE() << "a malformed SHA256SUMS was read";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("SHA256SUMS:7: not a checksum line"), std::string::npos) << e.what();
  }
  fs::remove_all(dir);
}

TEST(Mirror, SwapsLeftAndRightWordsButNotRightMeaningDirectly) {
  EXPECT_EQ(MirrorInstruction("Move the leftmost block to the right of the stack."),
            "move the rightmost block to the left of the stack .");
  EXPECT_EQ(MirrorInstruction("Put it right next to the NorthEast block, left side"),
            "put it right next to the northwest block , right side");
  EXPECT_EQ(MirrorInstruction("the top row"), "the top row") << "no left or right word";
  EXPECT_EQ(MirrorInstruction("the lower-left corner"), "the lower - right corner");
  const std::string s = "Slide the lower-left block's twin right, then left.";
  EXPECT_EQ(Tokenize(MirrorInstruction(MirrorInstruction(s))), Tokenize(s)) << "mirroring twice is the identity";
}

TEST(Mirror, ABoardMirrorsInXAndTheSplitHoldsEveryMoveTwice) {
  const Split dev = LoadSplit(DataDir(), "dev");
  const Split both = WithMirroredMoves(dev);
  ASSERT_EQ(both.examples.size(), 2 * dev.examples.size());
  ASSERT_EQ(both.moves.size(), 2 * dev.moves.size());
  const size_t n = dev.examples.size();
  for (size_t i = 0; i < n; i += 37) {
    const Example& a = dev.examples[i];
    const Example& m = both.examples[n + i];
    EXPECT_EQ(m.world.num_blocks, a.world.num_blocks);
    for (int k = 0; k < a.world.num_blocks; ++k) {
      EXPECT_EQ(m.world.xyz(0, k), -a.world.xyz(0, k));
      EXPECT_EQ(m.world.xyz.col(k).tail<2>(), a.world.xyz.col(k).tail<2>());
    }
    EXPECT_EQ(m.source, Eigen::Vector3d(-a.source.x(), a.source.y(), a.source.z()));
    EXPECT_EQ(m.target, Eigen::Vector3d(-a.target.x(), a.target.y(), a.target.z()));
    EXPECT_EQ(m.instruction, MirrorInstruction(a.instruction));
  }
  EXPECT_EQ(both.moves[dev.moves.size()].first, static_cast<int>(n)) << "the mirrored moves follow the originals";
}

TEST(Flip, SwapsVerticalWordsAndKeepsHeight) {
  EXPECT_EQ(FlipInstruction("Move the upper-left block to the bottom of the board."),
            "move the lower - left block to the top of the board .");
  EXPECT_EQ(FlipInstruction("Slide it north east, then down two spaces"), "slide it south east , then up two spaces");
  EXPECT_EQ(FlipInstruction("Put the top left block on top of the block below it"),
            "put the bottom left block on top of the block above it")
      << "'on top of' is height and stays";
  EXPECT_EQ(FlipInstruction("move it to the top of the right most block"), "move it to the top of the right most block")
      << "the top of a block is height";
  EXPECT_EQ(FlipInstruction("the left row"), "the left row") << "no vertical word";
  const std::string s = "Take the block below the upper right one and move it up.";
  const std::optional<std::string> once = FlipInstruction(s);
  ASSERT_TRUE(once);
  const std::optional<std::string> twice = FlipInstruction(*once);
  ASSERT_TRUE(twice);
  EXPECT_EQ(Tokenize(*twice), Tokenize(s)) << "flipping twice is the identity";
}

TEST(Flip, InstructionsWhoseWordsCouldMeanHeightAreNotFlipped) {
  EXPECT_FALSE(FlipInstruction("Move the top block of the tallest stack to the left")) << "stacks: 'top' may be height";
  EXPECT_FALSE(FlipInstruction("Place it in front of the lone block")) << "front/behind";
  EXPECT_FALSE(FlipInstruction("Take the 2nd block in the 4th row")) << "rows counted from one end";
  EXPECT_FALSE(FlipInstruction("Pick the block up and put it down to the left"));
  EXPECT_TRUE(FlipInstruction("Move the block on the tower to the left")) << "stacks without a vertical word flip";
}

TEST(Flip, ABoardFlipsInZAndOnlyFlippableInstructionsJoin) {
  const Split dev = LoadSplit(DataDir(), "dev");
  const Split both = WithFlippedMoves(dev);
  const size_t n = dev.examples.size();
  ASSERT_GT(both.examples.size(), n + n / 5) << "a fifth of the instructions at least can be flipped";
  ASSERT_LT(both.examples.size(), 2 * n);
  ASSERT_EQ(both.moves.front(), dev.moves.front());
  size_t flipped = n;
  for (size_t m = dev.moves.size(); m < both.moves.size(); ++m) {
    const auto [b, e] = both.moves[m];
    ASSERT_EQ(static_cast<size_t>(b), flipped) << "flipped moves follow the originals, in order, with no gap";
    flipped = e;
  }
  ASSERT_EQ(flipped, both.examples.size());
  size_t found = 0;
  for (size_t i = 0; i < n; ++i) {
    const Example& a = dev.examples[i];
    const std::optional<std::string> text = FlipInstruction(a.instruction);
    if (!text) continue;
    const Example& f = both.examples[n + found++];
    EXPECT_EQ(f.instruction, *text);
    for (int k = 0; k < a.world.num_blocks; ++k) {
      EXPECT_EQ(f.world.xyz(2, k), -a.world.xyz(2, k));
      EXPECT_EQ(f.world.xyz.col(k).head<2>(), a.world.xyz.col(k).head<2>());
    }
    EXPECT_EQ(f.source, Eigen::Vector3d(a.source.x(), a.source.y(), -a.source.z()));
    EXPECT_EQ(f.target, Eigen::Vector3d(a.target.x(), a.target.y(), -a.target.z()));
  }
  EXPECT_EQ(n + found, both.examples.size());
}

// A split holding a task twice loaded it double behind a count warning that never said so; a task
// copied into another split was trained on and scored at once without a word.
TEST(Data, ATaskGivenTwiceInASplitOrInTwoSplitsIsRefusedNamingBothPlaces) {
  const Split dev = LoadSplit(DataDir(), "dev"), test = LoadSplit(DataDir(), "test");
  const auto lines = [](const fs::path& gz) {
    std::vector<std::string> out;
    const std::string cmd = "zcat " + gz.string();
    FILE* p = popen(cmd.c_str(), "r");
    std::string line;
    for (int c; (c = fgetc(p)) != EOF;) {
      if (c == '\n') {
        out.push_back(line);
        line.clear();
      } else {
        line += static_cast<char>(c);
      }
    }
    pclose(p);
    return out;
  };
  const std::vector<std::string> d = lines(DataDir() / "devset_blank.json.gz");
  ASSERT_EQ(d.size(), 4u);
  auto reason = [](const std::string& t) {
    try {
      ParseSplitText(t, "dev.jsonl", "dev");
    } catch (const std::runtime_error& e) {
      return std::string(e.what());
    }
    return std::string("loaded");
  };
  // A line copied: the same name.
  EXPECT_EQ(reason(d[0] + "\n" + d[1] + "\n" + d[0] + "\n"),
            "dev.jsonl:3: task 'final_2' is given twice in the split (first at line 1): each task is one line; remove one, or fetch "
            "the corpus again");
  // One task replaced by a copy of another under its own name: the same boards.
  std::string renamed = d[0];
  renamed.replace(renamed.find("\"final_2\""), 9, "\"final_x\"");
  EXPECT_EQ(reason(d[0] + "\n" + renamed + "\n"),
            "dev.jsonl:2: task 'final_x' has the very boards of task 'final_2' at line 1 (a copy of it): each task is one line; "
            "remove one, or fetch the corpus again");
  EXPECT_EQ(reason(d[0] + "\n" + d[1] + "\n"), "loaded");
  // A test task copied into dev: refused wherever the two are loaded together, naming both places.
  const std::vector<std::string> t = lines(DataDir() / "testset_blank.json.gz");
  const Split copied = ParseSplitText(d[0] + "\n" + t[2] + "\n", "dev.jsonl", "dev");
  try {
    CheckSplitsShareNoTask({&copied, &test});
    ADD_FAILURE() << "a task in two splits passed";
  } catch (const std::runtime_error& e) {
    EXPECT_EQ(std::string(e.what()), (DataDir() / "testset_blank.json.gz").string() +
                                         ":3: task 'final_6' is also in the dev split (dev.jsonl:2, the same name): a task belongs "
                                         "to one split, or it is trained on and scored at once; fetch the corpus again");
  }
  std::string boards_only = t[2];
  boards_only.replace(boards_only.find("\"final_6\""), 9, "\"final_y\"");
  const Split renamed_copy = ParseSplitText(boards_only + "\n", "dev.jsonl", "dev");
  try {
    CheckSplitsShareNoTask({&test, &renamed_copy});
    ADD_FAILURE() << "a renamed copy of a task in another split passed";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("dev.jsonl:1: task 'final_y' is also in the test split (" +
                                         (DataDir() / "testset_blank.json.gz").string() + ":3, the very same boards)"),
              std::string::npos)
        << e.what();
  }
  // The published splits share no task.
  const Split train = LoadSplit(DataDir(), "train");
  EXPECT_NO_THROW(CheckSplitsShareNoTask({&train, &dev, &test}));
}

TEST(DataDir, MissingDirectoryGivesAClearError) {
  try {
    FindDataDir(fs::path("/nonexistent/blocks"));
    FAIL();
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("/nonexistent/blocks"), std::string::npos);
  }
  EXPECT_THROW(LoadSplit("/nonexistent/blocks", "train"), std::runtime_error);
  EXPECT_THROW(LoadSplit(DataDir(), "validation"), std::invalid_argument);
}

}  // namespace test_data
}  // namespace blocks::learn
