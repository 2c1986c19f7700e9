// The set of models a run uses, loaded once from a model directory (learn::ModelDir): the source
// and target networks with their predictors, how they take advice, and the grounding models that
// read advice sentences.
#pragma once

#include <array>
#include <filesystem>
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "blocks/learn/advice_model.h"
#include "blocks/learn/baseline.h"
#include "blocks/learn/grounding.h"
#include "blocks/learn/region_classifier.h"

namespace blocks::agent {

// What planning needs for one coordinate. Non-owning; the pointees outlive it.
struct CoordinateModel {
  const learn::BaselinePredictor* predictor = nullptr;
  const learn::AdviceSetup* setup = nullptr;            // how the network takes advice; null: it takes none
  const learn::GroundingModel* restrictive = nullptr;   // reads restrictive advice (following, placement, images)
  const learn::GroundingModel* corrective = nullptr;    // reads corrective advice ("move it down")
  // The two grounding models' kept readings (null: every sentence is read afresh).
  const learn::GroundedAdviceCache* restrictive_readings = nullptr;
  const learn::GroundedAdviceCache* corrective_readings = nullptr;
  const learn::RegionClassifierModel* regions = nullptr;  // self-generates restrictive advice (M7, M8)
  // A no-person model of this coordinate (auto) that self-generates M7-M9's advice in the region
  // classifier's place: its quadrant mass ranks the quadrants (M7, M8), its prediction centres the
  // square (M9). Null: the paper's sources.
  const learn::BaselinePredictor* advisor = nullptr;
  learn::Quantity about() const { return predictor->model().predicts; }
};

// A list of model folders of one run (`eval --models`): throws std::invalid_argument naming both
// folders when two are one folder (however spelled: "D", "D/", "./D", a symbolic link) or hold the
// same models (byte-identical model files, SHA-256; an ensemble by its members' files): a model
// given twice would count as two seeds of itself. `flag` names the option in the message.
void RefuseRepeatedModelFolders(const std::vector<std::string>& dirs, const std::string& flag);

struct LoadOptions {
  int threads = 1;              // single-instruction prediction threads (learn::LstmEngine); never changes a result
  std::string corrective_file;  // a corrective grounding model; "" = DIR/corrective.blkm when present
  std::string regions_dir;      // region classifiers (regions_*.blkm); "" = DIR's when present
  std::string advisor_dir;      // a pair that takes no advice (auto), advising M7-M9; "" = none
  // Models whose training did not finish (learn::UnfinishedTraining) are refused unless this is
  // set; then ModelSet::unfinished() says what is unfinished, for a warning.
  bool allow_unfinished = false;
};

class ModelSet {
 public:
  // Throws std::runtime_error naming the directory or file: missing files, models that predict
  // the wrong quantity, source and target trained for different advice, an M5 pair whose
  // restrictive.blkm is not the grounding model it was trained with (fingerprint), a
  // corrective file of the wrong kind, an advisor pair that takes advice, or (unless
  // options.allow_unfinished) a pair, region classifiers or advisor whose training did not finish.
  // A folder with ensemble.json (agent/ensemble.h) loads as LoadEnsemble of its member folders.
  static ModelSet Load(const std::filesystem::path& dir, const LoadOptions& options = {});
  // An ensemble of the finished no-advice pairs in `member_dirs` (learn::BaselinePredictor's
  // ensemble: at least 2, one vocabulary), read by `readout`; `dir` is what it is called in output
  // and where a corrective model or region classifiers are looked for; `name` its row label ("":
  // the first member's name and "xK"). Throws as Load, and naming a member that takes advice or
  // differs from the first.
  static ModelSet LoadEnsemble(const std::filesystem::path& dir, const std::vector<std::filesystem::path>& member_dirs,
                               learn::EnsembleReadout readout, const std::string& name, const LoadOptions& options = {});

  const std::filesystem::path& dir() const { return dir_; }
  const std::string& name() const { return name_; }  // the row label (M2, M5, M5-board, ..., auto x5)
  size_t ensemble_size() const { return source_predictor_->ensemble_size(); }  // 0: one pair
  // An ensemble's members' fingerprints (learn::ModelFingerprint of source and target), in order,
  // computed once at loading; empty for one pair.
  const std::vector<std::array<uint32_t, 2>>& member_fingerprints() const { return member_fingerprints_; }
  learn::AdviceProtocol advice() const { return source_->advice; }
  bool TakesAdvice() const { return setup_ != nullptr; }
  // An ensemble's: its first member's (the vocabulary and configuration every member shares).
  const learn::BaselineModel& model(learn::Quantity q) const { return q == learn::Quantity::kSource ? *source_ : *target_; }
  const learn::BaselinePredictor& predictor(learn::Quantity q) const {
    return q == learn::Quantity::kSource ? *source_predictor_ : *target_predictor_;
  }
  const learn::GroundingModel* restrictive() const { return restrictive_.get(); }
  const learn::GroundingModel* corrective() const { return corrective_.get(); }
  const learn::RegionClassifierModel* regions(learn::Quantity q) const { return regions_[static_cast<int>(q)].get(); }
  const learn::BaselinePredictor* advisor(learn::Quantity q) const { return advisor_predictor_[static_cast<int>(q)].get(); }
  CoordinateModel Coordinate(learn::Quantity q) const;
  // What a run's results are of: every model's fingerprint (CRC-32), as "source=...,target=...".
  std::string Fingerprint() const;
  // Loaded with allow_unfinished: why the training of these models (or their classifiers or
  // advisor) is unfinished, one reason per folder joined by "; "; "" when every one finished.
  const std::string& unfinished() const { return unfinished_; }

 private:
  // What any pair may add after its networks: a corrective model, region classifiers, an advisor.
  void LoadAdvisers(const LoadOptions& options);

  std::filesystem::path dir_;
  std::string name_;
  std::string unfinished_;
  std::unique_ptr<learn::BaselineModel> source_, target_;
  // An ensemble's members after the first (source_, target_), per quantity; and its readout.
  std::vector<std::unique_ptr<learn::BaselineModel>> members_[2];
  learn::EnsembleReadout readout_ = learn::EnsembleReadout::kMedian;
  std::vector<std::array<uint32_t, 2>> member_fingerprints_;
  std::unique_ptr<learn::GroundingModel> restrictive_, corrective_;
  std::unique_ptr<learn::GroundedAdviceCache> restrictive_readings_, corrective_readings_;
  std::unique_ptr<learn::AdviceSetup> setup_;
  std::unique_ptr<learn::RegionClassifierModel> regions_[2];
  std::unique_ptr<learn::BaselinePredictor> source_predictor_, target_predictor_;
  std::unique_ptr<learn::BaselineModel> advisor_[2];
  std::unique_ptr<learn::BaselinePredictor> advisor_predictor_[2];
};

// How many of an instruction's words the networks know: a word (letters or digits; punctuation is
// not one) is known when both networks' vocabularies have it. Text with no known word gets the
// same prediction as any other such text (every word is <unk>).
struct InstructionWords {
  int known = 0, words = 0;
  std::vector<std::string> unknown;  // in order, each once
  std::string Describe() const;      // "7 of 8 words known (unknown: zorp)"
};
InstructionWords CountKnownWords(const ModelSet& models, const std::string& instruction);
// The count, or std::invalid_argument naming the instruction when no word is known, unless
// `allow_unknown_words` (for experiments).
InstructionWords CheckInstructionWords(const ModelSet& models, const std::string& instruction, bool allow_unknown_words);

}  // namespace blocks::agent
