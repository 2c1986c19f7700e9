#include "blocks/learn/json_strict.h"
#include "blocks/learn/model_io.h"

#include "config_json.h"

#include "blocks/learn/optim.h"

#include <unistd.h>
#include <zlib.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <fstream>
#include <limits>
#include <nlohmann/json.hpp>
#include <random>
#include <sstream>
#include <stdexcept>

namespace blocks::learn {

namespace fs = std::filesystem;
using nlohmann::json;

namespace {

class Writer {
 public:
  void U32(uint32_t v) {
    for (int i = 0; i < 4; ++i) out_.push_back(static_cast<char>((v >> (8 * i)) & 0xFF));
  }
  void Str(const std::string& s) {
    U32(static_cast<uint32_t>(s.size()));
    out_ += s;
  }
  void Raw(const void* p, size_t n) { out_.append(static_cast<const char*>(p), n); }
  std::string& bytes() { return out_; }

 private:
  std::string out_;
};

class Reader {
 public:
  Reader(const std::string& bytes, size_t limit, const fs::path& file)
      : bytes_(bytes), limit_(limit), file_(file) {}
  void Need(size_t n, const char* what) const {
    if (pos_ + n > limit_)
      throw std::runtime_error(file_.string() + ": truncated while reading " + what + " (offset " +
                               std::to_string(pos_) + ")");
  }
  uint32_t U32(const char* what) {
    Need(4, what);
    uint32_t v = 0;
    for (int i = 0; i < 4; ++i) v |= static_cast<uint32_t>(static_cast<unsigned char>(bytes_[pos_ + i])) << (8 * i);
    pos_ += 4;
    return v;
  }
  std::string Str(const char* what) {
    const uint32_t n = U32(what);
    Need(n, what);
    std::string s = bytes_.substr(pos_, n);
    pos_ += n;
    return s;
  }
  void Raw(void* p, size_t n, const char* what) {
    Need(n, what);
    if (n == 0) return;  // an empty tensor's data() may be null, and memcpy must not see it
    std::memcpy(p, bytes_.data() + pos_, n);
    pos_ += n;
  }
  size_t pos() const { return pos_; }

