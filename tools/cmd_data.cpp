// `blocks data stats`: split sizes, vocabulary, unknown-word rates and trivial baselines.
#include <cstdio>
#include <fstream>
#include <nlohmann/json.hpp>

#include "blocks/agent/corpus_stats.h"
#include "blocks/learn/model_io.h"
#include "blocks/learn/train.h"
#include "cli_util.h"
#include "commands.h"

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
  nlohmann::json j = agent::CorpusStats(train, dev, test, o.min_count);
  j["data"] = dir.string();
  const int vocab = j["vocabulary"].get<int>(), full = j["vocabulary_all_train_words"].get<int>();
  const std::string text = j.dump(2) + "\n";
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
}

}  // namespace blocks::tools
