// `blocks bench train`: seconds per training epoch, prediction latency, and a large-GEMM
// throughput measured in the same run for scale.
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <fstream>
#include <nlohmann/json.hpp>
#include <thread>

#include "blocks/learn/model_io.h"
#include "blocks/learn/train.h"
#include "common/util.h"
#include "experiments/recipes.h"
#include "cli/commands.h"

namespace blocks::tools {

namespace {

using Clock = std::chrono::steady_clock;
double Since(Clock::time_point t0) { return std::chrono::duration<double>(Clock::now() - t0).count(); }

struct BenchOptions {
  std::string data;
  std::string json_file;
  int epochs = 2;
};

std::string CpuModel() {
  std::ifstream in("/proc/cpuinfo");
  std::string line;
  while (std::getline(in, line))
    if (line.rfind("model name", 0) == 0) return line.substr(line.find(':') + 2);
  return "unknown";
}

// GFLOP/s of C (m x n) = A (m x k) B (k x n) in float on one core (Eigen's threading is off in this
// build), timed for at least `seconds`: the large square one for scale, and a model's own shapes,
// which for a few columns run far below it.
double GemmGflops(int m, int k, int n, double seconds) {
  learn::Rng rng(7);
  learn::MatF a(m, k), b(k, n), c(m, n);
  learn::FillUniform(&a, -1, 1, &rng);
  learn::FillUniform(&b, -1, 1, &rng);
  c.noalias() = a * b;  // warm-up
  long reps = 0;
  const auto t0 = Clock::now();
  while (Since(t0) < seconds || reps < 3) {
    c.noalias() = a * b;
    ++reps;
  }
  return 2.0 * m * k * n * static_cast<double>(reps) / Since(t0) / 1e9;
}

long CountTokens(const learn::Split& s) {
  long tokens = 0;
  for (const auto& ex : s.examples) tokens += static_cast<long>(learn::Tokenize(ex.instruction).size());
  return tokens;
}

// An LSTM's forward and backward products in an epoch (per word three products with the input
// weights, 4H x E, and three with the recurrent ones, 4H x H; 2 FLOP a multiply-add) and the time
// they would take at the plain GEMM's rate on their shapes: the input products over all words of a
// step's batch at once, the recurrent ones over one word of each of its sequences.
struct LstmWork {
  double gflop = 0;
  double input_gflops = 0, recurrent_gflops = 0;  // the plain GEMM's rates on those shapes
  double limit_seconds = 0;
};
LstmWork LstmAtGemmRate(int embed, int hidden, double tokens, double sequences_per_step, double tokens_per_step) {
  LstmWork w;
  const double input = 3.0 * 2.0 * 4 * hidden * embed * tokens, recurrent = 3.0 * 2.0 * 4 * hidden * hidden * tokens;
  w.gflop = (input + recurrent) / 1e9;
  w.input_gflops = GemmGflops(4 * hidden, embed, std::max(1, static_cast<int>(tokens_per_step + 0.5)), 0.4);
  w.recurrent_gflops = GemmGflops(4 * hidden, hidden, std::max(1, static_cast<int>(sequences_per_step + 0.5)), 0.4);
  w.limit_seconds = input / 1e9 / w.input_gflops + recurrent / 1e9 / w.recurrent_gflops;
  return w;
}
// The same for an epoch over `split`, one move a step (a move's instructions are a batch).
LstmWork LstmEpochAtGemmRate(int embed, int hidden, const learn::Split& split) {
  const double tokens = static_cast<double>(CountTokens(split)), moves = static_cast<double>(split.moves.size());
  return LstmAtGemmRate(embed, hidden, tokens, static_cast<double>(split.examples.size()) / moves, tokens / moves);
}

// One model's line and JSON: its time, its LSTM's arithmetic rate, and that against the large
// GEMM and against the plain GEMM on its own shapes.
nlohmann::json Share(const char* what, double seconds, const LstmWork& w, double gemm1) {
  const double rate = w.gflop / seconds;
  std::printf("  %s: %.2f s, %.1f GFLOP of LSTM work = %.1f GFLOP/s: %.0f%% of the 1024^3 GEMM; the plain GEMM on its "
              "shapes (%.1f GFLOP/s input, %.1f recurrent) would take %.2f s: %.0f%% of that limit\n",
              what, seconds, w.gflop, rate, 100 * rate / gemm1, w.input_gflops, w.recurrent_gflops, w.limit_seconds,
              100 * w.limit_seconds / seconds);
  return {{"seconds", seconds},
          {"lstm_gflop", w.gflop},
          {"lstm_gflops", rate},
          {"fraction_of_gemm_1024", rate / gemm1},
          {"same_shape_gemm_gflops_input", w.input_gflops},
          {"same_shape_gemm_gflops_recurrent", w.recurrent_gflops},
          {"same_shape_gemm_seconds", w.limit_seconds},
          {"fraction_of_same_shape_gemm", w.limit_seconds / seconds}};
}

void RunBench(const BenchOptions& o) {
  const auto dir = ResolveData(o.data);
  const learn::Split train = learn::LoadSplit(dir, "train");
  const learn::Split dev = learn::LoadSplit(dir, "dev");
  learn::CheckSplitsShareNoTask({&train, &dev});
  const long tokens = CountTokens(train);
  learn::TrainConfig cfg;
  cfg.epochs = o.epochs;
  std::printf("machine: %u hardware threads, %s\n", std::thread::hardware_concurrency(), CpuModel().c_str());
  const double gemm1 = GemmGflops(1024, 1024, 1024, 1.0);
  double gemm2 = 0.0;
  {
    double other = 0.0;
    std::thread t([&] { other = GemmGflops(1024, 1024, 1024, 1.0); });
    gemm2 = GemmGflops(1024, 1024, 1024, 1.0);
    t.join();
    gemm2 += other;
  }
  std::printf("GEMM 1024^3 float: %.1f GFLOP/s on 1 core, %.1f GFLOP/s on 2 cores together\n", gemm1, gemm2);

  // One model, one thread.
  learn::BaselineModel model;
  auto t0 = Clock::now();
  learn::TrainBaselineInMemory(cfg, learn::Quantity::kSource, train, &model);
  const double one = Since(t0) / o.epochs;
  // Both models of the baseline concurrently, one per core: the way `train baseline --threads 2` runs.
  t0 = Clock::now();
  std::thread tt([&] { learn::TrainBaselineInMemory(cfg, learn::Quantity::kTarget, train, nullptr); });
  learn::TrainBaselineInMemory(cfg, learn::Quantity::kSource, train, nullptr);
  tt.join();
  const double pair = Since(t0) / o.epochs;
  // The no-person model "auto" as its recipe trains it (each epoch holds every move, its mirror image and their flips).
  learn::TrainConfig auto_cfg;
  ApplyAutoRecipe(&auto_cfg);
  auto_cfg.epochs = o.epochs;
  t0 = Clock::now();
  std::thread ta([&] { learn::TrainBaselineInMemory(auto_cfg, learn::Quantity::kTarget, train, nullptr); });
  learn::TrainBaselineInMemory(auto_cfg, learn::Quantity::kSource, train, nullptr);
  ta.join();
  const double auto_pair = Since(t0) / o.epochs;
  const learn::Split auto_moves = learn::TrainingMoves(train, auto_cfg);
  std::printf("auto (no-person model): %.2f s per epoch of both models on 2 cores (%zu moves, %zu instructions, with "
              "their mirror images and flips)\n",
              auto_pair, auto_moves.moves.size(), auto_moves.examples.size());
  // The LSTM's forward+backward work (LstmAtGemmRate), with the plain GEMM on its shapes.
  const LstmWork m2_work = LstmEpochAtGemmRate(cfg.model.embed, cfg.model.hidden, train);
  const double flop_per_epoch = m2_work.gflop * 1e9;
  std::printf("train epoch (%ld tokens, %.0f GFLOP of LSTM work): %.2f s for one model on 1 core (%.1f GFLOP/s = "
              "%.0f%% of the 1-core GEMM); %.2f s per epoch of both models on 2 cores (%.2f s per model-epoch)\n",
              tokens, flop_per_epoch / 1e9, one, flop_per_epoch / one / 1e9, 100 * flop_per_epoch / one / 1e9 / gemm1,
              pair, pair / 2);
  // Where the time goes against the limit, one model on one core each (issue: the share of the
  // GEMM peak an epoch of the baseline, auto and a grounding model reach).
  std::printf("against the GEMM, one model on 1 core (LSTM products only; the rest of each model is extra work):\n");
  const nlohmann::json m2_share = Share("M2 source, one epoch", one, m2_work, gemm1);
  learn::TrainConfig auto_one = auto_cfg;
  auto_one.epochs = 1;
  t0 = Clock::now();
  learn::TrainBaselineInMemory(auto_one, learn::Quantity::kTarget, train, nullptr);
  const double auto_target = Since(t0);
  const nlohmann::json auto_share = Share("auto target (its larger model), one epoch", auto_target,
                                          LstmEpochAtGemmRate(auto_cfg.model.embed, auto_cfg.target_hidden, auto_moves), gemm1);
  learn::GroundingTrainConfig squares = GroundingRecipe(GroundingFamily::kSquares, Scale::kPaper);
  squares.steps = 1000;
  learn::GroundingWork work;
  t0 = Clock::now();
  const learn::GroundingModel grounding = learn::TrainGrounding(learn::GroundingKind::kRestrictive, squares, nullptr, 500, {}, 10000, &work);
  const double grounding_seconds = Since(t0);
  const nlohmann::json grounding_share = Share("input-specific squares' grounding model, 1,000 steps", grounding_seconds,
      LstmAtGemmRate(grounding.config.embed, grounding.config.hidden, static_cast<double>(work.tokens), squares.sentences_per_batch,
                     static_cast<double>(work.tokens) / squares.steps), gemm1);
  std::printf("  (the grounding steps: %lld sentences, %lld words, %lld points)\n", static_cast<long long>(work.sentences),
              static_cast<long long>(work.tokens), static_cast<long long>(work.points));
  // Prediction latency: one instruction at a time, as an interactive session runs it, with the
  // LSTM on one core and split over two (LstmEngine).
  const learn::BaselinePredictor predictor(model);
  auto latency = [&](const learn::BaselinePredictor& p) {
    for (size_t i = 0; i < 20; ++i) (void)p.Predict(dev.examples[i].world, dev.examples[i].instruction);  // warm-up
    int n = 0;
    const auto start = Clock::now();
    while (Since(start) < 1.0 || n < 100) {
      const auto& ex = dev.examples[static_cast<size_t>(n) % dev.examples.size()];
      volatile double sink = p.Predict(ex.world, ex.instruction)[0];
      (void)sink;
      ++n;
    }
    return Since(start) / n * 1e3;
  };
  const double latency_ms = latency(predictor);
  const double latency2_ms = latency(learn::BaselinePredictor(model, 2));
  std::printf("prediction latency: %.3f ms per instruction on 1 core, %.3f ms with the LSTM split over 2 cores\n",
              latency_ms, latency2_ms);
  // Batched: the whole dev split at once, as eval and simulate run it.
  std::vector<const learn::Example*> all;
  for (const auto& ex : dev.examples) all.push_back(&ex);
  int reps = 0;
  t0 = Clock::now();
  while (Since(t0) < 1.0 || reps < 3) {
    volatile double sink = predictor.Predict(all)(0, 0);
    (void)sink;
    ++reps;
  }
  const double batched_ms = Since(t0) / (reps * static_cast<double>(all.size())) * 1e3;
  std::printf("batched prediction: %.3f ms per instruction (%zu instructions per call, 1 core)\n", batched_ms, all.size());
  nlohmann::json j = {{"cpu", CpuModel()},
                      {"hardware_threads", std::thread::hardware_concurrency()},
                      {"gemm_gflops_1core", gemm1},
                      {"gemm_gflops_2cores", gemm2},
                      {"train_tokens", tokens},
                      {"lstm_gflop_per_epoch", flop_per_epoch / 1e9},
                      {"epoch_seconds_one_model_1core", one},
                      {"epoch_seconds_both_models_2cores", pair},
                      {"model_epoch_seconds_2cores", pair / 2},
                      {"auto_epoch_seconds_both_models_2cores", auto_pair},
                      {"auto_train_moves", auto_moves.moves.size()},
                      {"auto_train_instructions", auto_moves.examples.size()},
                      {"lstm_gflops_1core", flop_per_epoch / one / 1e9},
                      {"fraction_of_gemm_1core", flop_per_epoch / one / 1e9 / gemm1},
                      {"predict_ms_per_instruction", latency_ms},
                      {"predict_ms_per_instruction_2cores", latency2_ms},
                      {"batched_predict_ms_per_instruction", batched_ms},
                      {"against_gemm", {{"m2_source_epoch", m2_share},
                                        {"auto_target_epoch", auto_share},
                                        {"squares_grounding_1000_steps", grounding_share},
                                        {"squares_grounding_sentences", work.sentences},
                                        {"squares_grounding_tokens", work.tokens}}}};
  if (!o.json_file.empty()) learn::WriteFileAtomic(o.json_file, j.dump(2, ' ', false, nlohmann::json::error_handler_t::replace) + "\n");
}

}  // namespace

void RegisterBench(CLI::App* app) {
  auto* bench = app->add_subcommand("bench", "Benchmarks");
  bench->require_subcommand(1);
  auto* train = bench->add_subcommand("train", "Training epoch time and prediction latency of the baseline");
  auto o = std::make_shared<BenchOptions>();
  train->add_option("--data", o->data, "Data directory");
  train->add_option("--epochs", o->epochs, "Epochs to time")->check(PositiveNumber());
  train->add_option("--json", o->json_file, "Write the figures as JSON");
  train->callback([o] { RunBench(*o); });
  RegisterBenchRender(bench);
}

}  // namespace blocks::tools
