// `blocks data stats`: split sizes, vocabulary, unknown-word rates and trivial baselines.
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>

#include "blocks/agent/corpus_stats.h"
#include "blocks/learn/model_io.h"
#include "blocks/learn/train.h"
#include "common/util.h"
#include "cli/commands.h"

namespace blocks::tools {

namespace {

struct StatsOptions {
  std::string data;
  std::string json_file;
  bool json_stdout = false;
  int min_count = 2;
};

void RunStats(const StatsOptions& o) {
  const auto dir = ResolveData(o.data);
  const learn::Split train = learn::LoadSplit(dir, "train");
  const learn::Split dev = learn::LoadSplit(dir, "dev");
  const learn::Split test = learn::LoadSplit(dir, "test");
  learn::CheckSplitsShareNoTask({&train, &dev, &test});
  nlohmann::json j = agent::CorpusStats(train, dev, test, o.min_count);
  j["data"] = dir.string();
  const int vocab = j["vocabulary"].get<int>(), full = j["vocabulary_all_train_words"].get<int>();
  const std::string text = j.dump(2, ' ', false, nlohmann::json::error_handler_t::replace) + "\n";
  if (!o.json_file.empty()) learn::WriteFileAtomic(o.json_file, text);
  if (o.json_stdout) {
    std::fputs(text.c_str(), stdout);
    return;
  }
  std::printf("data: %s\n", dir.c_str());
  std::printf("vocabulary: %d words (train words seen >= %d times; %d with every train word)\n", vocab,
              o.min_count, full);
  std::printf("%-6s %7s %6s %7s %9s %9s  %-23s %-23s\n", "split", "instr", "moves", "tokens", "unk-rate",
              "unseen", "centre src med/mean", "centre tgt med/mean");
  for (const char* name : {"train", "dev", "test"}) {
    const auto& s = j["splits"][name];
    std::printf("%-6s %7d %6d %7ld %8.2f%% %8.2f%%  %5.2f / %-15.2f %5.2f / %.2f\n", name, s["instructions"].get<int>(),
                s["moves"].get<int>(), s["tokens"].get<long>(), 100 * s["unknown_rate"].get<double>(),
                100 * s["unseen_word_rate"].get<double>(), s["board_centre"]["source"]["median"].get<double>(),
                s["board_centre"]["source"]["mean"].get<double>(), s["board_centre"]["target"]["median"].get<double>(),
                s["board_centre"]["target"]["mean"].get<double>());
  }
  std::printf("(unk-rate: tokens mapped to <unk> by the model's vocabulary; unseen: tokens absent from train)\n");
  for (const learn::Split* s : {&train, &dev, &test}) {
    const auto p = learn::PublishedSplitCounts(s->name);
    std::printf("%s: %zu instructions in %zu moves (published: %d in %d), %s\n", s->file.c_str(), s->examples.size(),
                s->moves.size(), p->instructions, p->moves, learn::CheckedName(s->checked));
  }
}

// `blocks data verify`: every file SHA256SUMS lists, and every split's counts against the
// published ones. Exit 0 only when all of it holds.
void RunVerify(const std::string& data) {
  const auto dir = ResolveData(data);
  std::printf("data: %s\n", dir.c_str());
  std::vector<std::string> problems;
  const auto sums = learn::ReadSha256Sums(dir);
  if (sums.empty()) {
    problems.push_back("no SHA256SUMS in " + dir.string() + " (tools/scripts/fetch_data.sh DIR writes the published checksums there)");
  } else {
    std::printf("%s: %zu files\n", (dir / "SHA256SUMS").c_str(), sums.size());
    for (const auto& [name, expected, line] : sums) {
      std::string state = "ok";
      std::error_code ec;
      if (std::filesystem::symlink_status(dir / name, ec).type() == std::filesystem::file_type::not_found) {
        state = "MISSING";
      } else {
        try {
          if (const std::string actual = learn::Sha256OfFile(dir / name); actual != expected)
            state = "MISMATCH (SHA-256 " + actual + ", listed " + expected + ")";
        } catch (const std::runtime_error& e) {  // a FIFO, a device, a link: named, never read
          state = "REFUSED (SHA256SUMS:" + std::to_string(line) + ": " + e.what() + ")";
        }
      }
      std::printf("  %-24s %s\n", name.c_str(), state.c_str());
      if (state != "ok") problems.push_back(name + ": " + state);
    }
  }
  std::printf("%-6s %22s %16s\n", "split", "instructions (pub.)", "moves (pub.)");
  std::vector<learn::Split> loaded;
  loaded.reserve(3);
  for (const char* name : {"train", "dev", "test"}) {
    const auto p = learn::PublishedSplitCounts(name);
    const std::filesystem::path file = dir / (std::string(name) + "set_blank.json.gz");
    try {
      const learn::Split& s = loaded.emplace_back(learn::LoadSplitFile(file, name));
      std::printf("%-6s %14zu (%5d) %9zu (%4d)\n", name, s.examples.size(), p->instructions, s.moves.size(), p->moves);
      if (static_cast<int>(s.examples.size()) != p->instructions || static_cast<int>(s.moves.size()) != p->moves)
        problems.push_back(file.filename().string() + ": " + std::to_string(s.examples.size()) + " instructions in " +
                           std::to_string(s.moves.size()) + " moves, published " + std::to_string(p->instructions) + " in " +
                           std::to_string(p->moves));
    } catch (const std::exception& e) {
      std::printf("%-6s unreadable: %s\n", name, e.what());
      problems.push_back(e.what());
    }
  }
  try {
    std::vector<const learn::Split*> splits;
    for (const learn::Split& s : loaded) splits.push_back(&s);
    learn::CheckSplitsShareNoTask(splits);
  } catch (const std::runtime_error& e) {
    problems.push_back(e.what());
  }
  if (!problems.empty()) {
    std::string msg = std::to_string(problems.size()) + " problem(s) in " + dir.string() + ":";
    for (const auto& p : problems) msg += "\n  " + p;
    throw std::runtime_error(msg);
  }
  std::printf("corpus verified: every file SHA256SUMS lists matches, and every split has the published counts\n");
}

}  // namespace

void RegisterData(CLI::App* app) {
  auto* data = app->add_subcommand("data", "Inspect the Bisk 2016 blank-blocks corpus");
  data->require_subcommand(1);
  auto* stats = data->add_subcommand("stats", "Split sizes, vocabulary, unknown-word rates, trivial baselines");
  auto o = std::make_shared<StatsOptions>();
  stats->add_option("--data", o->data, "Data directory (default: $BLOCKS_DATA, ./data, ../shared/data/bisk2016)");
  stats->add_flag("--json", o->json_stdout, "Print JSON instead of the table");
  stats->add_option("--json-file", o->json_file, "Also write the JSON to this file");
  stats->add_option("--min-count", o->min_count, "Minimum train count for a word to enter the vocabulary")->check(PositiveNumber());
  stats->callback([o] { RunStats(*o); });
  auto* verify = data->add_subcommand("verify", "Check the corpus files against SHA256SUMS and the splits' counts against the published ones");
  auto vdata = std::make_shared<std::string>();
  verify->add_option("--data", *vdata, "Data directory (default: $BLOCKS_DATA, ./data, ../shared/data/bisk2016)");
  verify->callback([vdata] { RunVerify(*vdata); });
}

}  // namespace blocks::tools
