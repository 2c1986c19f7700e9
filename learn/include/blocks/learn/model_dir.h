// The layout of a model directory, in one place: what `blocks train` writes and every command
// reads.
//   source.blkm, target.blkm     the dev-chosen end-to-end models (BaselineModel)
//   source.ckpt, target.ckpt     training checkpoints (resume)
//   train_log.json               per-epoch history and the chosen epochs
//   restrictive.blkm             M5: the frozen restrictive grounding model the models were trained with
//   corrective.blkm              a corrective grounding model (optional)
//   regions_source.blkm, regions_target.blkm   region classifiers (self-generated advice)
//   regions_source.ckpt, regions_target.ckpt, regions_log.json   their training
#pragma once

#include <filesystem>

#include "blocks/learn/data.h"
#include "blocks/learn/grounding.h"

namespace blocks::learn {

class ModelDir {
 public:
  explicit ModelDir(std::filesystem::path dir) : dir_(std::move(dir)) {}
  const std::filesystem::path& path() const { return dir_; }
  std::filesystem::path Model(Quantity q) const { return dir_ / (std::string(QuantityName(q)) + ".blkm"); }
  std::filesystem::path Checkpoint(Quantity q) const { return dir_ / (std::string(QuantityName(q)) + ".ckpt"); }
  std::filesystem::path TrainLog() const { return dir_ / "train_log.json"; }
  std::filesystem::path Grounding(GroundingKind k) const { return dir_ / (std::string(GroundingKindName(k)) + ".blkm"); }
  std::filesystem::path RegionClassifier(Quantity q) const { return dir_ / ("regions_" + std::string(QuantityName(q)) + ".blkm"); }
  std::filesystem::path RegionCheckpoint(Quantity q) const { return dir_ / ("regions_" + std::string(QuantityName(q)) + ".ckpt"); }
  std::filesystem::path RegionLog() const { return dir_ / "regions_log.json"; }
  bool RegionsTrained() const {
    return std::filesystem::exists(RegionClassifier(Quantity::kSource)) &&
           std::filesystem::exists(RegionClassifier(Quantity::kTarget)) && std::filesystem::exists(RegionLog());
  }
  // Both models and the log are there: training finished.
  bool Trained() const {
    return std::filesystem::exists(Model(Quantity::kSource)) && std::filesystem::exists(Model(Quantity::kTarget)) &&
           std::filesystem::exists(TrainLog());
  }

 private:
  std::filesystem::path dir_;
};

}  // namespace blocks::learn
