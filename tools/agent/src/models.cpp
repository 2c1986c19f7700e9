#include "blocks/agent/models.h"

#include <algorithm>
#include <cctype>
#include <stdexcept>

#include "blocks/agent/ensemble.h"
#include "blocks/learn/tokenizer.h"

#include "blocks/learn/data.h"
#include "blocks/learn/model_dir.h"
#include "blocks/learn/model_io.h"
#include "blocks/learn/region_classifier.h"
#include "blocks/learn/train.h"

namespace blocks::agent {

namespace fs = std::filesystem;
using learn::Quantity;

namespace {

// A command must not use models whose training was killed as if it had finished (their files are
// of some epoch before the end): refused, or with allow_unfinished kept for the caller's warning.
void CheckFinished(const fs::path& dir, learn::TrainedPair which, const LoadOptions& options, std::string* unfinished) {
  const std::string reason = learn::UnfinishedTraining(dir, which);
  if (reason.empty()) return;
  if (!options.allow_unfinished)
    throw std::runtime_error(reason + ": finish it by running the same train command again, or pass --allow-unfinished "
                             "(Python: allow_unfinished=True) to use the models as they are");
  *unfinished += (unfinished->empty() ? "" : "; ") + reason;
}

// The SHA-256 of every model file a folder predicts with, in order (an ensemble: its members'); ""
// when one is missing (loading the folder names it).
std::string ModelFilesDigest(const fs::path& dir) {
  std::vector<fs::path> folders{dir};
  if (IsEnsembleDir(dir)) {
    folders.clear();
    for (const EnsembleMember& e : ReadEnsembleSpec(dir).members) folders.push_back(dir / e.dir);
  }
  std::string digest;
  for (const fs::path& f : folders) {
    const learn::ModelDir layout(f);
    for (const fs::path& file : {layout.Model(Quantity::kSource), layout.Model(Quantity::kTarget),
                                 layout.Grounding(learn::GroundingKind::kRestrictive), layout.Grounding(learn::GroundingKind::kCorrective)}) {
      std::error_code ec;
      const fs::path real = fs::canonical(file, ec);  // (a model file may be a link; what it holds counts)
      if (ec) {
        if (file.filename() == "source.blkm" || file.filename() == "target.blkm") return "";
        continue;
      }
      digest += file.filename().string() + "=" + learn::Sha256OfFile(real) + ";";
    }
  }
  return digest;
}

}  // namespace

void RefuseRepeatedModelFolders(const std::vector<std::string>& dirs, const std::string& flag) {
  std::vector<fs::path> real(dirs.size());
  std::vector<std::string> digest(dirs.size());
  for (size_t i = 0; i < dirs.size(); ++i) {
    std::error_code ec;
    real[i] = fs::weakly_canonical(dirs[i], ec);
    if (ec) real[i] = fs::absolute(dirs[i]).lexically_normal();
    if (fs::is_directory(real[i])) digest[i] = ModelFilesDigest(real[i]);
    for (size_t j = 0; j < i; ++j) {
      if (real[i] == real[j])
        throw std::invalid_argument(flag + ": " + dirs[j] + " and " + dirs[i] + " are one model folder (given twice): give each model once");
      if (!digest[i].empty() && digest[i] == digest[j])
        throw std::invalid_argument(flag + ": " + dirs[j] + " and " + dirs[i] + " hold the same models (byte-identical model files): "
                                    "a copy would count as another seed; give each model once");
    }
  }
}

ModelSet ModelSet::Load(const fs::path& dir, const LoadOptions& options) {
  if (!fs::is_directory(dir)) throw std::runtime_error(dir.string() + ": no such model directory");
  if (IsEnsembleDir(dir)) {
    const EnsembleSpec spec = ReadEnsembleSpec(dir);
    std::vector<fs::path> members;
    for (const EnsembleMember& e : spec.members) members.push_back(dir / e.dir);
    // A member folder the spec does not list (one copied in, or left by an edited ensemble.json)
    // would be ignored without a word: the folder is not what it says it is.
    for (const auto& entry : fs::directory_iterator(dir)) {
      std::error_code ec;
      if (!entry.is_directory(ec)) continue;  // files: a lock, region classifiers, a corrective model
      const std::string name = entry.path().filename().string();
      bool listed = false;
      for (const EnsembleMember& e : spec.members) listed = listed || e.dir == name;
      if (!listed)
        throw std::runtime_error(entry.path().string() + ": a folder in the ensemble that " + (dir / kEnsembleFile).string() +
                                 " does not list as a member; move it out, or build the ensemble again with it as a member");
    }
    ModelSet m = LoadEnsemble(dir, members, spec.readout, spec.name, options);
    // A member's files replaced after the folder was written: refused, not silently another ensemble.
    for (size_t k = 0; k < spec.members.size(); ++k)
      for (const auto q : learn::kQuantities) {
        const uint32_t have = m.member_fingerprints_[k][static_cast<int>(q)];
        const uint32_t want = q == Quantity::kSource ? spec.members[k].source_fingerprint : spec.members[k].target_fingerprint;
        if (have != want)
          throw std::runtime_error(learn::ModelDir(members[k]).Model(q).string() + ": fingerprint " + std::to_string(have) +
                                   ", the ensemble recorded " + std::to_string(want) + " (" + (dir / kEnsembleFile).string() +
                                   "): the member was replaced; rebuild the ensemble");
      }
    return m;
  }
  const learn::ModelDir layout(dir);
  ModelSet m;
  m.dir_ = dir;
  m.source_ = std::make_unique<learn::BaselineModel>(learn::LoadBaselineModel(layout.Model(Quantity::kSource)));
  m.target_ = std::make_unique<learn::BaselineModel>(learn::LoadBaselineModel(layout.Model(Quantity::kTarget)));
  if (m.source_->predicts != Quantity::kSource || m.target_->predicts != Quantity::kTarget)
    throw std::runtime_error(dir.string() + ": source.blkm/target.blkm predict the wrong quantity");
  const learn::AdviceProtocol kind = m.source_->advice;
  if (m.target_->advice != kind)
    throw std::runtime_error(dir.string() + ": source and target models use different advice protocols");
  CheckFinished(dir, learn::TrainedPair::kModels, options, &m.unfinished_);
  // The frozen grounding model an M5 (restrictive) or M6 (corrective) pair was trained with.
  auto frozen = [&](learn::GroundingKind k) {
    const fs::path g = layout.Grounding(k);
    auto model = std::make_unique<learn::GroundingModel>(learn::LoadGroundingModel(g));
    if (model->config.kind != k) throw std::runtime_error(g.string() + ": not a " + learn::GroundingKindName(k) + " grounding model");
    const uint32_t fp = learn::GroundingFingerprint(*model);
    for (const auto* e2e : {m.source_.get(), m.target_.get()})
      if (e2e->grounding_fingerprint != fp || e2e->config.advice_dim != model->config.fc)
        throw std::runtime_error(g.string() + ": grounding model does not match the end-to-end " +
                                 learn::QuantityName(e2e->predicts) + " model (fingerprint " + std::to_string(fp) +
                                 ", trained with " + std::to_string(e2e->grounding_fingerprint) + ")");
    return model;
  };
  if (kind == learn::AdviceProtocol::kM5) m.restrictive_ = frozen(learn::GroundingKind::kRestrictive);
  if (kind == learn::AdviceProtocol::kM6) {
    if (!options.corrective_file.empty())
      throw std::invalid_argument(dir.string() + ": M6 models read corrective advice with the grounding model they were "
                                  "trained with (DIR/corrective.blkm); --corrective cannot replace it");
    m.corrective_ = frozen(learn::GroundingKind::kCorrective);
  }
  if (kind != learn::AdviceProtocol::kNone)
    m.setup_ = std::make_unique<learn::AdviceSetup>(kind, kind == learn::AdviceProtocol::kM6 ? m.corrective_.get()
                                                                                             : m.restrictive_.get());
  m.name_ = m.source_->name;
  m.source_predictor_ = std::make_unique<learn::BaselinePredictor>(*m.source_, options.threads);
  m.target_predictor_ = std::make_unique<learn::BaselinePredictor>(*m.target_, options.threads, m.source_predictor_.get());
  m.LoadAdvisers(options);
  return m;
}

ModelSet ModelSet::LoadEnsemble(const fs::path& dir, const std::vector<fs::path>& member_dirs, learn::EnsembleReadout readout,
                                const std::string& name, const LoadOptions& options) {
  if (member_dirs.size() < 2)
    throw std::runtime_error(dir.string() + ": an ensemble needs at least 2 member folders, " + std::to_string(member_dirs.size()) +
                             " given");
  ModelSet m;
  m.dir_ = dir;
  m.readout_ = readout;
  std::vector<const learn::BaselineModel*> pointers[2];
  for (size_t k = 0; k < member_dirs.size(); ++k) {
    const fs::path& md = member_dirs[k];
    if (!fs::is_directory(md)) throw std::runtime_error(md.string() + ": no such model directory (ensemble member " +
                                                        std::to_string(k + 1) + " of " + dir.string() + ")");
    if (IsEnsembleDir(md)) throw std::runtime_error(md.string() + ": an ensemble folder cannot be a member of an ensemble");
    CheckFinished(md, learn::TrainedPair::kModels, options, &m.unfinished_);
    std::array<uint32_t, 2> fingerprints{};
    for (const auto q : learn::kQuantities) {
      const fs::path file = learn::ModelDir(md).Model(q);
      auto model = std::make_unique<learn::BaselineModel>(learn::LoadBaselineModel(file));
      if (model->predicts != q) throw std::runtime_error(file.string() + ": predicts the " + learn::QuantityName(model->predicts));
      if (model->advice != learn::AdviceProtocol::kNone)
        throw std::runtime_error(file.string() + ": an ensemble's members take no advice; this model was trained for " +
                                 learn::AdviceProtocolName(model->advice));
      pointers[static_cast<int>(q)].push_back(model.get());
      fingerprints[static_cast<int>(q)] = learn::ModelFingerprint(*model);
      auto& first = q == Quantity::kSource ? m.source_ : m.target_;
      if (!first)
        first = std::move(model);
      else
        m.members_[static_cast<int>(q)].push_back(std::move(model));
    }
    // The same models twice would count one member double.
    for (size_t j = 0; j < k; ++j)
      if (m.member_fingerprints_[j] == fingerprints)
        throw std::runtime_error(md.string() + ": the same models as ensemble member " + std::to_string(j + 1) + " (" +
                                 member_dirs[j].string() + ")");
    m.member_fingerprints_.push_back(fingerprints);
  }
  m.name_ = !name.empty() ? name : m.source_->name + " x" + std::to_string(member_dirs.size());
  try {
    m.source_predictor_ = std::make_unique<learn::BaselinePredictor>(pointers[0], readout, options.threads);
    m.target_predictor_ = std::make_unique<learn::BaselinePredictor>(pointers[1], readout, options.threads);
  } catch (const std::invalid_argument& e) {
    throw std::runtime_error(dir.string() + ": " + e.what());
  }
  m.LoadAdvisers(options);
  return m;
}

void ModelSet::LoadAdvisers(const LoadOptions& options) {
  ModelSet& m = *this;
  const fs::path& dir = dir_;
  const learn::ModelDir layout(dir);
  // A corrective grounding model acts on a predicted coordinate, so any model pair can take it.
  const fs::path c = options.corrective_file.empty() ? layout.Grounding(learn::GroundingKind::kCorrective)
                                                     : fs::path(options.corrective_file);
  if (m.corrective_ == nullptr && (!options.corrective_file.empty() || fs::exists(c))) {
    m.corrective_ = std::make_unique<learn::GroundingModel>(learn::LoadGroundingModel(c));
    if (m.corrective_->config.kind != learn::GroundingKind::kCorrective)
      throw std::invalid_argument(c.string() + ": not a corrective grounding model (" +
                                  learn::GroundingKindName(m.corrective_->config.kind) + ")");
  }
  const learn::ModelDir regions(options.regions_dir.empty() ? dir : fs::path(options.regions_dir));
  // Classifiers in the folder are used, finished or (with allow_unfinished) not: a killed
  // classifier training must not make M7 fall back to another advisor without a word.
  const bool has_regions = fs::exists(regions.RegionClassifier(Quantity::kSource)) ||
                           fs::exists(regions.RegionClassifier(Quantity::kTarget));
  if (!options.regions_dir.empty() || has_regions) {
    // (A --regions folder without classifiers: the loader names the missing file.)
    if (has_regions) CheckFinished(regions.path(), learn::TrainedPair::kRegionClassifiers, options, &m.unfinished_);
    for (const auto q : learn::kQuantities) {
      auto r = std::make_unique<learn::RegionClassifierModel>(learn::LoadRegionClassifier(regions.RegionClassifier(q)));
      if (r->predicts != q)
        throw std::runtime_error(regions.RegionClassifier(q).string() + ": a classifier of the " + learn::QuantityName(r->predicts));
      m.regions_[static_cast<int>(q)] = std::move(r);
    }
  }
  if (m.restrictive_) m.restrictive_readings_ = std::make_unique<learn::GroundedAdviceCache>(*m.restrictive_);
  if (m.corrective_) m.corrective_readings_ = std::make_unique<learn::GroundedAdviceCache>(*m.corrective_);
  if (!options.advisor_dir.empty()) {
    if (!fs::is_directory(options.advisor_dir)) throw std::runtime_error(options.advisor_dir + ": no such advisor model directory");
    if (IsEnsembleDir(options.advisor_dir))
      throw std::runtime_error(options.advisor_dir + ": an ensemble folder cannot advise (an advisor is one pair that takes no advice)");
    const learn::ModelDir advisor(options.advisor_dir);
    CheckFinished(options.advisor_dir, learn::TrainedPair::kModels, options, &m.unfinished_);
    for (const auto q : learn::kQuantities) {
      auto a = std::make_unique<learn::BaselineModel>(learn::LoadBaselineModel(advisor.Model(q)));
      if (a->predicts != q)
        throw std::runtime_error(advisor.Model(q).string() + ": the advisor's model of the " + learn::QuantityName(q) +
                                 " predicts the " + learn::QuantityName(a->predicts));
      // An advisor speaks before any advice exists, so it must predict without any.
      if (a->advice != learn::AdviceProtocol::kNone)
        throw std::runtime_error(advisor.Model(q).string() + ": an advisor takes no advice, this model was trained for " +
                                 learn::AdviceProtocolName(a->advice));
      m.advisor_[static_cast<int>(q)] = std::move(a);
    }
    m.advisor_predictor_[0] = std::make_unique<learn::BaselinePredictor>(*m.advisor_[0], options.threads);
    m.advisor_predictor_[1] =
        std::make_unique<learn::BaselinePredictor>(*m.advisor_[1], options.threads, m.advisor_predictor_[0].get());
  }
}

std::string ModelSet::Fingerprint() const {
  std::string s;
  for (const auto q : learn::kQuantities) {
    const int i = static_cast<int>(q);
    s += std::string(s.empty() ? "" : ",") + learn::QuantityName(q) + "=";
    if (member_fingerprints_.empty()) s += std::to_string(learn::ModelFingerprint(model(q)));
    for (size_t k = 0; k < member_fingerprints_.size(); ++k) s += (k ? "+" : "") + std::to_string(member_fingerprints_[k][i]);
  }
  if (ensemble_size() > 0) s += std::string(",ensemble=") + learn::EnsembleReadoutName(readout_);
  if (restrictive_) s += ",restrictive=" + std::to_string(learn::GroundingFingerprint(*restrictive_));
  if (corrective_) s += ",corrective=" + std::to_string(learn::GroundingFingerprint(*corrective_));
  for (const auto q : learn::kQuantities)
    if (regions_[static_cast<int>(q)]) {
      auto p = regions_[static_cast<int>(q)]->params;
      s += ",regions_" + std::string(learn::QuantityName(q)) + "=" + std::to_string(learn::TensorsFingerprint(p.List()));
    }
  for (const auto q : learn::kQuantities)
    if (advisor_[static_cast<int>(q)])
      s += ",advisor_" + std::string(learn::QuantityName(q)) + "=" + std::to_string(learn::ModelFingerprint(*advisor_[static_cast<int>(q)]));
  return s;
}

CoordinateModel ModelSet::Coordinate(Quantity q) const {
  CoordinateModel c;
  c.predictor = &predictor(q);
  c.setup = setup_.get();
  c.restrictive = restrictive_.get();
  c.corrective = corrective_.get();
  c.restrictive_readings = restrictive_readings_.get();
  c.corrective_readings = corrective_readings_.get();
  c.regions = regions_[static_cast<int>(q)].get();
  c.advisor = advisor(q);
  return c;
}

std::string InstructionWords::Describe() const {
  std::string s = std::to_string(known) + " of " + std::to_string(words) + " word" + (words == 1 ? "" : "s") + " known";
  if (!unknown.empty()) {
    s += " (unknown: ";
    for (size_t i = 0; i < unknown.size() && i < 8; ++i) s += (i ? ", " : "") + unknown[i];
    if (unknown.size() > 8) s += ", ... " + std::to_string(unknown.size() - 8) + " more";
    s += ")";
  }
  return s;
}

InstructionWords CountKnownWords(const ModelSet& models, const std::string& instruction) {
  InstructionWords w;
  for (const auto& t : learn::Tokenize(instruction)) {
    const auto c = static_cast<unsigned char>(t[0]);
    if (!std::isalnum(c) && c < 0x80) continue;  // punctuation
    ++w.words;
    const bool known = models.model(learn::Quantity::kSource).vocabulary.Id(t) != learn::Vocabulary::kUnknown &&
                       models.model(learn::Quantity::kTarget).vocabulary.Id(t) != learn::Vocabulary::kUnknown;
    if (known)
      ++w.known;
    else if (std::find(w.unknown.begin(), w.unknown.end(), t) == w.unknown.end())
      w.unknown.push_back(t);
  }
  return w;
}

InstructionWords CheckInstructionWords(const ModelSet& models, const std::string& instruction, bool allow_unknown_words) {
  // An overlong instruction is refused as such first (what the person must change is its length).
  if (instruction.size() > learn::kMaxInstructionChars)
    throw std::invalid_argument("the instruction has " + std::to_string(instruction.size()) + " characters (at most " +
                                std::to_string(learn::kMaxInstructionChars) + ")");
  InstructionWords w = CountKnownWords(models, instruction);
  if (w.known == 0 && !allow_unknown_words) {
    std::string shown = instruction.size() > 80 ? instruction.substr(0, 80) + "..." : instruction;
    throw std::invalid_argument("the instruction \"" + shown + "\" has no word these models know (" + w.Describe() +
                                "): every such text gets the same guess; rephrase it, or allow it with "
                                "--allow-unknown-words (Python: allow_unknown_words=True)");
  }
  return w;
}

}  // namespace blocks::agent