 private:
  const std::string& bytes_;
  size_t limit_;
  const fs::path& file_;
  size_t pos_ = 0;
};

uint32_t Crc32(const char* data, size_t n) {
  uLong crc = crc32(0L, Z_NULL, 0);
  // zlib takes uInt lengths; feed large buffers in pieces.
  while (n > 0) {
    const uInt piece = static_cast<uInt>(std::min<size_t>(n, 1u << 30));
    crc = crc32(crc, reinterpret_cast<const Bytef*>(data), piece);
    data += piece;
    n -= piece;
  }
  return static_cast<uint32_t>(crc);
}

}  // namespace

const MatF& TensorFile::Get(const std::string& name, const fs::path& file) const {
  for (const auto& t : tensors)
    if (t.name == name) return t.value;
  throw std::runtime_error(file.string() + ": tensor '" + name + "' missing");
}

void WriteFileAtomic(const fs::path& path, const std::string& bytes) {
  const fs::path dir = path.parent_path().empty() ? fs::path(".") : path.parent_path();
  std::error_code ec;
  if (!fs::is_directory(dir, ec))
    throw std::runtime_error(path.string() + ": directory " + dir.string() + " does not exist");
  const fs::path tmp = path.string() + ".tmp." + std::to_string(::getpid());
  {
    std::ofstream out(tmp, std::ios::binary | std::ios::trunc);
    if (!out) throw std::runtime_error(path.string() + ": cannot write (" + std::strerror(errno) + ")");
    out.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
    out.flush();
    if (!out) {
      out.close();
      fs::remove(tmp, ec);
      throw std::runtime_error(path.string() + ": write failed (disk full?)");
    }
  }
  fs::rename(tmp, path, ec);
  if (ec) {
    fs::remove(tmp, ec);
    throw std::runtime_error(path.string() + ": cannot rename temporary file into place");
  }
}

void WriteTensorFile(const fs::path& path, const TensorFile& file) {
  Writer w;
  w.Raw(kTensorFileMagic, sizeof kTensorFileMagic);
  w.U32(kTensorFileVersion);
  w.Str(file.kind);
  w.Str(file.metadata);
  w.U32(static_cast<uint32_t>(file.words.size()));
  for (const auto& word : file.words) w.Str(word);
  w.U32(static_cast<uint32_t>(file.tensors.size()));
  for (const auto& t : file.tensors) {
    w.Str(t.name);
    w.U32(static_cast<uint32_t>(t.value.rows()));
    w.U32(static_cast<uint32_t>(t.value.cols()));
    w.Raw(t.value.data(), sizeof(float) * static_cast<size_t>(t.value.size()));
  }
  w.U32(Crc32(w.bytes().data(), w.bytes().size()));
  WriteFileAtomic(path, w.bytes());
}

int CheckedDimension(const char* name, int value, int lo, int hi) {
  if (value < lo || value > hi)
    throw std::runtime_error(std::string(name) + " = " + std::to_string(value) + " outside [" + std::to_string(lo) + ", " +
                             std::to_string(hi) + "]");
  return value;
}

TensorFile ReadTensorFile(const fs::path& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw std::runtime_error(path.string() + ": cannot open (" + std::strerror(errno) + ")");
  std::ostringstream ss;
  ss << in.rdbuf();
  return ParseTensorFile(ss.str(), path);
}

TensorFile ParseTensorFile(const std::string& bytes, const fs::path& path) {
  if (bytes.size() < sizeof kTensorFileMagic + 8)
    throw std::runtime_error(path.string() + ": truncated (" + std::to_string(bytes.size()) + " bytes)");
  if (std::memcmp(bytes.data(), kTensorFileMagic, sizeof kTensorFileMagic) != 0)
    throw std::runtime_error(path.string() + ": not a blocks tensor file (bad magic number)");
  const size_t body = bytes.size() - 4;
  Reader r(bytes, body, path);
  char magic[8];
  r.Raw(magic, sizeof magic, "magic");
  const uint32_t version = r.U32("version");
  if (version != kTensorFileVersion)
    throw std::runtime_error(path.string() + ": format version " + std::to_string(version) +
                             " (this program reads version " + std::to_string(kTensorFileVersion) + ")");
  {
    uint32_t stored = 0;
    for (int i = 0; i < 4; ++i)
      stored |= static_cast<uint32_t>(static_cast<unsigned char>(bytes[body + i])) << (8 * i);
    if (stored != Crc32(bytes.data(), body))
      throw std::runtime_error(path.string() + ": checksum mismatch (file corrupted or truncated)");
  }
  TensorFile f;
  f.kind = r.Str("kind");
  f.metadata = r.Str("metadata");
  const uint32_t nwords = r.U32("vocabulary size");
  for (uint32_t i = 0; i < nwords; ++i) f.words.push_back(r.Str("vocabulary"));
  const uint32_t ntensors = r.U32("tensor count");
  for (uint32_t i = 0; i < ntensors; ++i) {
    NamedTensor t;
    t.name = r.Str("tensor name");
    const uint32_t rows = r.U32("tensor rows");
    const uint32_t cols = r.U32("tensor cols");
    const size_t n = static_cast<size_t>(rows) * cols;
    r.Need(n * sizeof(float), "tensor data");
    t.value.resize(rows, cols);
    r.Raw(t.value.data(), n * sizeof(float), "tensor data");
    f.tensors.push_back(std::move(t));
  }
  if (r.pos() != body) throw std::runtime_error(path.string() + ": trailing bytes after the tensors");
  return f;
}

void AddNewerConfigFields(const BaselineConfig& c, json* j) {
  if (c.objective != HeadObjective::kRegression) {
    (*j)["objective"] = HeadObjectiveName(c.objective);
    (*j)["mixture_sigma"] = c.mixture_sigma;
    (*j)["offset"] = c.offset;
    (*j)["readout"] = MixtureReadoutName(c.readout);
    (*j)["liftable_only"] = c.liftable_only;
    if (c.readout_loss > 0) (*j)["readout_loss"] = c.readout_loss;
  }
  if (c.features != BlockFeatureSet::kBasic) (*j)["features"] = BlockFeatureSetName(c.features);
  if (c.attention) (*j)["attention"] = true;
  if (c.direction_attention) (*j)["direction_attention"] = true;
  if (c.mirror_average) (*j)["mirror_average"] = true;
  if (c.source_feature) (*j)["source_feature"] = true;
  if (c.landmarks) (*j)["landmarks"] = true;
  if (c.source_aux > 0) (*j)["source_aux"] = c.source_aux;
  if (c.relation > 0) (*j)["relation"] = c.relation;
}

namespace {

json ConfigJson(const BaselineConfig& c) {
  json j = {{"vocab", c.vocab},     {"embed", c.embed},           {"hidden", c.hidden},
          {"slots", c.slots},     {"directions", c.directions}, {"dropout", c.dropout},
          {"embed_init", c.embed_init}, {"board_features", c.board_features}, {"advice_dim", c.advice_dim},
          {"absent_slots", AbsentSlotsName(c.absent_slots)}, {"loss_scale", c.loss_scale}};
  AddNewerConfigFields(c, &j);
  return j;
}

BaselineConfig ConfigFromJson(const json& j) {
  BaselineConfig c;
  c.vocab = CheckedDimension("vocab", j.at("vocab").get<int>(), 1, kMaxVocabulary);
  c.embed = CheckedDimension("embed", j.at("embed").get<int>(), 1, kMaxModelWidth);
  c.hidden = CheckedDimension("hidden", j.at("hidden").get<int>(), 1, kMaxModelWidth);
  c.slots = CheckedDimension("slots", j.at("slots").get<int>(), 1, kMaxBlocks);
  c.directions = CheckedDimension("directions", j.at("directions").get<int>(), 1, 64);
  c.dropout = j.at("dropout").get<double>();
  c.embed_init = j.at("embed_init").get<double>();
  c.board_features = CheckedDimension("board_features", j.value("board_features", 0), 0, kMaxModelWidth);
  c.advice_dim = CheckedDimension("advice_dim", j.value("advice_dim", 0), 0, kMaxModelWidth);
  // Files written before these fields: the masked softmax and the plain squared error.
  c.absent_slots = ParseAbsentSlots(j.value("absent_slots", std::string("masked")));
  c.loss_scale = j.value("loss_scale", 1.0);
  if (!(c.loss_scale > 0 && c.loss_scale <= 100)) throw std::runtime_error("loss_scale out of range");
  c.objective = ParseHeadObjective(j.value("objective", std::string("regression")));
  c.mixture_sigma = j.value("mixture_sigma", 1.0);
  if (!(c.mixture_sigma > 0 && c.mixture_sigma <= 100)) throw std::runtime_error("mixture_sigma out of range");
  c.offset = j.value("offset", true);
  c.readout = ParseMixtureReadout(j.value("readout", std::string("mode")));
  c.liftable_only = j.value("liftable_only", false);
  c.readout_loss = j.value("readout_loss", 0.0);
  if (!(c.readout_loss >= 0 && c.readout_loss <= 100)) throw std::runtime_error("readout_loss out of range");
  c.features = ParseBlockFeatureSet(j.value("features", std::string("basic")));
  c.attention = j.value("attention", false);
  c.direction_attention = j.value("direction_attention", false);
  if (c.direction_attention && c.advice_dim > 0) throw std::runtime_error("direction attention with an advice input");
  c.mirror_average = j.value("mirror_average", false);
  c.source_feature = j.value("source_feature", false);
  c.landmarks = j.value("landmarks", false);
  c.source_aux = j.value("source_aux", 0.0);
  if (!(c.source_aux >= 0 && c.source_aux <= 100)) throw std::runtime_error("source_aux out of range");
  c.relation = CheckedDimension("relation", j.value("relation", 0), 0, kMaxModelWidth);
  if (c.relation > 0 && c.board_features < 1) throw std::runtime_error("relation units without board features");
  if (c.landmarks && (c.board_features < 1 || c.objective != HeadObjective::kReferenceMixture))
    throw std::runtime_error("landmarks without a board-aware reference mixture");
  if (c.source_feature && c.board_features < 1) throw std::runtime_error("a source feature without board features");
  if (c.mirror_average && c.advice_dim > 0) throw std::runtime_error("a mirror-averaged readout with an advice input");
  if (c.objective == HeadObjective::kReferenceMixture && c.absent_slots != AbsentSlots::kMasked)
    throw std::runtime_error("a reference mixture over padded slots");
  if (!(c.dropout >= 0 && c.dropout < 1) || !std::isfinite(c.embed_init)) throw std::runtime_error("dropout or embed_init out of range");
  return c;
}

}  // namespace

namespace {

// An expected tensor that is empty and that the file does not hold: a part this configuration
// does not use, in a file written before the part existed.
bool AbsentAndEmpty(const TensorFile& f, const std::string& name, const MatF& expected) {
  return expected.size() == 0 &&
         std::none_of(f.tensors.begin(), f.tensors.end(), [&](const NamedTensor& n) { return n.name == name; });
}

}  // namespace

void CopyTensors(const TensorFile& f, const TensorList<float>& params, const fs::path& path) {
  for (const auto& t : params) {
    if (AbsentAndEmpty(f, t.name, *t.tensor)) continue;
    const MatF& stored = f.Get(t.name, path);
    if (stored.rows() != t.tensor->rows() || stored.cols() != t.tensor->cols())
      throw std::runtime_error(path.string() + ": tensor '" + t.name + "' is " + std::to_string(stored.rows()) + "x" +
                               std::to_string(stored.cols()) + ", configuration implies " +
                               std::to_string(t.tensor->rows()) + "x" + std::to_string(t.tensor->cols()));
    *t.tensor = stored;
  }
}

void AppendWithAdam(const TensorList<float>& params, const AdamState& adam, TensorFile* f) {
  BLOCKS_CHECK(adam.m.size() == params.size() && adam.v.size() == params.size(), "Adam state of other parameters");
  for (size_t i = 0; i < params.size(); ++i) {
    f->tensors.push_back({params[i].name, *params[i].tensor});
    f->tensors.push_back({"adam.m." + params[i].name, adam.m[i]});
    f->tensors.push_back({"adam.v." + params[i].name, adam.v[i]});
  }
}

void ReadWithAdam(const TensorFile& f, const fs::path& path, const TensorList<float>& params, AdamState* adam) {
  BLOCKS_CHECK(adam->m.size() == params.size() && adam->v.size() == params.size(), "Adam state of other parameters");
  CopyTensors(f, params, path);
  for (size_t i = 0; i < params.size(); ++i) {
    for (auto [prefix, moment] : {std::pair{"adam.m.", &adam->m[i]}, std::pair{"adam.v.", &adam->v[i]}}) {
      if (AbsentAndEmpty(f, prefix + params[i].name, *params[i].tensor)) continue;  // its moments are empty too
      const MatF& stored = f.Get(prefix + params[i].name, path);
      if (stored.rows() != params[i].tensor->rows() || stored.cols() != params[i].tensor->cols())
        throw std::runtime_error(path.string() + ": tensor '" + prefix + params[i].name + "' has the wrong shape");
      *moment = stored;
    }
  }
}

void WriteCheckpoint(const fs::path& path, const std::string& kind, const std::string& identity,
                     const CheckpointProgress& progress, const std::vector<std::string>& words,
                     const TensorList<float>& params, const AdamState& adam, const TensorList<float>& extra) {
  TensorFile f;
  f.kind = kind;
  json meta = {{"identity", json::parse(identity)},
               {"history", json::parse(progress.history)},
               {"best_epoch", progress.best_epoch},
               {"best_dev", progress.best_dev},  // +inf is written as null
               {"adam_step", adam.step}};
  if (progress.epochs > 0) meta["epochs"] = progress.epochs;
  f.metadata = meta.dump(-1, ' ', false, nlohmann::json::error_handler_t::replace);
  f.words = words;
  AppendWithAdam(params, adam, &f);
  for (const auto& t : extra) f.tensors.push_back({t.name, *t.tensor});
  WriteTensorFile(path, f);
}

bool ReadCheckpoint(const fs::path& path, const std::string& kind, const std::string& identity,
                    const std::vector<std::string>& words, const TensorList<float>& params, AdamState* adam,
                    CheckpointProgress* progress, const TensorList<float>& extra) {
  if (!fs::exists(path)) return false;
  const TensorFile f = ReadTensorFile(path);
  if (f.kind != kind) throw std::runtime_error(path.string() + ": not a " + kind + " (a " + f.kind + ")");
  try {
    const json meta = ParseJsonStrict(f.metadata);  // a key given twice is an error
    if (meta.at("identity") != json::parse(identity) || f.words != words)
      throw std::runtime_error(path.string() + ": checkpoint of a different configuration (" + meta.at("identity").dump(-1, ' ', false, nlohmann::json::error_handler_t::replace) +
                               " vs " + identity + "); use a fresh --out directory");
    ReadWithAdam(f, path, params, adam);
    CopyTensors(f, extra, path);
    adam->step = meta.at("adam_step").get<int64_t>();
    progress->best_epoch = meta.at("best_epoch").get<int>();
    progress->best_dev =
        meta.at("best_dev").is_null() ? std::numeric_limits<double>::infinity() : meta.at("best_dev").get<double>();
    progress->history = meta.at("history").dump(-1, ' ', false, nlohmann::json::error_handler_t::replace);
    progress->epochs = meta.value("epochs", 0);
  } catch (const json::exception& e) {
    throw std::runtime_error(path.string() + ": malformed checkpoint metadata: " + e.what());
  } catch (const JsonError& e) {
    throw std::runtime_error(path.string() + ": malformed checkpoint metadata: " + e.what());
  }
  return true;
}

uint32_t TensorsFingerprint(const TensorList<float>& tensors, uint32_t seed) {
  uLong crc = seed;
  for (const auto& t : tensors) {
    // An empty tensor's data() is null, and zlib's crc32 answers a null buffer with its initial
    // value 0, dropping everything before it.
    if (t.tensor->size() == 0) continue;
    crc = crc32(crc, reinterpret_cast<const Bytef*>(t.tensor->data()), static_cast<uInt>(t.tensor->size() * sizeof(float)));
  }
  return static_cast<uint32_t>(crc);
}

uint32_t ModelFingerprint(const BaselineModel& model) {
  uLong crc = crc32(0L, Z_NULL, 0);
  const std::string config = ConfigJson(model.config).dump(-1, ' ', false, nlohmann::json::error_handler_t::replace);
  crc = crc32(crc, reinterpret_cast<const Bytef*>(config.data()), static_cast<uInt>(config.size()));
  auto p = model.params;
  return TensorsFingerprint(p.List(), static_cast<uint32_t>(crc));
}

const char* ModelKind(const BaselineConfig& config) {
  return config.objective == HeadObjective::kReferenceMixture ? kAutoModelKind : kBaselineModelKind;
}

void SaveBaselineModel(const fs::path& path, const BaselineModel& model) {
  TensorFile f;
  f.kind = ModelKind(model.config);
  f.metadata = json{{"name", model.name},
                    {"predicts", QuantityName(model.predicts)},
                    {"config", ConfigJson(model.config)},
                    {"epoch", model.epoch},
                    {"dev_mean", model.dev_mean},
                    {"advice", AdviceProtocolName(model.advice)},
                    {"grounding_fingerprint", model.grounding_fingerprint}}
                   .dump(-1, ' ', false, nlohmann::json::error_handler_t::replace);
  f.words = model.vocabulary.words();
  auto params = model.params;  // List() needs non-const access
  for (const auto& t : params.List()) f.tensors.push_back({t.name, *t.tensor});
  WriteTensorFile(path, f);
}

BaselineModel LoadBaselineModel(const fs::path& path) { return BaselineModelFromFile(ReadTensorFile(path), path); }

BaselineModel BaselineModelFromFile(const TensorFile& f, const fs::path& path) {
  if (f.kind != kBaselineModelKind && f.kind != kAutoModelKind)
    throw std::runtime_error(path.string() + ": holds a '" + f.kind + "', not a baseline or auto model");
  BaselineModel m;
  try {
    const json meta = ParseJsonStrict(f.metadata);  // a key given twice is an error
    m.name = meta.at("name").get<std::string>();
    m.predicts = ParseQuantity(meta.at("predicts").get<std::string>());
    m.config = ConfigFromJson(meta.at("config"));
    if (f.kind != ModelKind(m.config))
      throw std::runtime_error("a '" + f.kind + "' with the configuration of a '" + ModelKind(m.config) + "'");
    m.epoch = meta.at("epoch").get<int>();
    m.dev_mean = meta.at("dev_mean").get<double>();
    m.advice = ParseAdviceProtocol(meta.value("advice", "none"));
    m.grounding_fingerprint = meta.value("grounding_fingerprint", 0u);
  } catch (const std::exception& e) {  // JSON errors, an unknown quantity or advice protocol
    throw std::runtime_error(path.string() + ": bad metadata: " + e.what());
  }
  try {
    m.vocabulary = Vocabulary::FromWords(f.words);
  } catch (const std::exception& e) {
    throw std::runtime_error(path.string() + ": " + e.what());
  }
  if (m.vocabulary.size() != m.config.vocab)
    throw std::runtime_error(path.string() + ": vocabulary has " + std::to_string(m.vocabulary.size()) +
                             " words but the configuration says " + std::to_string(m.config.vocab));
  m.params.Resize(m.config);
  CopyTensors(f, m.params.List(), path);
  return m;
}

}  // namespace blocks::learn
