// Pre-trained advice grounding models (Mehta & Goldwasser 2019, Supplemental "Pre-trained Model
// Details"): advice sentence -> embedding 100 -> LSTM 256 -> last hidden state -> FC 100 (ReLU),
// the "advice features" a; each coordinate axis -> its own FC 100; a + the three axis embeddings,
// ReLU, -> FC 2 + softmax (restrictive: is the point inside the region the advice names?) or FC 3
// (corrective: a coordinate that follows the advice from the input point).
// The ReLU sits after the sum: region membership needs sentence x coordinate interactions, which
// a sum of separately rectified terms followed by a linear layer cannot express.
#pragma once

#include <filesystem>
#include <functional>
#include <memory>
#include <mutex>
#include <string>
#include <unordered_map>
#include <vector>

#include "blocks/learn/advice.h"
#include "blocks/learn/layers.h"
#include "blocks/learn/tokenizer.h"

namespace blocks::learn {

enum class GroundingKind { kRestrictive, kCorrective };
enum class SquareSampling { kBalanced, kSymmetric };
const char* SquareSamplingName(SquareSampling s);
const char* GroundingKindName(GroundingKind k);

struct GroundingConfig {
  GroundingKind kind = GroundingKind::kRestrictive;
  int vocab = 0;
  int embed = 100;
  int hidden = 256;
  int fc = 100;
  double coordinate_scale = 10.0;  // 1/m: coordinates enter in decimetres so boundaries can be sharp
  // Restrictive: the language also names input-specific squares by their centre in centimetres
  // (CentredSentence, M9), half of the training sentences.
  bool centred_squares = false;
  int square_step_cm = 1;  // the squares' centres lie on this grid (cm)
  // Number words (a square's centre, "-23" one word) also enter as their value: the LSTM reads
  // embedding(word) + word_value(word) * number, so every number shares one learned direction
  // and a centre is a quantity, not 81 unrelated words. word_value (V): the number / 40, 0 for
  // other words; derived from the vocabulary (NumberWordValues), not stored.
  bool number_values = false;
  std::vector<double> word_value;
  int outputs() const { return kind == GroundingKind::kRestrictive ? 2 : 3; }
};

template <typename T>
struct GroundingParams {
  EmbeddingParams<T> embedding;  // (E, V)
  Mat<T> number;                 // (E, 1) with number_values, else empty
  LstmParams<T> lstm;            // (4H, E), (4H, H), (4H, 1)
  LinearParams<T> sentence;      // (F, H)
  LinearParams<T> axis_x;        // (F, 1)
  LinearParams<T> axis_y;        // (F, 1)
  LinearParams<T> axis_z;        // (F, 1)
  LinearParams<T> out;           // (2 or 3, F)
  void Init(const GroundingConfig& c, Rng* rng);
  void Resize(const GroundingConfig& c);
  TensorList<T> List();
  TensorList<T> LstmList();  // the LSTM's tensors (clipped separately, as the paper does)
};

// S sentences, N coordinates; coordinate n belongs to sentence owner[n].
template <typename T>
struct GroundingBatch {
  std::vector<std::vector<int>> tokens;  // S non-empty sequences
  Mat<T> points;                         // (3, N) m
  std::vector<int> owner;                // N
  std::vector<int> label;                // N: restrictive 1 = inside; corrective: Direction
  Mat<T> corrective_goal;                // (3, N) m: a random point that follows the advice
};

template <typename T>
struct GroundingCache {
  std::vector<int> order;  // packed position j holds sentence order[j]
  std::vector<int> ids;
  Mat<T> x;                // (E, tokens)
  LstmCache<T> lstm;
  Mat<T> last;             // (H, S)
  Mat<T> feat_pre, feat;   // (F, S) advice features before/after ReLU
  Mat<T> scaled;           // (3, N) scaled coordinates
  Mat<T> sum_pre, sum;     // (F, N) before/after ReLU
  Mat<T> out;              // (2 or 3, N) logits or coordinates (m)
  Mat<T> probs;            // (2, N) restrictive only
};

// Returns the mean loss (cross-entropy, or squared error in m^2 counted only where the advice is
// not followed).
template <typename T>
T GroundingForward(const GroundingConfig& c, const GroundingParams<T>& p, const GroundingBatch<T>& b,
                   GroundingCache<T>* cache);
template <typename T>
void GroundingBackward(const GroundingConfig& c, const GroundingParams<T>& p, const GroundingBatch<T>& b,
                       const GroundingCache<T>& cache, GroundingParams<T>* grads,
                       const std::type_identity_t<Mat<T>>* dout = nullptr);

// The frozen part used by the end-to-end advice model: (F, S) advice features of sentences.
template <typename T>
void GroundingFeatures(const GroundingConfig& c, const GroundingParams<T>& p, const std::vector<std::vector<int>>& tokens,
                       GroundingCache<T>* cache);

// A grounding model's words of an advice text: TokenizeAdvice's, and with number_values a minus
// sign joined to the number after it ("-", "23" -> "-23").
std::vector<std::string> GroundingTokens(const GroundingConfig& c, const std::string& text);
// Whether a word is a number ("23", "-23").
bool IsNumberWord(const std::string& w);
// word_value of a vocabulary (see GroundingConfig::number_values).
std::vector<double> NumberWordValues(const Vocabulary& v);

struct GroundingModel {
  GroundingConfig config;
  Vocabulary vocabulary;
  GroundingParams<float> params;
  int64_t steps = 0;
  // How its squares were trained (recorded in the file: a recipe can tell its own model).
  SquareSampling square_sampling = SquareSampling::kBalanced;
  double square_word_dropout = 0;
  // The one place vocabulary, config.vocab and config.word_value are set together (the last
  // derived from the vocabulary when config.number_values is set, so set that first).
  void SetVocabulary(Vocabulary v);
};

struct GroundingTrainConfig {
  int steps = 4000;
  int sentences_per_batch = 16;
  int points_per_sentence = 8;
  double learning_rate = 0.001;
  double lstm_clip = 5.0;
  uint64_t seed = 1;
  double coordinate_scale = 10.0;  // see GroundingConfig
  double final_lr_fraction = 1.0;  // learning rate decays linearly to this fraction of the start
  bool centred_squares = false;    // see GroundingConfig
  int square_step_cm = 1;
  bool number_values = false;      // see GroundingConfig (with centred_squares)
  // How the squares' training examples are drawn (kBalanced: as the named regions', the first
  // recipe). kSymmetric: uniform points at the evaluation's prior plus points within a band of a
  // border drawn equally on both sides of it, and the filler words of a square's sentence (all but
  // the numbers, the minus sign, "x" and "z") replaced by <unk> with probability
  // `square_word_dropout`, one more <unk> inserted with that probability.
  SquareSampling square_sampling = SquareSampling::kBalanced;
  double square_word_dropout = 0;
  // The model's widths (GroundingConfig's: the paper's 100 / 256 / 100 unless a recipe says).
  int embed = 100, hidden = 256, fc = 100;
};

struct GroundingEval {
  double accuracy = 0;  // restrictive: inside/outside correct; corrective: follow rate
  int n = 0;
};

// Vocabulary of the training templates (test paraphrases may hold words outside it: <unk>).
Vocabulary GroundingVocabulary(GroundingKind kind, bool centred_squares = false, int square_step_cm = 1,
                               bool number_values = false);

// progress(step, loss, accuracy on fresh train-template examples) every `report_every` steps.
// With `checkpoint`: the run resumes from it when it is there (and of this very configuration,
// else throws naming it), and writes it (atomically) every `checkpoint_every` steps, a multiple of
// `report_every`; a resumed run ends with the parameters of an uninterrupted one.
// With `work`: the words and points the steps run here saw are added to it (the benchmark's
// arithmetic count).
struct GroundingWork {
  int64_t sentences = 0, tokens = 0, points = 0;
};
GroundingModel TrainGrounding(GroundingKind kind, const GroundingTrainConfig& tc,
                              const std::function<void(int64_t, double, double)>& progress, int report_every = 500,
                              const std::filesystem::path& checkpoint = {}, int checkpoint_every = 10000,
                              GroundingWork* work = nullptr);

// Fresh uniform random points on the board (any level) with sentences from `set`: every kind the
// model's language has, or (`centred_only`) input-specific squares alone.
GroundingEval EvaluateGrounding(const GroundingModel& m, SentenceSet set, int n, uint64_t seed, bool centred_only = false);

// An advice sentence read once by a grounding model (the sentence's LSTM runs once): whether the
// model understood it, its advice features, and what it says about any point -- for restrictive
// advice the region (the inside probability of points), for corrective advice the corrected
// point. This is the one value that the end-to-end model's advice input, following, physical
// placement and the image overlay all read. It refers to `model`, which must outlive it.
// `understood` is false (with `reason`) when the text is empty, longer than kMaxAdviceChars, has
// no region or direction word, or (restrictive) when the model is not confident about it over the
// board (mean |p - 0.5| over a 9 x 9 probe grid at table height below 0.4).
// A restrictive sentence of clauses joined by "or" ("The target is in the upper left or the
// lower right.") is a disjunction: each clause is read on its own and a point is inside when it
// is inside any of them. A disjunction has no features: no end-to-end model was trained to read
// one (only following and placement use it).
class GroundedAdvice {
 public:
  static constexpr size_t kMaxAdviceChars = 200;
  GroundedAdvice(const GroundingModel& model, std::string text);
  const std::string& text() const { return text_; }
  const GroundingModel& model() const { return *model_; }
  GroundingKind kind() const { return model_->config.kind; }
  bool understood() const { return understood_; }
  // Why not understood, or notes when understood (ignored unknown words); empty otherwise.
  const std::string& reason() const { return reason_; }
  // (F) advice features of the frozen model (empty when the text has no words, or a disjunction).
  const Eigen::VectorXf& features() const { return features_; }
  bool disjunction() const { return disjunction_; }
  // Restrictive advice: P(inside) per point. A point's value does not depend on the others asked
  // with it. Throws std::invalid_argument for corrective advice or a non-finite point.
  std::vector<double> InsideProbability(const std::vector<Eigen::Vector3d>& points) const;
  // Corrective advice: the coordinate that follows the advice from each point (m). Throws like
  // InsideProbability.
  std::vector<Eigen::Vector3d> Corrected(const std::vector<Eigen::Vector3d>& points) const;

