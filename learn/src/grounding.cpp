#include "blocks/learn/json_strict.h"
#include "blocks/learn/grounding.h"

#include <zlib.h>

#include <algorithm>
#include <array>
#include <cctype>
#include <cmath>
#include <limits>
#include <nlohmann/json.hpp>
#include <stdexcept>
#include <tuple>

#include "blocks/learn/tensor_file.h"
#include "blocks/learn/optim.h"

namespace blocks::learn {

using nlohmann::json;

const char* GroundingKindName(GroundingKind k) { return k == GroundingKind::kRestrictive ? "restrictive" : "corrective"; }
const char* SquareSamplingName(SquareSampling s) { return s == SquareSampling::kBalanced ? "balanced" : "symmetric"; }

template <typename T>
void GroundingParams<T>::Resize(const GroundingConfig& c) {
  embedding.Resize(c.vocab, c.embed);
  number.setZero(c.number_values ? c.embed : 0, c.number_values ? 1 : 0);
  lstm.Resize(c.embed, c.hidden);
  sentence.Resize(c.hidden, c.fc);
  axis_x.Resize(1, c.fc);
  axis_y.Resize(1, c.fc);
  axis_z.Resize(1, c.fc);
  out.Resize(c.fc, c.outputs());
}

template <typename T>
void GroundingParams<T>::Init(const GroundingConfig& c, Rng* rng) {
  Resize(c);
  FillUniform(&embedding.table, -1.0, 1.0, rng);
  if (c.number_values) FillUniform(&number, -1.0, 1.0, rng);  // (drawn after the table: models without it init as before)
  lstm.InitUniform(rng);
  sentence.InitUniform(rng);
  axis_x.InitUniform(rng);
  axis_y.InitUniform(rng);
  axis_z.InitUniform(rng);
  out.InitUniform(rng);
}

template <typename T>
TensorList<T> GroundingParams<T>::List() {
  TensorList<T> l;
  embedding.Append("embedding", &l);
  l.push_back({"embedding.number", &number});  // empty (and absent from files) without number values
  lstm.Append("lstm", &l);
  sentence.Append("sentence", &l);
  axis_x.Append("axis_x", &l);
  axis_y.Append("axis_y", &l);
  axis_z.Append("axis_z", &l);
  out.Append("out", &l);
  return l;
}

template <typename T>
TensorList<T> GroundingParams<T>::LstmList() {
  TensorList<T> l;
  lstm.Append("lstm", &l);
  return l;
}

template <typename T>
void GroundingFeatures(const GroundingConfig& cfg, const GroundingParams<T>& p, const std::vector<std::vector<int>>& tokens,
                       GroundingCache<T>* c) {
  c->lstm.layout = PackSequences(tokens, &c->order, &c->ids);
  EmbeddingForward(p.embedding, c->ids, &c->x);
  if (cfg.number_values) {
    BLOCKS_CHECK(static_cast<int>(cfg.word_value.size()) == cfg.vocab && p.number.rows() == cfg.embed, "number values");
    for (size_t i = 0; i < c->ids.size(); ++i)
      if (const double v = cfg.word_value[static_cast<size_t>(c->ids[i])]; v != 0)
        c->x.col(static_cast<Eigen::Index>(i)) += p.number * static_cast<T>(v);
  }
  const PackedLayout layout = c->lstm.layout;
  LstmForward(p.lstm, c->x, layout, &c->lstm);
  GatherLastHidden(c->lstm, c->order, tokens, &c->last);
  LinearForward(p.sentence, c->last, &c->feat_pre);
  LeakyReluForward(c->feat_pre, 0.0, &c->feat);
}

template <typename T>
T GroundingForward(const GroundingConfig& cfg, const GroundingParams<T>& p, const GroundingBatch<T>& b,
                   GroundingCache<T>* cache) {
  GroundingCache<T>& c = *cache;
  GroundingFeatures(cfg, p, b.tokens, &c);
  const Eigen::Index n = b.points.cols();
  BLOCKS_CHECK(static_cast<Eigen::Index>(b.owner.size()) == n, "grounding batch owner size");
  c.scaled = b.points * static_cast<T>(cfg.coordinate_scale);
  c.sum_pre.resize(cfg.fc, n);
  for (Eigen::Index i = 0; i < n; ++i)
    c.sum_pre.col(i) = c.feat.col(b.owner[static_cast<size_t>(i)]) + p.axis_x.w * c.scaled(0, i) + p.axis_x.b +
                       p.axis_y.w * c.scaled(1, i) + p.axis_y.b + p.axis_z.w * c.scaled(2, i) + p.axis_z.b;
  LeakyReluForward(c.sum_pre, 0.0, &c.sum);
  LinearForward(p.out, c.sum, &c.out);
  T loss = 0;
  if (cfg.kind == GroundingKind::kRestrictive) {
    SoftmaxForward(c.out, static_cast<const Mat<T>*>(nullptr), &c.probs);
    for (Eigen::Index i = 0; i < n; ++i) loss -= std::log(std::max(c.probs(b.label[static_cast<size_t>(i)], i), T(1e-30)));
  } else {
    for (Eigen::Index i = 0; i < n; ++i) {
      const Eigen::Vector3d from = b.points.col(i).template cast<double>();
      const Eigen::Vector3d to = c.out.col(i).template cast<double>();
      if (!Follows(static_cast<Direction>(b.label[static_cast<size_t>(i)]), from, to))
        loss += (c.out.col(i) - b.corrective_goal.col(i)).squaredNorm();
    }
  }
  return loss / static_cast<T>(n);
}

template <typename T>
void GroundingBackward(const GroundingConfig& cfg, const GroundingParams<T>& p, const GroundingBatch<T>& b,
                       const GroundingCache<T>& c, GroundingParams<T>* g, const std::type_identity_t<Mat<T>>* dout_in) {
  const Eigen::Index n = b.points.cols();
  Mat<T> dout;
  if (dout_in != nullptr) {
    dout = *dout_in;
  } else if (cfg.kind == GroundingKind::kRestrictive) {
    dout = c.probs / static_cast<T>(n);  // softmax + cross-entropy
    for (Eigen::Index i = 0; i < n; ++i) dout(b.label[static_cast<size_t>(i)], i) -= T(1) / static_cast<T>(n);
  } else {
    dout = Mat<T>::Zero(3, n);
    for (Eigen::Index i = 0; i < n; ++i) {
      const Eigen::Vector3d from = b.points.col(i).template cast<double>();
      const Eigen::Vector3d to = c.out.col(i).template cast<double>();
      if (!Follows(static_cast<Direction>(b.label[static_cast<size_t>(i)]), from, to))
        dout.col(i) = (T(2) / static_cast<T>(n)) * (c.out.col(i) - b.corrective_goal.col(i));
    }
  }
  Mat<T> dsum = Mat<T>::Zero(cfg.fc, n);
  LinearBackward(p.out, c.sum, dout, &g->out, &dsum);
  Mat<T> dsum_pre = Mat<T>::Zero(cfg.fc, n);
  LeakyReluBackward(c.sum_pre, dsum, 0.0, &dsum_pre);
  Mat<T> dfeat = Mat<T>::Zero(cfg.fc, static_cast<Eigen::Index>(b.tokens.size()));
  for (Eigen::Index i = 0; i < n; ++i) {
    dfeat.col(b.owner[static_cast<size_t>(i)]) += dsum_pre.col(i);
    g->axis_x.w += dsum_pre.col(i) * c.scaled(0, i);
    g->axis_y.w += dsum_pre.col(i) * c.scaled(1, i);
    g->axis_z.w += dsum_pre.col(i) * c.scaled(2, i);
  }
  const Mat<T> dbias = dsum_pre.rowwise().sum();
  g->axis_x.b += dbias;
  g->axis_y.b += dbias;
  g->axis_z.b += dbias;
  Mat<T> dfeat_pre = Mat<T>::Zero(cfg.fc, dfeat.cols());
  LeakyReluBackward(c.feat_pre, dfeat, 0.0, &dfeat_pre);
  Mat<T> dlast = Mat<T>::Zero(cfg.hidden, dfeat.cols());
  LinearBackward(p.sentence, c.last, dfeat_pre, &g->sentence, &dlast);
  Mat<T> dh = Mat<T>::Zero(cfg.hidden, c.lstm.layout.total);
  ScatterLastHidden(c.lstm, c.order, b.tokens, dlast, &dh);
  Mat<T> dx = Mat<T>::Zero(cfg.embed, c.lstm.layout.total);
  LstmBackward(p.lstm, c.x, c.lstm, dh, &g->lstm, &dx);
  EmbeddingBackward(c.ids, dx, &g->embedding);
  if (cfg.number_values)
    for (size_t i = 0; i < c.ids.size(); ++i)
      if (const double v = cfg.word_value[static_cast<size_t>(c.ids[i])]; v != 0)
        g->number += dx.col(static_cast<Eigen::Index>(i)) * static_cast<T>(v);
}

#define BLOCKS_GROUNDING_INSTANTIATE(T)                                                                        \
  template struct GroundingParams<T>;                                                                          \
  template void GroundingFeatures(const GroundingConfig&, const GroundingParams<T>&, const std::vector<std::vector<int>>&, \
                                  GroundingCache<T>*);                                                         \
  template T GroundingForward(const GroundingConfig&, const GroundingParams<T>&, const GroundingBatch<T>&,     \
                              GroundingCache<T>*);                                                             \
  template void GroundingBackward(const GroundingConfig&, const GroundingParams<T>&, const GroundingBatch<T>&, \
                                  const GroundingCache<T>&, GroundingParams<T>*, const Mat<T>*);
BLOCKS_GROUNDING_INSTANTIATE(float)
BLOCKS_GROUNDING_INSTANTIATE(double)

// ---- data generation ------------------------------------------------------------------------

namespace {

const double kLevels[5] = {0.0762, 0.2286, 0.381, 0.5334, 0.6858};

Eigen::Vector3d RandomPoint(Rng* rng) {
  return {rng->Uniform(-kBoardHalf, kBoardHalf), kLevels[rng->Below(5)], rng->Uniform(-kBoardHalf, kBoardHalf)};
}

// Half of the training points fall near a region boundary, where the decision is hard: within
// 5 cm, or (half of those) within 5 mm.
Eigen::Vector3d TrainingPoint(const Region& r, bool inside, Rng* rng) {
  for (int tries = 0; tries < 1000; ++tries) {
    Eigen::Vector3d p = RandomPoint(rng);
    if (rng->Uniform() < 0.5) {
      const double edges[4] = {r.x_min, r.x_max, r.z_min, r.z_max};
      const int e = rng->Below(4);
      if (std::abs(edges[e]) < kBoardHalf) {
        const double band = rng->Uniform() < 0.5 ? 0.05 : 0.005;
        const double v = std::clamp(edges[e] + rng->Uniform(-band, band), -kBoardHalf, kBoardHalf);
        (e < 2 ? p.x() : p.z()) = v;
      }
    }
    if (r.Contains(p) == inside) return p;
  }
  return RandomPoint(rng);
}

// A square's training point drawn as SquareSampling::kSymmetric says: half uniform on the board
// (inside at the evaluation's prior), half within a band of one of its borders inside the board,
// uniform along that border and equally likely on either side. Balanced drawing puts more inside
// than outside points next to a border, which moves a soft boundary outwards by millimetres.
Eigen::Vector3d SymmetricSquarePoint(const Region& r, Rng* rng) {
  Eigen::Vector3d p = RandomPoint(rng);
  if (rng->Uniform() < 0.5) return p;
  std::vector<int> borders;  // 0 x_min, 1 x_max, 2 z_min, 3 z_max
  const double edges[4] = {r.x_min, r.x_max, r.z_min, r.z_max};
  for (int e = 0; e < 4; ++e)
    if (std::abs(edges[e]) < kBoardHalf - 1e-9) borders.push_back(e);
  if (borders.empty()) return p;
  const int e = borders[static_cast<size_t>(rng->Below(static_cast<int>(borders.size())))];
  const double u = rng->Uniform();
  const double band = u < 0.5 ? 0.05 : u < 0.75 ? 0.005 : 0.001;  // m
  const double across = std::clamp(edges[e] + rng->Uniform(-band, band), -kBoardHalf, kBoardHalf);
  if (e < 2) {
    p.x() = across;
    p.z() = rng->Uniform(r.z_min, r.z_max);
  } else {
    p.z() = across;
    p.x() = rng->Uniform(r.x_min, r.x_max);
  }
  return p;
}

// Word dropout on a square's sentence: filler words (all but the numbers, the minus sign, "x"
// and "z", which carry the centre) become <unk>, and one <unk> may be inserted among them, so that
// a phrasing with words the model never saw reads like one it was trained on.
void DropSquareFiller(const std::vector<std::string>& words, double rate, Rng* rng, std::vector<int>* ids) {
  std::vector<size_t> filler;
  for (size_t i = 0; i < words.size(); ++i) {
    const std::string& w = words[i];
    const bool content = w == "x" || w == "z" || w == "-" || IsNumberWord(w);
    if (content) continue;
    filler.push_back(i);
    if (rng->Uniform() < rate) (*ids)[i] = Vocabulary::kUnknown;
  }
  if (!filler.empty() && rng->Uniform() < rate) {
    const size_t at = filler[static_cast<size_t>(rng->Below(static_cast<int>(filler.size())))];
    ids->insert(ids->begin() + static_cast<std::ptrdiff_t>(at), Vocabulary::kUnknown);
  }
}

// `training` null: an evaluation draw (uniform points); otherwise a training draw by its recipe.
GroundingBatch<float> SampleBatch(const GroundingModel& m, int sentences, int points, SentenceSet set, Rng* rng,
                                  const GroundingTrainConfig* training, bool centred_only = false) {
  const bool balanced = training != nullptr;
  const bool symmetric = training != nullptr && training->square_sampling == SquareSampling::kSymmetric;
  GroundingBatch<float> b;
  b.points.resize(3, sentences * points);
  b.corrective_goal.resize(3, sentences * points);
  for (int s = 0; s < sentences; ++s) {
    std::string text;
    int label_base = 0;
    Region region;
    // (Models without squares draw exactly as before squares existed.)
    const bool square = m.config.kind == GroundingKind::kRestrictive && m.config.centred_squares &&
                        (centred_only || rng->Below(2) == 0);
    if (square) {
      const int step = m.config.square_step_cm, n = 80 / step + 1;
      CentredSquare sq;
      sq.x_cm = step * rng->Below(n) - 40;
      sq.z_cm = step * rng->Below(n) - 40;
      region = sq.region();
      text = CentredSentence(sq, rng->Below(2) == 0 ? Quantity::kSource : Quantity::kTarget, set, rng);
    } else if (m.config.kind == GroundingKind::kRestrictive) {
      const auto name = static_cast<RegionName>(rng->Below(kNumRegionNames));
      region = RegionOf(name);
      text = RestrictiveSentence(name, rng->Below(2) == 0 ? Quantity::kSource : Quantity::kTarget, set, rng);
    } else {
      label_base = rng->Below(kNumDirections);
      text = CorrectiveSentence(static_cast<Direction>(label_base), set, rng);
    }
    const auto words = GroundingTokens(m.config, text);
    b.tokens.push_back(m.vocabulary.Encode(words));
    if (square && symmetric && training->square_word_dropout > 0)
      DropSquareFiller(words, training->square_word_dropout, rng, &b.tokens.back());
    for (int k = 0; k < points; ++k) {
      const int i = s * points + k;
      Eigen::Vector3d p;
      if (m.config.kind == GroundingKind::kRestrictive) {
        p = square && symmetric ? SymmetricSquarePoint(region, rng)
            : balanced          ? TrainingPoint(region, k % 2 == 0, rng)
                                : RandomPoint(rng);
        b.label.push_back(region.Contains(p) ? 1 : 0);
      } else {
        p = RandomPoint(rng);
        b.label.push_back(label_base);
        // A random point that follows: uniform along the advised axis on the allowed side.
        Eigen::Vector3d goal = p;
        const auto d = static_cast<Direction>(label_base);
        double& axis = (d == Direction::kUp || d == Direction::kDown) ? goal.z() : goal.x();
        const bool increase = d == Direction::kUp || d == Direction::kRight;
        const double cur = axis;
        axis = increase ? rng->Uniform(cur, std::max(cur, kBoardHalf) + 0.1524) : rng->Uniform(std::min(cur, -kBoardHalf) - 0.1524, cur);
        b.corrective_goal.col(i) = goal.cast<float>();
      }
      b.points.col(i) = p.cast<float>();
      b.owner.push_back(s);
    }
  }
  return b;
}

double BatchAccuracy(const GroundingModel& m, const GroundingBatch<float>& b, const GroundingCache<float>& c) {
  int ok = 0;
  const auto n = b.points.cols();
  for (Eigen::Index i = 0; i < n; ++i) {
    if (m.config.kind == GroundingKind::kRestrictive) {
      ok += (c.probs(1, i) > 0.5f ? 1 : 0) == b.label[static_cast<size_t>(i)];
    } else {
      ok += Follows(static_cast<Direction>(b.label[static_cast<size_t>(i)]), b.points.col(i).cast<double>(),
                    c.out.col(i).cast<double>());
    }
  }
  return static_cast<double>(ok) / static_cast<double>(n);
}

}  // namespace

bool IsNumberWord(const std::string& w) {
  const size_t first = !w.empty() && w[0] == '-' ? 1 : 0;
  if (first >= w.size()) return false;
  return std::all_of(w.begin() + static_cast<std::ptrdiff_t>(first), w.end(),
                     [](char c) { return std::isdigit(static_cast<unsigned char>(c)) != 0; });
}

std::vector<std::string> GroundingTokens(const GroundingConfig& c, const std::string& text) {
  std::vector<std::string> t = TokenizeAdvice(text);
  if (!c.number_values) return t;
  std::vector<std::string> out;
  for (size_t i = 0; i < t.size(); ++i) {
    if (t[i] == "-" && i + 1 < t.size() && IsNumberWord(t[i + 1])) {  // (a token never starts with '-')
      out.push_back("-" + t[i + 1]);
      ++i;
    } else {
      out.push_back(t[i]);
    }
  }
  return out;
}

std::vector<double> NumberWordValues(const Vocabulary& v) {
  std::vector<double> values(static_cast<size_t>(v.size()), 0.0);
  for (int id = 0; id < v.size(); ++id) {
    const std::string& w = v.words()[static_cast<size_t>(id)];
    // Longer digit strings than a centre's are words like any other (no overflow, no huge input).
    if (IsNumberWord(w) && w.size() <= 4) values[static_cast<size_t>(id)] = std::stoi(w) / 40.0;
  }
  return values;
}

void GroundingModel::SetVocabulary(Vocabulary v) {
  vocabulary = std::move(v);
  config.vocab = vocabulary.size();
  config.word_value = config.number_values ? NumberWordValues(vocabulary) : std::vector<double>{};
}

Vocabulary GroundingVocabulary(GroundingKind kind, bool centred_squares, int square_step_cm, bool number_values) {
  std::vector<std::vector<std::string>> sentences;
  for (const auto& s : kind == GroundingKind::kRestrictive ? AllRestrictiveSentences(SentenceSet::kTrain)
                                                           : AllCorrectiveSentences(SentenceSet::kTrain))
    sentences.push_back(Tokenize(s));
  if (centred_squares)
    for (const auto& s : CentredVocabularySentences(SentenceSet::kTrain, square_step_cm)) sentences.push_back(Tokenize(s));
  if (centred_squares && number_values) {  // the negative centres as one word each
    std::vector<std::string> negative;
    for (int v = square_step_cm; v <= 40; v += square_step_cm) negative.push_back("-" + std::to_string(v));
    sentences.push_back(negative);
  }
  return Vocabulary::Build(sentences, 1);
}

namespace {

// What a grounding run's checkpoint must match to be resumed: every option of the run.
json GroundingRunIdentity(GroundingKind kind, const GroundingTrainConfig& tc, const GroundingConfig& c) {
  return {{"kind", GroundingKindName(kind)},
          {"steps", tc.steps},
          {"sentences_per_batch", tc.sentences_per_batch},
          {"points_per_sentence", tc.points_per_sentence},
          {"learning_rate", tc.learning_rate},
          {"lstm_clip", tc.lstm_clip},
          {"seed", tc.seed},
          {"coordinate_scale", tc.coordinate_scale},
          {"final_lr_fraction", tc.final_lr_fraction},
          {"centred_squares", tc.centred_squares},
          {"square_step_cm", tc.square_step_cm},
          {"number_values", tc.number_values},
          {"square_sampling", SquareSamplingName(tc.square_sampling)},
          {"square_word_dropout", tc.square_word_dropout},
          {"vocab", c.vocab},
          {"embed", c.embed},
          {"hidden", c.hidden},
          {"fc", c.fc}};
}

}  // namespace

GroundingModel TrainGrounding(GroundingKind kind, const GroundingTrainConfig& tc,
                              const std::function<void(int64_t, double, double)>& progress, int report_every,
                              const std::filesystem::path& checkpoint, int checkpoint_every, GroundingWork* work) {
  if (report_every < 1 || checkpoint_every < 1 || checkpoint_every % report_every != 0)
    throw std::invalid_argument("grounding checkpoints every " + std::to_string(checkpoint_every) +
                                " steps: a positive multiple of the report interval " + std::to_string(report_every));
  GroundingModel m;
  m.config.kind = kind;
  m.config.coordinate_scale = tc.coordinate_scale;
  for (const auto& [name, width] : {std::pair{"embedding", tc.embed}, {"hidden", tc.hidden}, {"fc", tc.fc}})
    if (width < 1 || width > kMaxModelWidth)
      throw std::invalid_argument(std::string("grounding model ") + name + " width " + std::to_string(width) + " (in [1, " +
                                  std::to_string(kMaxModelWidth) + "])");
  m.config.embed = tc.embed;
  m.config.hidden = tc.hidden;
  m.config.fc = tc.fc;
  if (tc.centred_squares && kind != GroundingKind::kRestrictive)
    throw std::invalid_argument("input-specific squares are restrictive advice");
  if (tc.square_step_cm < 1 || 40 % tc.square_step_cm != 0)
    throw std::invalid_argument("square grid step " + std::to_string(tc.square_step_cm) + " cm (a divisor of 40)");
  if (!(tc.square_word_dropout >= 0 && tc.square_word_dropout < 1))
    throw std::invalid_argument("square word dropout " + std::to_string(tc.square_word_dropout) + " (in [0, 1))");
  if (!tc.centred_squares && (tc.square_sampling != SquareSampling::kBalanced || tc.square_word_dropout > 0))
    throw std::invalid_argument(std::string("square sampling ") + SquareSamplingName(tc.square_sampling) + " and word dropout " +
                                std::to_string(tc.square_word_dropout) + " need a language with input-specific squares (centred squares)");
  if (tc.square_sampling == SquareSampling::kBalanced && tc.square_word_dropout > 0)
    throw std::invalid_argument("square word dropout " + std::to_string(tc.square_word_dropout) + " goes with symmetric square sampling");
  if (tc.number_values && !tc.centred_squares) throw std::invalid_argument("number values need a language with input-specific squares (centred squares)");
  m.config.centred_squares = tc.centred_squares;
  m.config.square_step_cm = tc.square_step_cm;
  m.config.number_values = tc.number_values;
  m.square_sampling = tc.square_sampling;
  m.square_word_dropout = tc.square_word_dropout;
  m.SetVocabulary(GroundingVocabulary(kind, tc.centred_squares, tc.square_step_cm, tc.number_values));
  Rng init(MixSeed({tc.seed, 0x6A0u, static_cast<uint64_t>(kind)}));
  m.params.Init(m.config, &init);
  GroundingParams<float> grads;
  grads.Resize(m.config);
  auto params = m.params.List();
  auto glist = grads.List();
  auto lstm_grads = grads.LstmList();
  AdamState adam;
  adam.Init(params);
  AdamConfig ac;
  ac.learning_rate = tc.learning_rate;
  Rng rng(MixSeed({tc.seed, 0xDA7Au, static_cast<uint64_t>(kind)}));
  GroundingCache<float> cache;
  double loss_sum = 0, acc_sum = 0;
  int window = 0;
  int first = 1;
  const std::string identity = GroundingRunIdentity(kind, tc, m.config).dump();
  if (!checkpoint.empty()) {
    CheckpointProgress at;
    if (ReadCheckpoint(checkpoint, "grounding-checkpoint", identity, m.vocabulary.words(), params, &adam, &at)) {
      try {
        const json h = json::parse(at.history);
        first = h.at("step").get<int>() + 1;
        std::array<uint64_t, 4> state{};
        for (size_t i = 0; i < state.size(); ++i) state[i] = std::stoull(h.at("rng").at(i).get<std::string>());
        rng.Restore(state);
      } catch (const std::exception& e) {
        throw std::runtime_error(checkpoint.string() + ": malformed grounding checkpoint progress: " + e.what());
      }
      if (first < 2 || first > tc.steps + 1)
        throw std::runtime_error(checkpoint.string() + ": checkpoint at step " + std::to_string(first - 1) + " of " +
                                 std::to_string(tc.steps));
      m.steps = first - 1;
    }
  }
  for (int step = first; step <= tc.steps; ++step) {
    const auto batch = SampleBatch(m, tc.sentences_per_batch, tc.points_per_sentence, SentenceSet::kTrain, &rng, &tc);
    if (work != nullptr) {
      work->sentences += static_cast<int64_t>(batch.tokens.size());
      for (const auto& t : batch.tokens) work->tokens += static_cast<int64_t>(t.size());
      work->points += batch.points.cols();
    }
    ZeroAll(glist);
    loss_sum += GroundingForward(m.config, m.params, batch, &cache);
    acc_sum += BatchAccuracy(m, batch, cache);
    ++window;
    GroundingBackward(m.config, m.params, batch, cache, &grads);
    ClipGlobalNorm(lstm_grads, tc.lstm_clip);  // the paper clips the LSTM's gradients
    ac.learning_rate = tc.learning_rate * (1.0 - (1.0 - tc.final_lr_fraction) * (step - 1) / std::max(1, tc.steps - 1));
    AdamStep(ac, params, glist, &adam);
    m.steps = step;
    if (progress && (step % report_every == 0 || step == tc.steps)) {
      progress(step, loss_sum / window, acc_sum / window);
      loss_sum = acc_sum = 0;
      window = 0;
    }
    if (!checkpoint.empty() && step % checkpoint_every == 0 && step < tc.steps) {
      json h = {{"step", step}, {"rng", json::array()}};
      for (const uint64_t v : rng.State()) h["rng"].push_back(std::to_string(v));  // (JSON numbers are doubles)
      CheckpointProgress at;
      at.history = h.dump();
      WriteCheckpoint(checkpoint, "grounding-checkpoint", identity, at, m.vocabulary.words(), params, adam);
    }
  }
  return m;
}

GroundingEval EvaluateGrounding(const GroundingModel& m, SentenceSet set, int n, uint64_t seed, bool centred_only) {
  if (centred_only && !m.config.centred_squares) throw std::invalid_argument("the model's language has no input-specific squares");
  Rng rng(MixSeed({seed, 0xE7A1u}));
  GroundingCache<float> cache;
  GroundingEval e;
  double ok = 0;
  const int per = 10;
  for (int done = 0; done < n; done += 32 * per) {
    const auto b = SampleBatch(m, 32, per, set, &rng, nullptr, centred_only);
    GroundingForward(m.config, m.params, b, &cache);
    ok += BatchAccuracy(m, b, cache) * static_cast<double>(b.points.cols());
    e.n += static_cast<int>(b.points.cols());
  }
  e.accuracy = ok / e.n;
  return e;
}

namespace {

std::vector<int> EncodeAdvice(const GroundingModel& m, const std::string& advice, std::string* unknown) {
  const auto tokens = GroundingTokens(m.config, advice);
  if (unknown != nullptr) {
    for (const auto& t : tokens)
      if (m.vocabulary.Id(t) == Vocabulary::kUnknown) *unknown += (unknown->empty() ? "" : ", ") + t;
  }
  return m.vocabulary.Encode(tokens);
}

}  // namespace

Eigen::VectorXf AdviceFeatures(const GroundingModel& m, const std::string& advice) {
  const auto ids = EncodeAdvice(m, advice, nullptr);
  if (ids.empty()) throw std::invalid_argument("empty advice");
  GroundingCache<float> c;
  GroundingFeatures(m.config, m.params, {ids}, &c);
  return c.feat.col(0);
}

GroundedAdvice::GroundedAdvice(const GroundingModel& model, std::string text) : model_(&model), text_(std::move(text)) {
  if (text_.size() > kMaxAdviceChars) {
    reason_ = "advice is longer than " + std::to_string(kMaxAdviceChars) + " characters";
    return;
  }
  std::string unknown;
  const auto ids = EncodeAdvice(model, text_, &unknown);
  if (ids.empty()) {
    reason_ = "empty advice";
    return;
  }
  if (const auto refused = RefusedAdvice(text_)) {
    reason_ = *refused;
    return;
  }
  {
    const auto tokens = TokenizeAdvice(text_);
    if (std::find(tokens.begin(), tokens.end(), "or") != tokens.end()) {
      disjunction_ = true;
      if (kind() != GroundingKind::kRestrictive) {
        reason_ = "corrective advice names one direction, not a choice of directions";
        return;
      }
      // The clauses are the tokens between the "or"s (each strictly shorter than the whole).
      std::vector<std::string> clauses(1);
      for (const auto& t : tokens) {
        if (t == "or") {
          clauses.emplace_back();
        } else {
          clauses.back() += (clauses.back().empty() ? "" : " ") + t;
        }
      }
      for (const auto& clause : clauses) {
        parts_.emplace_back(model, clause);
        if (!parts_.back().understood()) {
          reason_ = "\"" + parts_.back().text() + "\" (one of the choices) is not understood: " + parts_.back().reason();
          parts_.clear();
          return;
        }
      }
      if (parts_.size() < 2) {
        parts_.clear();
        reason_ = "\"or\" joins no two regions";
        return;
      }
      understood_ = true;
      return;
    }
  }
  features_ = AdviceFeatures(model, text_);
  // Function words outside the vocabulary are harmless (the test paraphrases have them); the
  // advice must still contain a region or direction word the model knows.
  static const std::vector<std::string> kContent = {"left", "right", "top", "bottom", "upper", "lower", "up", "down"};
  bool content = false;
  for (const auto& t : TokenizeAdvice(text_)) {
    content |= std::find(kContent.begin(), kContent.end(), t) != kContent.end();
    content |= model.config.centred_squares && (t == "x" || t == "z");  // a square's centre
  }
  if (!content) {
    reason_ = std::string("no region or direction word (left, right, top, bottom, upper, lower, up, down") +
              (model.config.centred_squares ? "; or a square's centre: x, z)" : ")") +
              (unknown.empty() ? std::string() : "; unknown words: " + unknown);
    return;
  }
  if (kind() == GroundingKind::kRestrictive) {
    // Confidence over the board: a probe grid at table height.
    const int g = 9;
    std::vector<Eigen::Vector3d> probes;
    for (int i = 0; i < g; ++i)
      for (int j = 0; j < g; ++j) probes.emplace_back(-0.7 + 1.4 * i / (g - 1), 0.0762, -0.7 + 1.4 * j / (g - 1));
    const MatF out = Head(probes);
    double conf = 0;
    for (Eigen::Index i = 0; i < out.cols(); ++i) conf += std::abs(out(1, i) - 0.5f);
    conf /= static_cast<double>(out.cols());
    if (conf < 0.4) {
      reason_ = "the model is not confident about this advice over the board";
      return;
    }
  }
  understood_ = true;
  if (!unknown.empty()) reason_ = "ignored unknown words: " + unknown;
}

MatF GroundedAdvice::Head(const std::vector<Eigen::Vector3d>& points) const {
  BLOCKS_CHECK(features_.size() == model_->config.fc, "advice without features");
  const GroundingConfig& cfg = model_->config;
  const GroundingParams<float>& p = model_->params;
  const auto scale = static_cast<float>(cfg.coordinate_scale);
  const auto n = static_cast<Eigen::Index>(points.size());
  // The point part of GroundingForward, with the sentence's features computed once.
  MatF sum_pre(cfg.fc, n), sum, out;
  for (Eigen::Index i = 0; i < n; ++i) {
    const Eigen::Vector3d& pt = points[static_cast<size_t>(i)];
    if (!pt.allFinite()) throw std::invalid_argument("point is not finite");
    const Eigen::Vector3f sc = pt.cast<float>() * scale;
    sum_pre.col(i) = features_ + p.axis_x.w * sc.x() + p.axis_x.b + p.axis_y.w * sc.y() + p.axis_y.b +
                     p.axis_z.w * sc.z() + p.axis_z.b;
  }
  LeakyReluForward(sum_pre, 0.0, &sum);
  LinearForward(p.out, sum, &out);
  if (cfg.kind != GroundingKind::kRestrictive) return out;
  MatF probs;
  SoftmaxForward(out, static_cast<const MatF*>(nullptr), &probs);
  return probs;
}

std::vector<double> GroundedAdvice::InsideProbability(const std::vector<Eigen::Vector3d>& points) const {
  if (kind() != GroundingKind::kRestrictive)
    throw std::invalid_argument("\"" + text_ + "\" is read by a corrective model: it names no region");
  if (disjunction_) {
    if (parts_.empty()) throw std::invalid_argument("advice \"" + text_ + "\" is not understood: " + reason_);
    std::vector<double> r(points.size(), 0.0);
    for (const auto& part : parts_) {
      const auto p = part.InsideProbability(points);
      for (size_t k = 0; k < r.size(); ++k) r[k] = std::max(r[k], p[k]);
    }
    return r;
  }
  if (features_.size() == 0) throw std::invalid_argument("advice \"" + text_ + "\" has no words");
  const MatF out = Head(points);
  std::vector<double> r(points.size());
  for (size_t k = 0; k < points.size(); ++k) r[k] = out(1, static_cast<Eigen::Index>(k));
  return r;
}

std::vector<Eigen::Vector3d> GroundedAdvice::Corrected(const std::vector<Eigen::Vector3d>& points) const {
  if (kind() != GroundingKind::kCorrective)
    throw std::invalid_argument("\"" + text_ + "\" is read by a restrictive model: it names no direction");
  if (features_.size() == 0) throw std::invalid_argument("advice \"" + text_ + "\" has no words");
  const MatF out = Head(points);
  std::vector<Eigen::Vector3d> r;
  for (Eigen::Index k = 0; k < out.cols(); ++k) r.push_back(out.col(k).cast<double>());
  return r;
}

std::shared_ptr<const GroundedAdvice> GroundedAdviceCache::Read(const std::string& text) const {
  {
    const std::lock_guard<std::mutex> lock(mu_);
    if (const auto it = readings_.find(text); it != readings_.end()) return it->second;
  }
  // Read outside the lock: two threads may read one sentence at once, to the same result.
  auto g = std::make_shared<const GroundedAdvice>(*model_, text);
  const std::lock_guard<std::mutex> lock(mu_);
  if (readings_.size() >= kMaxReadings) readings_.clear();
  return readings_.emplace(text, std::move(g)).first->second;
}

GroundResult Ground(const GroundingModel& m, const std::string& advice, const Eigen::Vector3d& point) {
  if (!point.allFinite()) throw std::invalid_argument("point is not finite");
  const GroundedAdvice g(m, advice);
  GroundResult r;
  r.understood = g.understood();
  r.reason = g.reason();
  if (!g.understood()) return r;
  if (g.kind() == GroundingKind::kRestrictive)
    r.inside_probability = g.InsideProbability({point})[0];
  else
    r.corrected = g.Corrected({point})[0];
  return r;
}

std::vector<Region> RegionCells(const GroundedAdvice& advice, int cells) {
  if (cells < 1 || cells > 1024) throw std::invalid_argument("region cells " + std::to_string(cells));
  std::vector<Region> out;
  if (!advice.understood() || advice.kind() != GroundingKind::kRestrictive) return out;
  const double cell = 2 * kBoardHalf / cells;
  std::vector<Eigen::Vector3d> centres;
  for (int i = 0; i < cells; ++i)
    for (int j = 0; j < cells; ++j)
      centres.emplace_back(-kBoardHalf + (i + 0.5) * cell, 0.0762, -kBoardHalf + (j + 0.5) * cell);
  const std::vector<double> p = advice.InsideProbability(centres);
  for (size_t k = 0; k < p.size(); ++k) {
    if (p[k] <= 0.5) continue;
    Region r;
    r.x_min = centres[k].x() - cell / 2;
    r.x_max = centres[k].x() + cell / 2;
    r.z_min = centres[k].z() - cell / 2;
    r.z_max = centres[k].z() + cell / 2;
    out.push_back(r);
  }
  return out;
}

namespace {

// A point and its four neighbours `margin` away in x and z: accepted with margin when all five are.
// Neighbours are clamped onto the board, so (as in FollowRestrictiveAdvice's erosion) the board's
// edge is no boundary of a region (and no neighbour is off the board).
constexpr size_t kMarginProbes = 5;
void AppendMarginProbes(const Eigen::Vector3d& p, double margin, std::vector<Eigen::Vector3d>* out) {
  auto on_board = [](double v) { return std::clamp(v, -kBoardHalf, kBoardHalf); };
  out->push_back(p);
  for (const double d : {-margin, margin}) {
    out->push_back(Eigen::Vector3d(on_board(p.x() + d), p.y(), p.z()));
    out->push_back(Eigen::Vector3d(p.x(), p.y(), on_board(p.z() + d)));
  }
}
bool AcceptedProbes(const std::vector<double>& prob, size_t first) {
  for (size_t k = first; k < first + kMarginProbes; ++k)
    if (!(prob[k] > kFollowConfidence)) return false;
  return true;
}
void CheckRestrictive(const GroundedAdvice& a, double margin) {
  if (a.kind() != GroundingKind::kRestrictive)
    throw std::invalid_argument("following advice needs a restrictive grounding model");
  if (!(margin >= 0 && margin < kBoardHalf)) throw std::invalid_argument("follow margin " + std::to_string(margin) + " m");
}

}  // namespace

RegionCheck CheckInsideWithMargin(const GroundedAdvice& advice, const std::vector<Eigen::Vector3d>& points,
                                  double margin) {
  CheckRestrictive(advice, margin);
  std::vector<Eigen::Vector3d> pts;
  pts.reserve(points.size() * kMarginProbes);
  for (const auto& p : points) {
    if (!p.allFinite()) throw std::invalid_argument("point to check against advice is not finite");
    AppendMarginProbes(p, margin, &pts);
  }
  RegionCheck r;
  r.understood = advice.understood();
  r.reason = advice.reason();
  if (!r.understood) return r;
  const std::vector<double> prob = advice.InsideProbability(pts);
  for (size_t i = 0; i < points.size(); ++i) r.accepted.push_back(AcceptedProbes(prob, i * kMarginProbes));
  return r;
}

FollowResult FollowRestrictiveAdvice(const GroundedAdvice& advice, const Eigen::Vector3d& point, double margin) {
  CheckRestrictive(advice, margin);
  if (!point.allFinite()) throw std::invalid_argument("point to follow advice from is not finite");
  const int n = static_cast<int>(std::lround(2 * kBoardHalf / kFollowGridStep)) + 1;  // grid cells per side
  const int reach = static_cast<int>(std::ceil(margin / kFollowGridStep - 1e-9));   // margin in cells
  auto coord = [&](int i) { return -kBoardHalf + kFollowGridStep * i; };
  // Every region of the advice language lies on the board, so first onto the board.
  const Eigen::Vector3d on_board(std::clamp(point.x(), -kBoardHalf, kBoardHalf), point.y(),
                                 std::clamp(point.z(), -kBoardHalf, kBoardHalf));
  FollowResult r;
  r.understood = advice.understood();
  r.reason = advice.reason();
  r.point = point;
  if (!r.understood) return r;
  // The point itself first: accepted, it needs no grid (a point's value does not depend on the
  // others asked with it).
  if (CheckInsideWithMargin(advice, {on_board}, margin).accepted[0]) {
    r.moved = on_board != point;
    r.point = on_board;
    return r;
  }
  std::vector<Eigen::Vector3d> pts;
  pts.reserve(static_cast<size_t>(n * n));
  for (int i = 0; i < n; ++i)
    for (int j = 0; j < n; ++j) pts.emplace_back(coord(i), point.y(), coord(j));  // (x_i, z_j)
  const std::vector<double> p = advice.InsideProbability(pts);
  // Erode the accepted grid by the margin (square neighbourhood; cells off the board do not
  // reject, so the board's edge is no boundary of the region), then take the nearest cell. The
  // square erosion is separable: along z within each row, then along x.
  auto accepted = [&](int i, int j) {
    return i < 0 || j < 0 || i >= n || j >= n || p[static_cast<size_t>(i * n + j)] > kFollowConfidence;
  };
  auto eroded = [&](int erode) {
    std::vector<char> rows(static_cast<size_t>(n * n)), out(static_cast<size_t>(n * n));
    for (int i = 0; i < n; ++i)
      for (int j = 0; j < n; ++j) {
        bool ok = true;
        for (int d = -erode; d <= erode && ok; ++d) ok = accepted(i, j + d);
        rows[static_cast<size_t>(i * n + j)] = ok;
      }
    for (int i = 0; i < n; ++i)
      for (int j = 0; j < n; ++j) {
        bool ok = true;
        for (int d = -erode; d <= erode && ok; ++d) ok = i + d < 0 || i + d >= n || rows[static_cast<size_t>((i + d) * n + j)];
        out[static_cast<size_t>(i * n + j)] = ok;
      }
    return out;
  };
  auto best = [&](int erode) {
    const std::vector<char> inside = eroded(erode);
    double best_d2 = std::numeric_limits<double>::infinity();
    Eigen::Vector3d best_p = point;
    for (int i = 0; i < n; ++i)
      for (int j = 0; j < n; ++j) {
        if (!inside[static_cast<size_t>(i * n + j)]) continue;
        const double d2 = std::pow(coord(i) - on_board.x(), 2) + std::pow(coord(j) - on_board.z(), 2);
        if (d2 < best_d2) {
          best_d2 = d2;
          best_p = Eigen::Vector3d(coord(i), point.y(), coord(j));
        }
      }
    return std::make_pair(best_d2 < std::numeric_limits<double>::infinity(), best_p);
  };
  auto [found, q] = best(reach);
  if (!found) std::tie(found, q) = best(0);  // a region narrower than the margin
  if (!found) {
    r.understood = false;
    r.reason = "the advice's region holds no point of the board";
    return r;
  }
  r.moved = true;
  r.point = q;
  return r;
}

uint32_t GroundingFingerprint(const GroundingModel& m) {
  uLong crc = crc32(0L, Z_NULL, 0);
  const int dims[5] = {m.config.vocab, m.config.embed, m.config.hidden, m.config.fc, static_cast<int>(m.config.kind)};
  crc = crc32(crc, reinterpret_cast<const Bytef*>(dims), sizeof dims);
  auto p = m.params;
  return TensorsFingerprint(p.List(), static_cast<uint32_t>(crc));  // skips empty tensors (none here today)
}

void SaveGroundingModel(const std::filesystem::path& path, const GroundingModel& m) {
  TensorFile f;
  f.kind = "grounding-model";
  json meta{{"kind", GroundingKindName(m.config.kind)}, {"vocab", m.config.vocab}, {"embed", m.config.embed},
                    {"hidden", m.config.hidden}, {"fc", m.config.fc}, {"coordinate_scale", m.config.coordinate_scale},
                    {"centred_squares", m.config.centred_squares},
                    {"square_step_cm", m.config.square_step_cm},
                    {"steps", m.steps}};
  if (m.config.number_values) meta["number_values"] = true;  // (absent: files of the first recipe stay byte-identical)
  if (m.square_sampling != SquareSampling::kBalanced) {
    meta["square_sampling"] = SquareSamplingName(m.square_sampling);
    meta["square_word_dropout"] = m.square_word_dropout;
  }
  f.metadata = meta.dump();
  f.words = m.vocabulary.words();
  auto p = m.params;
  for (const auto& t : p.List())
    if (t.tensor->size() > 0) f.tensors.push_back({t.name, *t.tensor});  // (a model without number values has none)
  WriteTensorFile(path, f);
}

GroundingModel LoadGroundingModel(const std::filesystem::path& path) { return GroundingModelFromFile(ReadTensorFile(path), path); }

GroundingModel GroundingModelFromFile(const TensorFile& f, const std::filesystem::path& path) {
  if (f.kind != "grounding-model") throw std::runtime_error(path.string() + ": holds a '" + f.kind + "', not a grounding model");
  GroundingModel m;
  try {
    const json meta = ParseJsonStrict(f.metadata);  // a key given twice is an error
    const std::string kind = meta.at("kind").get<std::string>();
    if (kind != "restrictive" && kind != "corrective") throw std::runtime_error("kind '" + kind + "'");
    m.config.kind = kind == "restrictive" ? GroundingKind::kRestrictive : GroundingKind::kCorrective;
    m.config.vocab = CheckedDimension("vocab", meta.at("vocab").get<int>(), 1, kMaxVocabulary);
    m.config.embed = CheckedDimension("embed", meta.at("embed").get<int>(), 1, kMaxModelWidth);
    m.config.hidden = CheckedDimension("hidden", meta.at("hidden").get<int>(), 1, kMaxModelWidth);
    m.config.fc = CheckedDimension("fc", meta.at("fc").get<int>(), 1, kMaxModelWidth);
    m.config.coordinate_scale = meta.at("coordinate_scale").get<double>();
    if (!(m.config.coordinate_scale > 0 && m.config.coordinate_scale < 1e6)) throw std::runtime_error("coordinate_scale out of range");
    m.config.centred_squares = meta.value("centred_squares", false);
    m.config.square_step_cm = meta.value("square_step_cm", 1);
    if (m.config.square_step_cm < 1 || 40 % m.config.square_step_cm != 0) throw std::runtime_error("square_step_cm");
    m.steps = meta.at("steps").get<int64_t>();
    const std::string sampling = meta.value("square_sampling", std::string("balanced"));
    if (sampling != "balanced" && sampling != "symmetric") throw std::runtime_error("square_sampling '" + sampling + "'");
    m.square_sampling = sampling == "balanced" ? SquareSampling::kBalanced : SquareSampling::kSymmetric;
    m.square_word_dropout = meta.value("square_word_dropout", 0.0);
    if (!(m.square_word_dropout >= 0 && m.square_word_dropout < 1)) throw std::runtime_error("square_word_dropout out of range");
    m.config.number_values = meta.value("number_values", false);
    if (m.config.number_values && !m.config.centred_squares) throw std::runtime_error("number_values without squares");
    if (static_cast<int>(f.words.size()) != m.config.vocab) throw std::runtime_error("vocab != the words listed");
    m.SetVocabulary(Vocabulary::FromWords(f.words));
  } catch (const std::exception& e) {
    throw std::runtime_error(path.string() + ": bad metadata: " + e.what());
  }
  m.params.Resize(m.config);
  CopyTensors(f, m.params.List(), path);
  return m;
}

}  // namespace blocks::learn
