#include "blocks/agent/advice.h"

#include <stdexcept>

namespace blocks::agent {

const char* AdviceKindName(AdviceKind k) { return k == AdviceKind::kRestrictive ? "restrictive" : "corrective"; }

AdviceKind ParseAdviceKind(const std::string& name) {
  if (name == "restrictive") return AdviceKind::kRestrictive;
  if (name == "corrective") return AdviceKind::kCorrective;
  throw std::invalid_argument("advice kind '" + name + "' (restrictive or corrective)");
}

const char* AdviceOriginName(AdviceOrigin o) {
  switch (o) {
    case AdviceOrigin::kTyped: return "typed";
    case AdviceOrigin::kPerson: return "person";
    case AdviceOrigin::kRetry: return "retry";
    case AdviceOrigin::kSelfGenerated: return "self-generated";
  }
  return "?";
}

AdviceOrigin ParseAdviceOrigin(const std::string& name) {
  for (const auto o : {AdviceOrigin::kTyped, AdviceOrigin::kPerson, AdviceOrigin::kRetry, AdviceOrigin::kSelfGenerated})
    if (name == AdviceOriginName(o)) return o;
  throw std::invalid_argument("advice origin '" + name + "'");
}

AdviceKind KindOfText(const std::string& text) {
  return learn::IsCorrectiveAdvice(text) ? AdviceKind::kCorrective : AdviceKind::kRestrictive;
}

GroundedPoints GroundAt(const ModelSet& models, const std::string& text, const std::vector<Eigen::Vector3d>& points) {
  GroundedPoints out;
  out.kind = KindOfText(text);
  const bool restrictive = out.kind == AdviceKind::kRestrictive;
  const learn::GroundingModel* m = restrictive ? models.restrictive() : models.corrective();
  if (m == nullptr)
    throw std::invalid_argument(models.dir().string() + ": \"" + text + "\" is " + AdviceKindName(out.kind) +
                                " advice and these models have no " + AdviceKindName(out.kind) + " grounding model");
  for (const Eigen::Vector3d& p : points)
    if (!p.allFinite() || p.cwiseAbs().maxCoeff() > 100.0)
      throw std::invalid_argument("point (" + std::to_string(p.x()) + ", " + std::to_string(p.y()) + ", " +
                                  std::to_string(p.z()) + ") is not on the table (finite, within 100 m)");
  for (const Eigen::Vector3d& p : points) {
    const learn::GroundResult r = learn::Ground(*m, text, p);
    if (!r.understood)
      throw std::invalid_argument(std::string(AdviceKindName(out.kind)) + " advice \"" + text + "\" not understood: " + r.reason);
    out.note = r.reason;
    if (restrictive)
      out.inside.push_back(r.inside_probability);
    else
      out.corrected.push_back(r.corrected);
  }
  return out;
}

namespace {
std::shared_ptr<const learn::GroundedAdvice> Read(const learn::GroundingModel& model, const learn::GroundedAdviceCache* kept,
                                                  const std::string& text) {
  if (kept != nullptr) {
    BLOCKS_CHECK(&kept->model() == &model, "a reading cache of another grounding model");
    return kept->Read(text);
  }
  return std::make_shared<const learn::GroundedAdvice>(model, text);
}
}  // namespace

Advice ReadAdvice(const CoordinateModel& model, AdviceText text, learn::Quantity about) {
  Advice a;
  a.about = about;
  const std::string quoted = "advice \"" + text.text + "\"";
  if (text.kind == AdviceKind::kRestrictive) {
    if (model.setup == nullptr || model.setup->protocol() == learn::AdviceProtocol::kM6)
      throw std::invalid_argument(quoted + ": these models take no advice (train advice --protocol M5)");
    if (model.restrictive != nullptr) {
      auto g = Read(*model.restrictive, model.restrictive_readings, text.text);
      // Typed advice the model does not understand is refused; a generated sentence is what it
      // is (the network reads it all the same; a weak grounding model then cannot follow it).
      if (!g->understood() && text.origin == AdviceOrigin::kTyped)
        throw std::invalid_argument(quoted + " not understood: " + g->reason());
      a.grounded = std::move(g);
    } else if (text.text.find_first_not_of(" \t\r\n") == std::string::npos) {
      throw std::invalid_argument("empty advice");
    }
  } else {
    if (model.corrective == nullptr)
      throw std::invalid_argument(quoted + ": corrective advice needs a corrective grounding model (blocks train "
                                  "grounding --kind corrective, then --corrective FILE or DIR/corrective.blkm)");
    auto g = Read(*model.corrective, model.corrective_readings, text.text);
    if (!g->understood() && text.origin == AdviceOrigin::kTyped)
      throw std::invalid_argument(quoted + " not understood: " + g->reason());
    a.grounded = std::move(g);
  }
  a.given = std::move(text);
  return a;
}

void CoordinateAdvice::Add(Advice a) {
  if (a.kind() == AdviceKind::kRestrictive) {
    restrictive = std::move(a);
    corrections.clear();
  } else {
    corrections.push_back(std::move(a));
  }
}

}  // namespace blocks::agent
