#include "blocks/agent/models.h"

#include <stdexcept>

#include "blocks/learn/model_dir.h"
#include "blocks/learn/model_io.h"

namespace blocks::agent {

namespace fs = std::filesystem;
using learn::Quantity;

ModelSet ModelSet::Load(const fs::path& dir, const LoadOptions& options) {
  if (!fs::is_directory(dir)) throw std::runtime_error(dir.string() + ": no such model directory");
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
  if (kind == learn::AdviceProtocol::kM5) {
    const fs::path g = layout.Grounding(learn::GroundingKind::kRestrictive);
    m.restrictive_ = std::make_unique<learn::GroundingModel>(learn::LoadGroundingModel(g));
    const uint32_t fp = learn::GroundingFingerprint(*m.restrictive_);
    for (const auto* model : {m.source_.get(), m.target_.get()})
      if (model->grounding_fingerprint != fp || model->config.advice_dim != m.restrictive_->config.fc)
        throw std::runtime_error(g.string() + ": grounding model does not match the end-to-end " +
                                 learn::QuantityName(model->predicts) + " model (fingerprint " + std::to_string(fp) +
                                 ", trained with " + std::to_string(model->grounding_fingerprint) + ")");
  }
  if (kind == learn::AdviceProtocol::kM4 || kind == learn::AdviceProtocol::kM5)
    m.setup_ = std::make_unique<learn::AdviceSetup>(kind, m.restrictive_.get());
  else if (kind != learn::AdviceProtocol::kNone)
    throw std::runtime_error(dir.string() + ": models trained for advice protocol " + learn::AdviceProtocolName(kind) +
                             ", which this build cannot run");
  // A corrective grounding model acts on a predicted coordinate, so any model pair can take it.
  const fs::path c = options.corrective_file.empty() ? layout.Grounding(learn::GroundingKind::kCorrective)
                                                     : fs::path(options.corrective_file);
  if (!options.corrective_file.empty() || fs::exists(c)) {
    m.corrective_ = std::make_unique<learn::GroundingModel>(learn::LoadGroundingModel(c));
    if (m.corrective_->config.kind != learn::GroundingKind::kCorrective)
      throw std::invalid_argument(c.string() + ": not a corrective grounding model (" +
                                  learn::GroundingKindName(m.corrective_->config.kind) + ")");
  }
  m.source_predictor_ = std::make_unique<learn::BaselinePredictor>(*m.source_, options.threads);
  m.target_predictor_ = std::make_unique<learn::BaselinePredictor>(*m.target_, options.threads);
  return m;
}

CoordinateModel ModelSet::Coordinate(Quantity q) const {
  CoordinateModel c;
  c.predictor = &predictor(q);
  c.setup = setup_.get();
  c.restrictive = restrictive_.get();
  c.corrective = corrective_.get();
  return c;
}

}  // namespace blocks::agent
