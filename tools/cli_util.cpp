#include "cli_util.h"

#include <array>
#include <cmath>
#include <cstdio>
#include <thread>

#include "blocks/learn/model_io.h"

namespace blocks::tools {

namespace fs = std::filesystem;

fs::path ResolveData(const std::string& flag) {
  return learn::FindDataDir(flag.empty() ? std::nullopt : std::optional<fs::path>(flag));
}

int InteractiveThreads() { return std::thread::hardware_concurrency() >= 2 ? 2 : 1; }

std::string FormatDuration(double seconds) {
  if (!std::isfinite(seconds) || seconds < 0) return "?";
  const long s = std::lround(seconds);
  char buf[32];
  if (s >= 3600)
    std::snprintf(buf, sizeof buf, "%ldh%02ldm", s / 3600, (s / 60) % 60);
  else if (s >= 60)
    std::snprintf(buf, sizeof buf, "%ldm%02lds", s / 60, s % 60);
  else
    std::snprintf(buf, sizeof buf, "%lds", s);
  return buf;
}

ModelPair LoadModelPair(const fs::path& dir) {
  if (!fs::is_directory(dir)) throw std::runtime_error(dir.string() + ": no such model directory");
  ModelPair p;
  p.dir = dir;
  p.source = learn::LoadBaselineModel(dir / "source.blkm");
  p.target = learn::LoadBaselineModel(dir / "target.blkm");
  if (p.source.predicts != "source" || p.target.predicts != "target")
    throw std::runtime_error(dir.string() + ": source.blkm/target.blkm predict the wrong quantity");
  return p;
}

AdviceContext LoadAdvice(const ModelPair& models) {
  AdviceContext a;
  const std::string& kind = models.source.advice;
  if (kind == "none") return a;
  if (models.target.advice != kind)
    throw std::runtime_error(models.dir.string() + ": source and target models use different advice protocols");
  if (kind == "M5") {
    const fs::path g = models.dir / "restrictive.blkm";
    a.grounding = std::make_unique<learn::GroundingModel>(learn::LoadGroundingModel(g));
    const uint32_t fp = learn::GroundingFingerprint(*a.grounding);
    for (const auto* m : {&models.source, &models.target})
      if (m->grounding_fingerprint != fp || m->config.advice_dim != a.grounding->config.fc)
        throw std::runtime_error(g.string() + ": grounding model does not match the end-to-end " + m->predicts +
                                 " model (fingerprint " + std::to_string(fp) + ", trained with " +
                                 std::to_string(m->grounding_fingerprint) + ")");
  }
  a.setup = std::make_unique<learn::AdviceSetup>(kind == "M5" ? learn::AdviceProtocol::kM5 : learn::AdviceProtocol::kM4,
                                                 a.grounding.get());
  return a;
}

std::unique_ptr<learn::GroundingModel> LoadCorrective(const ModelPair& models, const std::string& file) {
  const fs::path f = file.empty() ? models.dir / "corrective.blkm" : fs::path(file);
  if (file.empty() && !fs::exists(f)) return nullptr;
  auto m = std::make_unique<learn::GroundingModel>(learn::LoadGroundingModel(f));
  if (m->config.kind != learn::GroundingKind::kCorrective)
    throw std::invalid_argument(f.string() + ": not a corrective grounding model (" +
                                learn::GroundingKindName(m->config.kind) + ")");
  return m;
}

PairScore ScorePair(const ModelPair& models, const learn::Split& split) {
  std::vector<const learn::Example*> exs;
  for (const auto& ex : split.examples) exs.push_back(&ex);
  const Eigen::Matrix3Xd ps = learn::BaselinePredictor(models.source).Predict(exs);
  const Eigen::Matrix3Xd pt = learn::BaselinePredictor(models.target).Predict(exs);
  std::vector<double> es, et;
  for (size_t i = 0; i < exs.size(); ++i) {
    es.push_back(learn::BlockDistance(ps.col(static_cast<Eigen::Index>(i)), exs[i]->source));
    et.push_back(learn::BlockDistance(pt.col(static_cast<Eigen::Index>(i)), exs[i]->target));
  }
  return {learn::Summarize(es), learn::Summarize(et)};
}

const std::optional<PaperRow> FindPaperRow(const std::string& id) {
  static const std::array<PaperRow, 8> kRows = {{
      {"M1", "Bisk et al. (2016), published", 3.29, 3.47, 3.60, 3.70},
      {"M2", "paper's replication of Bisk et al.", 3.13, 3.42, 3.29, 3.50},
      {"M4", "restrictive advice w/o pre-trained model", 3.88, 3.83, 3.56, 3.43},
      {"M5", "4 regions restrictive advice", 2.23, 2.21, 2.18, 2.19},
      {"M6", "corrective advice", 2.76, 2.94, 2.72, 3.06},
      {"M7", "4 regions retry advice", 2.41, 3.02, 2.42, 3.14},
      {"M8", "2 regions self-generated advice", 3.01, 3.31, 3.08, 3.36},
      {"M9", "input-specific self-generated advice", 2.87, 3.12, 2.99, 3.26},
  }};
  for (const auto& r : kRows)
    if (id == r.id) return r;
  return std::nullopt;
}

}  // namespace blocks::tools
