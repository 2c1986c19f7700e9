// The Bisk et al. (2016) end-to-end model as its public code defines it:
//   words -> embedding E -> LSTM H -> last real hidden state -> dropout
//     (a) softmax over the world's block slots, used as weights over their coordinates (reference)
//     (b) softmax over D "directions" -> (3, D) linear map without bias (offset)
//   prediction = reference + offset, squared-error loss.
// Instructions of a batch are packed by length (no padding is computed) and each sequence's
// hidden state is read at its true last word -- the equivalent of right padding with lengths.
#pragma once

#include <functional>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <type_traits>
#include <vector>

#include "blocks/learn/data.h"
#include "blocks/learn/layers.h"
#include "blocks/learn/lstm_engine.h"
#include "blocks/learn/tokenizer.h"

namespace blocks::learn {

// How the softmax over block slots treats slots without a block.
//   kMasked: they get no weight (this project's first baseline; the board-aware variant).
//   kBiskPadding: as Bisk's code has it -- the preprocessed blank data fills the absent slots with
//     (-1, -1, -1) and RNN-STxyz.jl's softmax runs over all of them with no mask, so the padding
//     is a point the model can learn to use as an anchor.
enum class AbsentSlots { kMasked, kBiskPadding };
const char* AbsentSlotsName(AbsentSlots a);       // "masked", "bisk_padding" (model files)
AbsentSlots ParseAbsentSlots(const std::string& name);  // throws std::invalid_argument
inline constexpr double kBiskPaddingCoordinate = -1.0;

// How a head turns its block softmax p into a prediction and a loss.
//   kRegression: Bisk's: prediction = sum_k p_k w_k + offset, loss = loss_scale ||prediction - gold||^2.
//   kReferenceMixture: this project's no-person model "auto": the instruction chooses one block k
//     (its position w_k) and each block proposes w_k + o_k, o_k an offset from the instruction and
//     that block's own features; loss = -log sum_k p_k N(gold; w_k + o_k, sigma^2 I), a mixture
//     over references, so training needs no reference label (for the source, whose gold is a
//     block and which has no offset, it is the cross-entropy of choosing that block); the
//     prediction is the most probable block's proposal.
enum class HeadObjective { kRegression, kReferenceMixture };
// How a reference mixture is read at test time: kMode, the most probable block's proposal (best
// when the choice is sure; the median's readout); kMean, the mixture's mean sum_k p_k (w_k + o_k)
// (hedges between candidates; lower mean error when the choice is unsure). Chosen on dev.
enum class MixtureReadout { kMode, kMean };
const char* MixtureReadoutName(MixtureReadout r);            // "mode", "mean"
MixtureReadout ParseMixtureReadout(const std::string& name);  // throws std::invalid_argument
const char* HeadObjectiveName(HeadObjective o);          // "regression", "reference_mixture"
// How an ensemble (BaselinePredictor's second constructor) reads its members' pooled mixture:
//   kMedian: the geometric median of every member's proposals, each weighted by its probability over
//     the number of members -- the point of least expected distance under the pooled mixture (the
//     metric is a distance: a median, not a mean); with most of the mass on one block it is that block.
//   kMean: the pooled mixture's mean, i.e. the members' mean predictions averaged.
enum class EnsembleReadout { kMedian, kMean };
const char* EnsembleReadoutName(EnsembleReadout r);             // "median", "mean"
EnsembleReadout ParseEnsembleReadout(const std::string& name);  // throws std::invalid_argument

// The point x minimising sum_i weights(i) |points.col(i) - x| (m). A data point when it is optimal
// (the weight at it is at least the pull of the others), otherwise Weiszfeld's iteration from the
// weighted mean, to 1e-10 m. Points of zero weight are ignored. Throws std::invalid_argument on
// sizes that differ, a negative or non-finite weight, a non-finite point of positive weight, or no
// positive weight.
Eigen::Vector3d GeometricMedian(const Eigen::Matrix3Xd& points, const Eigen::VectorXd& weights);
HeadObjective ParseHeadObjective(const std::string& name);  // throws std::invalid_argument

// Which board features describe each block (BlockFeatures).
//   kBasic: the 10 of the board-aware M2-board.
//   kRelational: those and the block's relations to the others -- its row's and column's rank on
//     the board, its rank inside them and whether it ends them, which neighbours touch it, how far
//     it is from the board's and the blocks' centre and from its nearest block, whether its stack
//     is the tallest, its rank along the two diagonals and whether it ends them ("upper right").
enum class BlockFeatureSet { kBasic, kRelational };
const char* BlockFeatureSetName(BlockFeatureSet s);            // "basic", "relational"
BlockFeatureSet ParseBlockFeatureSet(const std::string& name);  // throws std::invalid_argument
inline constexpr double kReadoutLossEps = 0.01;  // block lengths: smooths the distance at 0
inline constexpr int kBlockFeatureDim = 10;
inline constexpr int kRelationalFeatureDim = 36;
inline int BlockFeatureDim(BlockFeatureSet s) { return s == BlockFeatureSet::kBasic ? kBlockFeatureDim : kRelationalFeatureDim; }

// BaselineConfig::landmarks: a 3 x 3 grid of board points (m) at the table's level.
inline constexpr int kNumLandmarks = 9;
inline constexpr double kLandmarkSpan = 0.75;  // m: |x|, |z| of the edge landmarks (the corpus's blocks: |x|, |z| <= 0.8 m)

// The displacement features of a block pair (k, j), g (kRelationInputs) from d = (w_k - w_j) / side
// (block lengths): dx/5, dz/5, dy/2, |dx|/5, |dz|/5, exp(-(dx^2 + dz^2)/2) (about 0.6 for touching
// neighbours) and 1 when k = j (the anchor itself).
inline constexpr int kRelationInputs = 7;

struct BaselineConfig {
  int vocab = 0;
  int embed = 256;
  int hidden = 256;
  int slots = kMaxBlocks;
  int directions = 9;
  double dropout = 0.5;
  double embed_init = 1.0;  // embeddings start U(-embed_init, embed_init)
  // 0: the faithful model (block logits from the instruction alone, one per slot). > 0: the
  // board-aware variant "M2-board" of this project: each block's logit is the dot product of a
  // query from the instruction with a (board_features)-dimensional embedding of that block's
  // board features (BlockFeatures), so the choice can depend on where the blocks are.
  int board_features = 0;
  // > 0: the end-to-end advice model (M5): (advice_dim) features of an advice sentence from the
  // frozen grounding model -> FC (H) -> added to the last hidden state, before dropout.
  int advice_dim = 0;
  AbsentSlots absent_slots = AbsentSlots::kMasked;
  // The loss is loss_scale * ||prediction - gold||^2 (m^2), the mean over the batch. Bisk's Knet
  // quadloss is 1/2 of the squared norm, which changes when the gradient-norm clip acts.
  double loss_scale = 1.0;
  HeadObjective objective = HeadObjective::kRegression;
  double mixture_sigma = 1.0;  // block lengths: the mixture's standard deviation (kReferenceMixture)
  bool offset = true;          // false: the prediction has no offset (the auto source model)
  MixtureReadout readout = MixtureReadout::kMode;
  // kReferenceMixture: adds readout_loss * sqrt(|prediction - gold|^2 / side^2 + eps^2) (block
  // lengths, eps = kReadoutLossEps) to the mixture's negative log-likelihood, so the readout that is
  // scored (the mean or the mode) is trained on the metric itself, not only the mixture it reads.
  double readout_loss = 0.0;
  // Only blocks at the top of their stack can be chosen (the auto source: a covered block cannot
  // be lifted, and no corpus source is covered).
  bool liftable_only = false;
  // The instruction's summary adds an attention-weighted sum of its words' hidden states to the last
  // one: last_b += sum_t a_bt h_bt, a_b = softmax_t(attention . h_bt), so the heads can read the
  // words that describe the block rather than only what the LSTM kept at the end.
  bool attention = false;
  // The direction head (the target's offset: "left of", "two spaces above") reads its own summary,
  // last_b + sum_t a'_bt h_bt with its own attention vector, so the words naming the relation
  // need not share one attention with the words naming the reference block.
  bool direction_attention = false;
  // Prediction only: the readout is the average of the prediction on the example and, mirrored
  // back (x -> -x), on its mirror image (MirrorExample: the board and the instruction's left and
  // right swapped), which a model trained on mirrored moves (TrainConfig::mirror) reads equally.
  // Both passes see the same slots, so the block probabilities average slot by slot.
  bool mirror_average = false;
  // The target model reads which block is moved: one more block feature, 1 on the source block's
  // slot. Training takes the gold source; prediction the source model's likeliest block
  // (BaselinePredictor's `source`), the block a move grasps.
  bool source_feature = false;
  // The target's references include kNumLandmarks fixed board points (the centre, the edges'
  // midpoints and the corners, on the table) in slots after the blocks, so "the centre of the
  // table" or "the bottom left corner" need not be said through a block. One more feature: 1 on a
  // landmark (whose other features are its x and z and the constant).
  bool landmarks = false;
  // > 0 (board-aware models): training adds source_aux times the cross-entropy of choosing the moved
  // block with a second query on the same block embeddings (aux_query), so the target model's
  // encoder also learns to pick out the block an instruction describes. Prediction does not use it.
  double source_aux = 0.0;
  // > 0 (board-aware models): a second hop over the blocks, of this many relation units Q. The
  // instruction also chooses an anchor block j (a softmax over the blocks with its own query) and
  // each block k's logit adds rel_query(h) . sum_j a_j phi(w_k - w_j), phi = LeakyReLU(R g + c) of
  // the pair's displacement g (kRelationInputs), so "the block right of the tower" or "the block to
  // its right" can be scored through another block rather than only through k's own features.
  int relation = 0;
  // (Not for a liftable-only head: a prediction's placeholder source may be a covered block.)
  bool SourceAux() const { return source_aux > 0 && board_features > 0 && !liftable_only; }
  int SourceFeatureRow() const { return BlockFeatureDim(features); }
  int LandmarkFeatureRow() const { return BlockFeatureDim(features) + (source_feature ? 1 : 0); }
  bool UsesWordStates() const { return attention || direction_attention; }  // not only the last hidden state
  BlockFeatureSet features = BlockFeatureSet::kBasic;
  // kReferenceMixture with board features: each block's offset uses direction logits
  // direction(h) + block_direction * feat_k, so "left of it" can depend on where the block is.
  bool PerBlockOffset() const { return objective == HeadObjective::kReferenceMixture && offset && board_features > 0; }
  int FeatureDim() const { return BlockFeatureDim(features) + (source_feature ? 1 : 0) + (landmarks ? 1 : 0); }
};

// The no-person model "auto" of this configuration: board-aware with the relational
// features, a reference mixture per head; the source has no offset (it is a block).
inline void MakeAuto(BaselineConfig* c, bool source) {
  c->objective = HeadObjective::kReferenceMixture;
  c->features = BlockFeatureSet::kRelational;
  c->absent_slots = AbsentSlots::kMasked;
  c->loss_scale = 1.0;
  c->offset = !source;
  c->mixture_sigma = source ? 0.25 : 1.0;
  c->liftable_only = source;
  if (source) c->direction_attention = false;  // the source has no offset
}

// The faithful M2 exactly as Bisk's public code trains it: padded absent slots in an unmasked
// softmax and the 1/2 quadloss.
inline void MakeBiskFaithful(BaselineConfig* c) {
  c->absent_slots = AbsentSlots::kBiskPadding;
  c->loss_scale = 0.5;
}

// Per-slot board features (BlockFeatureDim(set), slots), zero for empty slots. kBasic: x/0.8,
// z/0.8, level (0 = on the table), is the top of its stack, stack height/5, rank in x and in z
// among the blocks (0..1), blocks in the same row and in the same column (/10), and a constant 1.
// kRelational appends 20 (see BlockFeatureSet; the list is in baseline.cpp).
Eigen::MatrixXf BlockFeatures(const World& world, int slots, BlockFeatureSet set = BlockFeatureSet::kBasic);

template <typename T>
struct BaselineParams {
  EmbeddingParams<T> embedding;  // table (E, V)
  LstmParams<T> lstm;            // (4H, E), (4H, H), (4H, 1)
  LinearParams<T> block;         // (slots, H)
  LinearParams<T> direction;     // (D, H)
  Mat<T> offsets;                // (3, D) m, no bias
  LinearParams<T> feature;       // (P, F), P = board_features (0 rows when off), F = FeatureDim()
  LinearParams<T> query;         // (P, H)
  LinearParams<T> advice;        // (H, A), A = advice_dim (0 columns when off)
  Mat<T> block_direction;        // (D, P) per-block offset's direction logits, no bias (PerBlockOffset only)
  Mat<T> attention;              // (1, H) word attention scores, no bias (attention only)
  Mat<T> direction_attention;    // (1, H) the direction head's own (direction_attention only)
  LinearParams<T> aux_query;     // (P, H) the moved block's query (SourceAux only; 0 rows otherwise)
  // relation > 0 only (0 rows otherwise; listed, so written to files, only then):
  LinearParams<T> anchor;          // (P, H) the anchor block's query
  LinearParams<T> relation;        // (Q, kRelationInputs) phi's layer
  LinearParams<T> relation_query;  // (Q, H)
  void Resize(const BaselineConfig& config);
  void Init(const BaselineConfig& config, Rng* rng);
  TensorList<T> List();  // every tensor, named
};

// One minibatch, already encoded.
template <typename T>
struct BaselineBatch {
  std::vector<std::vector<int>> tokens;  // B sequences of word ids, each non-empty
  Mat<T> world;                          // (3, slots*B) m; example b is block b*slots..
  Mat<T> slot_mask;                      // (slots, B) 1 for a real block, 0 for padding
  Mat<T> gold;                           // (3, B) m
  Mat<T> features;                       // (F, slots*B), board-aware variant only
  Mat<T> advice;                         // (A, B) advice features, advice model only
  std::vector<int> has_advice;           // (B) 1 where the example has advice
  std::vector<int> source_slot;          // (B) the moved block's slot (SourceAux; empty: no auxiliary loss)
  int size() const { return static_cast<int>(tokens.size()); }
};

template <typename T>
struct BaselineCache {
  std::vector<int> order;    // packed position j holds example order[j] (longest first)
  std::vector<int> ids;      // (N) packed word ids
  Mat<T> x;                  // (E, N) packed embeddings
  LstmCache<T> lstm;
  Mat<T> last;               // (H, B) last word's hidden state (+ attention, + advice term where given)
  Mat<T> attention;          // (1, N) packed: each word's attention weight within its sequence
  Mat<T> dropout_mask;       // (H, B)
  Mat<T> dropped;            // (H, B)
  // direction_attention: the direction head's summary, its attention weights and it dropped (same mask).
  Mat<T> direction_last;       // (H, B)
  Mat<T> direction_weights;    // (1, N)
  Mat<T> direction_dropped;    // (H, B)
  Mat<T> feat_pre;           // (P, slots*B) board-aware variant: block embeddings before/after
  Mat<T> feat;               // (P, slots*B)   the leaky ReLU
  Mat<T> query;              // (P, B)
  Mat<T> block_logits;       // (slots, B)
  Mat<T> block_probs;        // (slots, B)
  Mat<T> dir_logits;         // (D, B)
  Mat<T> dir_probs;          // (D, B)
  Mat<T> prediction;         // (3, B) m
  // kReferenceMixture:
  Mat<T> block_dir_logits;   // (D, slots*B) PerBlockOffset: each block's direction logits
  Mat<T> block_dir_probs;    // (D, slots*B)
  Mat<T> proposals;          // (3, slots*B) m: w_k + o_k
  Mat<T> responsibilities;   // (slots, B) posterior of each reference given the gold
  std::vector<int> chosen;   // (B) the most probable block, whose proposal is the kMode prediction
  // SourceAux with the batch's source_slot: the moved block's query and softmax over the blocks.
  Mat<T> aux_query;          // (P, B)
  Mat<T> aux_probs;          // (slots, B)
  // relation > 0: pair (k, j) of example b is column (b*slots + k)*slots + j.
  Mat<T> rel_in;             // (kRelationInputs, slots*slots*B) displacement features
  Mat<T> rel_pre;            // (Q, slots*slots*B) phi before/after
  Mat<T> rel_phi;            // (Q, slots*slots*B)   the leaky ReLU
  Mat<T> anchor_query;       // (P, B)
  Mat<T> anchor_probs;       // (slots, B)
  Mat<T> rel_feat;           // (Q, slots*B) sum_j a_j phi_kj
  Mat<T> rel_query;          // (Q, B)
};

// Forward pass. `dropout_mask` (H, B) of {0, 1/(1-p)} or nullptr for no dropout (test time).
// Returns the loss, the mean over the batch: kRegression loss_scale times the squared Euclidean
// error (m^2); kReferenceMixture the negative log-likelihood of the gold under the mixture (nats);
// with SourceAux and the batch's source_slot, plus source_aux times the moved block's cross-entropy.
template <typename T>
T BaselineForward(const BaselineConfig& config, const BaselineParams<T>& params,
                  const BaselineBatch<T>& batch, const std::type_identity_t<Mat<T>>* dropout_mask,
                  BaselineCache<T>* cache);

// Adds d(loss)/d(params) into `grads`. `dprediction` overrides the loss gradient when not null
// (gradient checks use a random upstream gradient; for kReferenceMixture it flows through the
// chosen block's proposal, the choice itself held fixed).
template <typename T>
void BaselineBackward(const BaselineConfig& config, const BaselineParams<T>& params,
                      const BaselineBatch<T>& batch, const BaselineCache<T>& cache,
                      BaselineParams<T>* grads, const std::type_identity_t<Mat<T>>* dprediction = nullptr);

// The advice an end-to-end model was trained to take (the paper's rows):
//   kNone: the baseline (M2).
//   kM4: advice tokens follow the instruction's, read jointly (no pre-training).
//   kM5: restrictive advice through the frozen pre-trained restrictive grounding model's features.
//   kM6: corrective advice through the frozen corrective grounding model's features.
enum class AdviceProtocol { kNone, kM4, kM5, kM6 };
const char* AdviceProtocolName(AdviceProtocol p);  // "none", "M4", "M5", "M6" (model files)
AdviceProtocol ParseAdviceProtocol(const std::string& name);  // throws std::invalid_argument

// A trained model: what it predicts, its configuration, vocabulary and float parameters.
struct BaselineModel {
  std::string name = "M2";       // row label in evaluation tables
  Quantity predicts = Quantity::kSource;
  BaselineConfig config;
  Vocabulary vocabulary;
  BaselineParams<float> params;
  int epoch = 0;                 // epoch that was selected on dev
  double dev_mean = 0.0;         // its dev mean error (block lengths)
  AdviceProtocol advice = AdviceProtocol::kNone;
  uint32_t grounding_fingerprint = 0;  // M5, M6: GroundingFingerprint of the frozen grounding model
};

// Encodes examples into a batch for the `predicts` coordinate, the absent slots as the config
// says (AbsentSlots). Throws on an empty instruction (naming it).
BaselineBatch<float> MakeBatch(const Vocabulary& vocabulary, const std::vector<const Example*>& examples,
                               Quantity predicts, const BaselineConfig& config);

// A typed instruction on a board as an example (no gold). Throws std::invalid_argument naming
// the block for a non-finite coordinate.
Example ExampleFor(const World& world, const std::string& instruction);

// Inference for a fixed model: tabulates the LSTM's input projection wx * embedding + b for every
// vocabulary word once, so a prediction costs only the recurrent part. Holds a reference to the
// model, which must outlive it.
class BaselinePredictor {
 public:
  // `threads` (1 or 2) serve single instructions (see LstmEngine); batches run on the calling thread.
  // A model with BaselineConfig::source_feature needs `source`, the predictor of its source model
  // (not owned; it must outlive this one).
  explicit BaselinePredictor(const BaselineModel& model, int threads = 1, const BaselinePredictor* source = nullptr);
  // An ensemble of `members` (not owned; they must outlive it): each predicts as its own predictor
  // would, their mixtures are pooled with equal weights and read by `readout`. Its breakdown holds
  // the members' averaged block_probs, each block's proposals averaged by their probabilities, the
  // likeliest block's such proposal, and offset = prediction - sum_k block_probs(k) w_k. Members:
  // at least 2 reference-mixture models of one quantity with one vocabulary, taking no advice,
  // not reading the moved block and not mirror-averaged; model() is the first. Throws std::invalid_argument naming the
  // member that differs.
  BaselinePredictor(const std::vector<const BaselineModel*>& members, EnsembleReadout readout, int threads = 1);
  ~BaselinePredictor();
  BaselinePredictor(const BaselinePredictor&) = delete;
  BaselinePredictor& operator=(const BaselinePredictor&) = delete;
  // Predictions (3, N) m for the examples, no dropout. `decorate(batch, first)` may add advice
  // to each batch of examples [first, first + batch->size()) before the forward pass.
  using Decorator = std::function<void(BaselineBatch<float>*, size_t first)>;
  Eigen::Matrix3Xd Predict(const std::vector<const Example*>& examples, const Decorator& decorate = nullptr) const;
  // One instruction on one world (`decorate` as above, with first = 0). Throws
  // std::invalid_argument on an empty instruction or a non-finite block coordinate.
  Eigen::Vector3d Predict(const World& world, const std::string& instruction, const Decorator& decorate = nullptr) const;
  // The same, with the two heads' parts: prediction = world * block_probs + offset
  // (kRegression) or the chosen block's position + offset (kReferenceMixture).
  struct Breakdown {
    Eigen::Vector3d prediction = Eigen::Vector3d::Zero();  // m
    Eigen::VectorXd block_probs;                           // (slots) reference-block softmax
    Eigen::Vector3d offset = Eigen::Vector3d::Zero();      // m, offsets * direction softmax (of the chosen block)
    // kReferenceMixture: the likeliest block's proposal (m), the prediction of the mode readout;
    // what a move grasps when the mean readout falls between two candidate blocks.
    std::optional<Eigen::Vector3d> likeliest;
    // kReferenceMixture: every slot's proposal (3, slots) m, its block's position plus its offset;
    // the mixture puts block_probs(k) on proposals.col(k). Empty for kRegression.
    Eigen::Matrix3Xd proposals;
  };
  Breakdown PredictBreakdown(const World& world, const std::string& instruction) const;
  // Breakdowns of many examples (as Predict(examples, decorate)).
  std::vector<Breakdown> PredictBreakdowns(const std::vector<const Example*>& examples,
                                           const Decorator& decorate = nullptr) const;
  const BaselineModel& model() const { return model_; }
  size_t ensemble_size() const { return members_.size(); }  // 0: one model