 private:
  MatF Head(const std::vector<Eigen::Vector3d>& points) const;  // (outputs, N)
  const GroundingModel* model_;
  std::string text_;
  bool understood_ = false;
  std::string reason_;
  Eigen::VectorXf features_;
  bool disjunction_ = false;
  std::vector<GroundedAdvice> parts_;  // the clauses of a disjunction (empty when not understood)
};

// The readings of one grounding model's sentences, kept: a sentence read again (the same
// generated advice for many moves, a table's rows) shares its first reading, which is what a
// fresh reading would be. Thread-safe. At most kMaxReadings are kept; past that the cache is
// emptied and refills (an interactive session cannot grow it without bound).
class GroundedAdviceCache {
 public:
  static constexpr size_t kMaxReadings = 4096;
  explicit GroundedAdviceCache(const GroundingModel& model) : model_(&model) {}
  const GroundingModel& model() const { return *model_; }
  std::shared_ptr<const GroundedAdvice> Read(const std::string& text) const;
  size_t size() const {
    const std::lock_guard<std::mutex> lock(mu_);
    return readings_.size();
  }

 private:
  const GroundingModel* model_;
  mutable std::mutex mu_;
  mutable std::unordered_map<std::string, std::shared_ptr<const GroundedAdvice>> readings_;
};

// Grounding of one free-text advice for one point (GroundedAdvice, for `blocks ground` and tests).
struct GroundResult {
  bool understood = false;
  std::string reason;
  double inside_probability = 0;     // restrictive
  Eigen::Vector3d corrected = Eigen::Vector3d::Zero();  // corrective, m
};
GroundResult Ground(const GroundingModel& m, const std::string& advice, const Eigen::Vector3d& point);

// Following restrictive advice: the region is wherever the grounding model says "inside" with
// probability above `kFollowConfidence` (on a grid of `kFollowGridStep` over the board, at the
// point's height). A point accepted with `margin` to spare in x and z is kept; otherwise it moves,
// in x and z, to the nearest grid point accepted with that margin. The board's edge is no
// boundary of a region, so the margin keeps a point away from the region's borders with the rest
// of the board. Nothing about the region is hard-coded, so any restrictive sentence the model
// grounds (halves, quadrants, point-centred regions) can be followed.
// The default margin, 0.32 m (2.1 block sides), and the confidence were chosen on dev (see
// docs/RESULTS.md): trained with squared error, the networks hedge towards the board centre,
// which the advice has ruled out; a followed prediction kept just inside the border inherits that
// hedge.
inline constexpr double kFollowGridStep = 0.02;  // m
inline constexpr double kFollowMargin = 0.32;    // m
inline constexpr double kFollowConfidence = 0.9;
// The margin that puts a whole block (side 0.1524 m) inside a region: half a side.
inline constexpr double kBlockInsideMargin = 0.0762;  // m
struct FollowResult {
  bool understood = false;
  std::string reason;            // why not understood, or notes (ignored unknown words)
  bool moved = false;            // the point was outside the region (with the margin)
  Eigen::Vector3d point = Eigen::Vector3d::Zero();  // m, the followed point
};
// Throws std::invalid_argument for corrective advice, a bad margin or a non-finite point.
FollowResult FollowRestrictiveAdvice(const GroundedAdvice& advice, const Eigen::Vector3d& point,
                                     double margin = kFollowMargin);

// Whether each point is accepted by restrictive advice with `margin` to spare (as
// FollowRestrictiveAdvice decides). Throws like FollowRestrictiveAdvice.
struct RegionCheck {
  bool understood = false;
  std::string reason;
  std::vector<bool> accepted;  // per point (empty when not understood)
};
RegionCheck CheckInsideWithMargin(const GroundedAdvice& advice, const std::vector<Eigen::Vector3d>& points,
                                  double margin);

// The region restrictive advice names, as the board's cells (a `cells` x `cells` grid, at table
// height) the model puts inside with p > 0.5: what an image shows.
std::vector<Region> RegionCells(const GroundedAdvice& advice, int cells);

// Advice features (F) of one sentence with the frozen model; throws on an empty sentence.
Eigen::VectorXf AdviceFeatures(const GroundingModel& m, const std::string& advice);

// CRC-32 of the configuration and every tensor: ties an M5 model to its frozen grounding model.
uint32_t GroundingFingerprint(const GroundingModel& m);

void SaveGroundingModel(const std::filesystem::path& path, const GroundingModel& m);
GroundingModel LoadGroundingModel(const std::filesystem::path& path);
struct TensorFile;
GroundingModel GroundingModelFromFile(const TensorFile& file, const std::filesystem::path& path);

}  // namespace blocks::learn
