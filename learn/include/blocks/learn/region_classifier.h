// The region classifier that self-generates restrictive advice (Mehta & Goldwasser 2019,
// "self-generated advice" and its supplement):
//   instruction -> embedding E (256) -> LSTM H (256) -> last real hidden state -> dropout
//   board (20 slots x 3 coordinates = 60 numbers) -> FC 20, leaky ReLU
//   [h; board] -> FC 4, leaky ReLU -> softmax over the 4 quadrants, cross-entropy.
// The paper puts a leaky ReLU on every FC layer, the last one (before the softmax) included.
// One model predicts the source's quadrant, one the target's. Adam at 1e-4, the epoch chosen on
// dev by top-1 accuracy.
#pragma once

#include <array>
#include <filesystem>
#include <functional>
#include <string>
#include <type_traits>
#include <vector>

#include "blocks/learn/advice.h"
#include "blocks/learn/core_share.h"
#include "blocks/learn/data.h"
#include "blocks/learn/layers.h"
#include "blocks/learn/optim.h"
#include "blocks/learn/tokenizer.h"

namespace blocks::learn {

inline constexpr int kNumQuadrants = 4;
// Quadrant index of the classifier's outputs: upper left, upper right, lower left, lower right.
int QuadrantIndex(RegionName quadrant);  // throws std::invalid_argument for a half
RegionName QuadrantAt(int index);

struct RegionClassifierConfig {
  int vocab = 0;
  int embed = 256;
  int hidden = 256;
  int slots = kMaxBlocks;
  int board = 20;          // FC of the board
  double dropout = 0.0;    // on the LSTM's last hidden state (the paper names none)
  double leaky_slope = 0.01;
  double embed_init = 1.0;  // embeddings start U(-embed_init, embed_init)
};

template <typename T>
struct RegionClassifierParams {
  EmbeddingParams<T> embedding;  // (E, V)
  LstmParams<T> lstm;            // (4H, E), (4H, H), (4H, 1)
  LinearParams<T> board;         // (board, 3 * slots)
  LinearParams<T> out;           // (4, H + board)
  void Resize(const RegionClassifierConfig& c);
  void Init(const RegionClassifierConfig& c, Rng* rng);
  TensorList<T> List();
};

template <typename T>
struct RegionClassifierBatch {
  std::vector<std::vector<int>> tokens;  // B non-empty sequences
  Mat<T> world;                          // (3 * slots, B) m, each example's (3, slots) block coordinates, column-major
  std::vector<int> label;                // B quadrant indices
  int size() const { return static_cast<int>(tokens.size()); }
};

template <typename T>
struct RegionClassifierCache {
  std::vector<int> order;
  std::vector<int> ids;
  Mat<T> x;          // (E, N)
  LstmCache<T> lstm;
  Mat<T> last;       // (H, B)
  Mat<T> dropout_mask, dropped;  // (H, B)
  Mat<T> board_pre, board;       // (board, B)
  Mat<T> joint;                  // (H + board, B)
  Mat<T> logits_pre, logits;     // (4, B)
  Mat<T> probs;                  // (4, B)
};

// Returns the mean cross-entropy. `dropout_mask` (H, B) or nullptr.
template <typename T>
T RegionClassifierForward(const RegionClassifierConfig& c, const RegionClassifierParams<T>& p,
                          const RegionClassifierBatch<T>& b, const std::type_identity_t<Mat<T>>* dropout_mask,
                          RegionClassifierCache<T>* cache);
// Adds d(loss)/d(params) into `grads`; `dprobs` (4, B) replaces the loss's gradient when given
// (gradient checks use a random upstream gradient on the probabilities).
template <typename T>
void RegionClassifierBackward(const RegionClassifierConfig& c, const RegionClassifierParams<T>& p,
                              const RegionClassifierBatch<T>& b, const RegionClassifierCache<T>& cache,
                              RegionClassifierParams<T>* grads, const std::type_identity_t<Mat<T>>* dprobs = nullptr);

struct RegionClassifierModel {
  Quantity predicts = Quantity::kTarget;
  RegionClassifierConfig config;
  Vocabulary vocabulary;
  RegionClassifierParams<float> params;
  int epoch = 0;              // chosen on dev
  double dev_accuracy = 0.0;  // its top-1 accuracy on dev
};

// Encodes examples (labels: the gold quadrant of `predicts`). Throws on an empty instruction.
RegionClassifierBatch<float> MakeRegionBatch(const Vocabulary& vocabulary, const std::vector<const Example*>& examples,
                                             Quantity predicts, int slots);

// Quadrant probabilities (index QuadrantIndex) per example, batched.
std::vector<std::array<double, kNumQuadrants>> QuadrantProbabilities(const RegionClassifierModel& m,
                                                                     const std::vector<const Example*>& examples);
// Quadrants in decreasing probability, with it.
std::vector<std::pair<RegionName, double>> RankedQuadrants(const std::array<double, kNumQuadrants>& probs);

struct RegionTrainConfig {
  int epochs = 60;
  uint64_t seed = 1;
  int threads = 1;  // the source and target classifiers train concurrently when >= 2
  CoreShare* cores = nullptr;  // as TrainConfig::cores
  int min_word_count = 2;
  double clip_norm = 5.0;
  AdamConfig adam{1e-4, 0.9, 0.999, 1e-8};
  RegionClassifierConfig model;  // vocab is filled in from the data
  int max_train_moves = -1;      // tiny runs
};

struct RegionEpoch {
  int epoch = 0;
  double train_loss = 0;    // mean cross-entropy
  double dev_accuracy = 0;  // top-1
  double dev_top2 = 0;
  double seconds = 0;
};

struct RegionTrainResult {
  std::vector<RegionEpoch> history[2];  // by Quantity
  int best_epoch[2] = {0, 0};
};

// Trains both classifiers. With `out_dir`: writes ModelDir's region classifier files (the
// dev-chosen epochs), checkpoints after every epoch (resumed from when present and of the same
// configuration) and regions_log.json. `progress(quantity, record, epochs, eta_seconds)`.
using RegionProgressFn = std::function<void(Quantity, const RegionEpoch&, int, double)>;
RegionTrainResult TrainRegionClassifiers(const RegionTrainConfig& config, const Split& train, const Split& dev,
                                         const std::filesystem::path& out_dir, const RegionProgressFn& progress);
// One classifier in memory (tiny golden runs); the mean training loss per epoch.
std::vector<double> TrainRegionClassifierInMemory(const RegionTrainConfig& config, Quantity predicts, const Split& train,
                                                  RegionClassifierModel* model);

void SaveRegionClassifier(const std::filesystem::path& path, const RegionClassifierModel& m);
RegionClassifierModel LoadRegionClassifier(const std::filesystem::path& path);
struct TensorFile;
RegionClassifierModel RegionClassifierFromFile(const TensorFile& file, const std::filesystem::path& path);

}  // namespace blocks::learn
