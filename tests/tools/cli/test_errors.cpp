// The program's error tiers (tools/cli/errors.h): a user's mistake exits 2 naming the value, a
// broken internal check exits 3 saying it is a bug and what to report.
#include <gtest/gtest.h>

#include <cstdio>
#include <stdexcept>
#include <string>

#include "blocks/learn/tensor.h"
#include "cli/errors.h"
#include "cli_run.h"

namespace test_errors {

// What ReportError prints, and its exit code.
std::pair<int, std::string> Report(const std::exception& e) {
  std::FILE* f = std::tmpfile();
  const int code = blocks::tools::ReportError(e, f);
  std::rewind(f);
  std::string text;
  for (int c = std::fgetc(f); c != EOF; c = std::fgetc(f)) text += static_cast<char>(c);
  std::fclose(f);
  return {code, text};
}

TEST(ErrorTiers, AnInternalCheckExitsThreeAndSaysItIsABug) {
  try {
    BLOCKS_CHECK(1 + 1 == 3, "arithmetic");
    FAIL() << "BLOCKS_CHECK did not throw";
  } catch (const blocks::learn::InternalError& e) {
    const auto [code, text] = Report(e);
    EXPECT_EQ(code, 3);
    EXPECT_NE(text.find("blocks: internal error: internal check failed: 1 + 1 == 3"), std::string::npos) << text;
    EXPECT_NE(text.find("arithmetic"), std::string::npos) << text;
    EXPECT_NE(text.find("Please report it"), std::string::npos) << text;
  }
}

TEST(ErrorTiers, AUsersMistakeExitsTwoWithItsMessageOnly) {
  for (const std::exception* e : std::initializer_list<const std::exception*>{
           new std::runtime_error("--margin: nan is not a finite number"), new std::invalid_argument("bad value"),
           new std::logic_error("step before reset")}) {
    const auto [code, text] = Report(*e);
    EXPECT_EQ(code, 2) << e->what();
    EXPECT_EQ(text, std::string("blocks: error: ") + e->what() + "\n");
    delete e;
  }
}

TEST(ErrorTiers, TheProgramExitsTwoOnAMistakeAndZeroOnVersion) {
  const auto bad = blocks::testing::Blocks("eval --split nosuch --models /nonexistent");
  EXPECT_EQ(bad.code, 2) << bad.output;
  EXPECT_EQ(bad.output.find("internal error"), std::string::npos) << bad.output;
  const auto version = blocks::testing::Blocks("--version");
  EXPECT_EQ(version.code, 0) << version.output;
  EXPECT_NE(version.output.find("advice-blocks "), std::string::npos) << version.output;
}

}  // namespace test_errors