 private:
  // An ensemble's Run: the members' breakdowns pooled (no advice enters an ensemble's networks).
  void RunEnsemble(const std::vector<const Example*>& examples, const Decorator& decorate, Eigen::Matrix3Xd* out,
                   std::vector<Breakdown>* breakdowns) const;
  LstmEngine* Engine() const;
  void Run(const std::vector<const Example*>& examples, const Decorator& decorate, Eigen::Matrix3Xd* out,
           std::vector<Breakdown>* breakdowns) const;
  // Run after the moved block is filled in (source_feature): the mirror average, then RunOnce.
  void RunAveraged(const std::vector<const Example*>& examples, const Decorator& decorate, Eigen::Matrix3Xd* out,
                   std::vector<Breakdown>* breakdowns) const;
  // One forward pass (Run adds the mirror image's for BaselineConfig::mirror_average).
  void RunOnce(const std::vector<const Example*>& examples, const Decorator& decorate, Eigen::Matrix3Xd* out,
               std::vector<Breakdown>* breakdowns) const;

  const BaselineModel& model_;
  int threads_ = 1;
  const BaselinePredictor* source_ = nullptr;
  MatF word_gates_;  // (4H, V) wx * embedding.table + b
  mutable std::once_flag engine_once_;
  mutable std::unique_ptr<LstmEngine> engine_;
  std::vector<std::unique_ptr<BaselinePredictor>> members_;  // an ensemble's; empty for one model
  EnsembleReadout ensemble_readout_ = EnsembleReadout::kMedian;
};

// Forward pass with input gates taken from a per-word table (see BaselinePredictor); no dropout.
// A batch of one goes through `engine` when given (then only cache->last and the heads are filled).
void BaselineForwardTabulated(const BaselineConfig& config, const BaselineParams<float>& params,
                              const MatF& word_gates, const BaselineBatch<float>& batch,
                              BaselineCache<float>* cache, LstmEngine* engine = nullptr);

}  // namespace blocks::learn
