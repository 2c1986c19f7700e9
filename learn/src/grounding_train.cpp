// Training a grounding model: sentences and points drawn from the advice language, the run with
// its checkpoints, and evaluation on fresh points.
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
  const std::string identity = GroundingRunIdentity(kind, tc, m.config).dump(-1, ' ', false, nlohmann::json::error_handler_t::replace);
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
      at.history = h.dump(-1, ' ', false, nlohmann::json::error_handler_t::replace);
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

}  // namespace blocks::learn
