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
  return learn::ReadAdviceText(text).kind == learn::ReadingKind::kCorrection ? AdviceKind::kCorrective : AdviceKind::kRestrictive;
}

GroundedPoints GroundAt(const ModelSet& models, const std::string& text, const std::vector<Eigen::Vector3d>& points) {
  GroundedPoints out;
  // The grounding models know the board: far off it they extrapolate.
  for (const Eigen::Vector3d& p : points)
    if (!learn::InTableBox(p, 0.0)) throw std::invalid_argument("point " + learn::OutsideTableBoxMessage(p, 0.0));
  const learn::TypedAdvice t = learn::GroundTypedAdvice(text, models.restrictive(), models.corrective());
  out.reading = t.reading;
  out.kind = t.reading.kind == learn::ReadingKind::kCorrection ? AdviceKind::kCorrective : AdviceKind::kRestrictive;
  const bool restrictive = out.kind == AdviceKind::kRestrictive;
  if (t.missing_model)
    throw std::invalid_argument(models.dir().string() + ": \"" + text + "\" is " + AdviceKindName(out.kind) +
                                " advice and these models have no " + AdviceKindName(out.kind) + " grounding model");
  if (!t.ok())
    throw std::invalid_argument(std::string(AdviceKindName(out.kind)) + " advice \"" + text + "\" not understood: " + t.refusal);
  out.grounded_text = t.grounded_text;
  out.note = t.grounded->reason();
  if (restrictive)
    out.inside = t.grounded->InsideProbability(points);
  else
    out.corrected = t.grounded->Corrected(points);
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
// Typed advice: the reader first, then the grounding model of the reading's kind.
Advice ReadTyped(const CoordinateModel& model, AdviceText text, learn::Quantity about) {
  Advice a;
  a.about = about;
  const std::string quoted = "advice \"" + text.text + "\"";
  const bool m4 = model.setup != nullptr && model.setup->protocol() != learn::AdviceProtocol::kM6 && model.restrictive == nullptr;
  const learn::GroundingModel* restrictive = m4 ? nullptr : model.restrictive;
  const learn::TypedAdvice t = learn::GroundTypedAdvice(text.text, restrictive, model.corrective);
  text.kind = t.reading.kind == learn::ReadingKind::kCorrection ? AdviceKind::kCorrective : AdviceKind::kRestrictive;
  if (t.reading.kind == learn::ReadingKind::kRefused) throw std::invalid_argument(quoted + " not understood: " + t.refusal);
  if (text.kind == AdviceKind::kRestrictive) {
    if (model.setup == nullptr || model.setup->protocol() == learn::AdviceProtocol::kM6)
      throw std::invalid_argument(quoted + ": these models take no advice (train advice --protocol M5)");
    if (!m4 && !t.ok()) throw std::invalid_argument(quoted + " not understood: " + t.refusal);
    // M4 reads the advice's words itself (no grounding model): the text as typed, once the reader
    // has accepted it.
  } else {
    if (model.corrective == nullptr)
      throw std::invalid_argument(quoted + ": corrective advice needs a corrective grounding model (blocks train "
                                  "grounding --kind corrective, then --corrective FILE or DIR/corrective.blkm)");
    if (!t.ok()) throw std::invalid_argument(quoted + " not understood: " + t.refusal);
  }
  a.grounded = t.grounded;
  a.reading = t.reading;
  a.grounded_text = t.grounded_text;
  a.given = std::move(text);
  return a;
}

}  // namespace

Advice ReadAdvice(const CoordinateModel& model, AdviceText text, learn::Quantity about) {
  Advice a;
  a.about = about;
  const std::string quoted = "advice \"" + text.text + "\"";
  if (text.origin == AdviceOrigin::kTyped) return ReadTyped(model, std::move(text), about);
  if (text.kind == AdviceKind::kRestrictive) {
    if (model.setup == nullptr || model.setup->protocol() == learn::AdviceProtocol::kM6)
      throw std::invalid_argument(quoted + ": these models take no advice (train advice --protocol M5)");
    if (model.restrictive != nullptr) {
      // A generated sentence is what it is, understood or not (the network reads it all the same;
      // a weak grounding model then cannot follow it). Typed advice was read by ReadTyped above.
      a.grounded = Read(*model.restrictive, model.restrictive_readings, text.text);
    } else if (text.text.find_first_not_of(" \t\r\n") == std::string::npos) {
      throw std::invalid_argument("empty advice");
    }
  } else {
    if (model.corrective == nullptr)
      throw std::invalid_argument(quoted + ": corrective advice needs a corrective grounding model (blocks train "
                                  "grounding --kind corrective, then --corrective FILE or DIR/corrective.blkm)");
    a.grounded = Read(*model.corrective, model.corrective_readings, text.text);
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
