// Grounding model files: fingerprint, save and load.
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
  f.metadata = meta.dump(-1, ' ', false, nlohmann::json::error_handler_t::replace);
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
