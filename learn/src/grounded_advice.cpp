// A sentence read once by a grounding model (GroundedAdvice) and following restrictive advice.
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

namespace {

std::vector<int> EncodeAdvice(const GroundingModel& m, const std::string& advice, std::string* unknown) {
  const auto tokens = GroundingTokens(m.config, advice);
  if (unknown != nullptr) {
    for (const auto& t : tokens)
      if (m.vocabulary.Id(t) == Vocabulary::kUnknown) *unknown += (unknown->empty() ? "" : ", ") + t;
  }
  return m.vocabulary.Encode(tokens);
}

}  // namespace

Eigen::VectorXf AdviceFeatures(const GroundingModel& m, const std::string& advice) {
  const auto ids = EncodeAdvice(m, advice, nullptr);
  if (ids.empty()) throw std::invalid_argument("empty advice");
  GroundingCache<float> c;
  GroundingFeatures(m.config, m.params, {ids}, &c);
  return c.feat.col(0);
}

GroundedAdvice::GroundedAdvice(const GroundingModel& model, std::string text) : model_(&model), text_(std::move(text)) {
  if (text_.size() > kMaxAdviceChars) {
    reason_ = "advice is longer than " + std::to_string(kMaxAdviceChars) + " characters";
    return;
  }
  std::string unknown;
  const auto ids = EncodeAdvice(model, text_, &unknown);
  if (ids.empty()) {
    reason_ = "empty advice";
    return;
  }
  if (const auto refused = RefusedAdvice(text_)) {
    reason_ = *refused;
    return;
  }
  {
    const auto tokens = TokenizeAdvice(text_);
    if (std::find(tokens.begin(), tokens.end(), "or") != tokens.end()) {
      disjunction_ = true;
      if (kind() != GroundingKind::kRestrictive) {
        reason_ = "corrective advice names one direction, not a choice of directions";
        return;
      }
      // The clauses are the tokens between the "or"s (each strictly shorter than the whole).
      std::vector<std::string> clauses(1);
      for (const auto& t : tokens) {
        if (t == "or") {
          clauses.emplace_back();
        } else {
          clauses.back() += (clauses.back().empty() ? "" : " ") + t;
        }
      }
      for (const auto& clause : clauses) {
        parts_.emplace_back(model, clause);
        if (!parts_.back().understood()) {
          reason_ = "\"" + parts_.back().text() + "\" (one of the choices) is not understood: " + parts_.back().reason();
          parts_.clear();
          return;
        }
      }
      if (parts_.size() < 2) {
        parts_.clear();
        reason_ = "\"or\" joins no two regions";
        return;
      }
      understood_ = true;
      return;
    }
  }
  features_ = AdviceFeatures(model, text_);
  // Function words outside the vocabulary are harmless (the test paraphrases have them); the
  // advice must still contain a region or direction word the model knows.
  static const std::vector<std::string> kContent = {"left", "right", "top", "bottom", "upper", "lower", "up", "down"};
  bool content = false;
  for (const auto& t : TokenizeAdvice(text_)) {
    content |= std::find(kContent.begin(), kContent.end(), t) != kContent.end();
    content |= model.config.centred_squares && (t == "x" || t == "z");  // a square's centre
  }
  if (!content) {
    reason_ = std::string("no region or direction word (left, right, top, bottom, upper, lower, up, down") +
              (model.config.centred_squares ? "; or a square's centre: x, z)" : ")") +
              (unknown.empty() ? std::string() : "; unknown words: " + unknown);
    return;
  }
  if (kind() == GroundingKind::kRestrictive) {
    // Confidence over the board: a probe grid at table height.
    const int g = 9;
    std::vector<Eigen::Vector3d> probes;
    for (int i = 0; i < g; ++i)
      for (int j = 0; j < g; ++j) probes.emplace_back(-0.7 + 1.4 * i / (g - 1), 0.0762, -0.7 + 1.4 * j / (g - 1));
    const MatF out = Head(probes);
    double conf = 0;
    for (Eigen::Index i = 0; i < out.cols(); ++i) conf += std::abs(out(1, i) - 0.5f);
    conf /= static_cast<double>(out.cols());
    if (conf < 0.4) {
      reason_ = "the model is not confident about this advice over the board";
      return;
    }
  }
  understood_ = true;
  if (!unknown.empty()) reason_ = "ignored unknown words: " + unknown;
}

MatF GroundedAdvice::Head(const std::vector<Eigen::Vector3d>& points) const {
  BLOCKS_CHECK(features_.size() == model_->config.fc, "advice without features");
  const GroundingConfig& cfg = model_->config;
  const GroundingParams<float>& p = model_->params;
  const auto scale = static_cast<float>(cfg.coordinate_scale);
  const auto n = static_cast<Eigen::Index>(points.size());
  // The point part of GroundingForward, with the sentence's features computed once.
  MatF sum_pre(cfg.fc, n), sum, out;
  for (Eigen::Index i = 0; i < n; ++i) {
    const Eigen::Vector3d& pt = points[static_cast<size_t>(i)];
    if (!pt.allFinite()) throw std::invalid_argument("point is not finite");
    const Eigen::Vector3f sc = pt.cast<float>() * scale;
    sum_pre.col(i) = features_ + p.axis_x.w * sc.x() + p.axis_x.b + p.axis_y.w * sc.y() + p.axis_y.b +
                     p.axis_z.w * sc.z() + p.axis_z.b;
  }
  LeakyReluForward(sum_pre, 0.0, &sum);
  LinearForward(p.out, sum, &out);
  if (cfg.kind != GroundingKind::kRestrictive) return out;
  MatF probs;
  SoftmaxForward(out, static_cast<const MatF*>(nullptr), &probs);
  return probs;
}

std::vector<double> GroundedAdvice::InsideProbability(const std::vector<Eigen::Vector3d>& points) const {
  if (kind() != GroundingKind::kRestrictive)
    throw std::invalid_argument("\"" + text_ + "\" is read by a corrective model: it names no region");
  if (disjunction_) {
    if (parts_.empty()) throw std::invalid_argument("advice \"" + text_ + "\" is not understood: " + reason_);
    std::vector<double> r(points.size(), 0.0);
    for (const auto& part : parts_) {
      const auto p = part.InsideProbability(points);
      for (size_t k = 0; k < r.size(); ++k) r[k] = std::max(r[k], p[k]);
    }
    return r;
  }
  if (features_.size() == 0) throw std::invalid_argument("advice \"" + text_ + "\" has no words");
  const MatF out = Head(points);
  std::vector<double> r(points.size());
  for (size_t k = 0; k < points.size(); ++k) r[k] = out(1, static_cast<Eigen::Index>(k));
  return r;
}

std::vector<Eigen::Vector3d> GroundedAdvice::Corrected(const std::vector<Eigen::Vector3d>& points) const {
  if (kind() != GroundingKind::kCorrective)
    throw std::invalid_argument("\"" + text_ + "\" is read by a restrictive model: it names no direction");
  if (features_.size() == 0) throw std::invalid_argument("advice \"" + text_ + "\" has no words");
  const MatF out = Head(points);
  std::vector<Eigen::Vector3d> r;
  for (Eigen::Index k = 0; k < out.cols(); ++k) r.push_back(out.col(k).cast<double>());
  return r;
}

std::shared_ptr<const GroundedAdvice> GroundedAdviceCache::Read(const std::string& text) const {
  {
    const std::lock_guard<std::mutex> lock(mu_);
    if (const auto it = readings_.find(text); it != readings_.end()) return it->second;
  }
  // Read outside the lock: two threads may read one sentence at once, to the same result.
  auto g = std::make_shared<const GroundedAdvice>(*model_, text);
  const std::lock_guard<std::mutex> lock(mu_);
  if (readings_.size() >= kMaxReadings) readings_.clear();
  return readings_.emplace(text, std::move(g)).first->second;
}

GroundResult Ground(const GroundingModel& m, const std::string& advice, const Eigen::Vector3d& point) {
  if (!point.allFinite()) throw std::invalid_argument("point is not finite");
  const GroundedAdvice g(m, advice);
  GroundResult r;
  r.understood = g.understood();
  r.reason = g.reason();
  if (!g.understood()) return r;
  if (g.kind() == GroundingKind::kRestrictive)
    r.inside_probability = g.InsideProbability({point})[0];
  else
    r.corrected = g.Corrected({point})[0];
  return r;
}

std::vector<Region> RegionCells(const GroundedAdvice& advice, int cells) {
  if (cells < 1 || cells > 1024) throw std::invalid_argument("region cells " + std::to_string(cells));
  std::vector<Region> out;
  if (!advice.understood() || advice.kind() != GroundingKind::kRestrictive) return out;
  const double cell = 2 * kBoardHalf / cells;
  std::vector<Eigen::Vector3d> centres;
  for (int i = 0; i < cells; ++i)
    for (int j = 0; j < cells; ++j)
      centres.emplace_back(-kBoardHalf + (i + 0.5) * cell, 0.0762, -kBoardHalf + (j + 0.5) * cell);
  const std::vector<double> p = advice.InsideProbability(centres);
  for (size_t k = 0; k < p.size(); ++k) {
    if (p[k] <= 0.5) continue;
    Region r;
    r.x_min = centres[k].x() - cell / 2;
    r.x_max = centres[k].x() + cell / 2;
    r.z_min = centres[k].z() - cell / 2;
    r.z_max = centres[k].z() + cell / 2;
    out.push_back(r);
  }
  return out;
}

namespace {

// A point and its four neighbours `margin` away in x and z: accepted with margin when all five are.
// Neighbours are clamped onto the board, so (as in FollowRestrictiveAdvice's erosion) the board's
// edge is no boundary of a region (and no neighbour is off the board).
constexpr size_t kMarginProbes = 5;
void AppendMarginProbes(const Eigen::Vector3d& p, double margin, std::vector<Eigen::Vector3d>* out) {
  auto on_board = [](double v) { return std::clamp(v, -kBoardHalf, kBoardHalf); };
  out->push_back(p);
  for (const double d : {-margin, margin}) {
    out->push_back(Eigen::Vector3d(on_board(p.x() + d), p.y(), p.z()));
    out->push_back(Eigen::Vector3d(p.x(), p.y(), on_board(p.z() + d)));
  }
}
bool AcceptedProbes(const std::vector<double>& prob, size_t first) {
  for (size_t k = first; k < first + kMarginProbes; ++k)
    if (!(prob[k] > kFollowConfidence)) return false;
  return true;
}
void CheckRestrictive(const GroundedAdvice& a, double margin) {
  if (a.kind() != GroundingKind::kRestrictive)
    throw std::invalid_argument("following advice needs a restrictive grounding model");
  if (!(margin >= 0 && margin < kBoardHalf)) throw std::invalid_argument("follow margin " + std::to_string(margin) + " m");
}

}  // namespace

RegionCheck CheckInsideWithMargin(const GroundedAdvice& advice, const std::vector<Eigen::Vector3d>& points,
                                  double margin) {
  CheckRestrictive(advice, margin);
  std::vector<Eigen::Vector3d> pts;
  pts.reserve(points.size() * kMarginProbes);
  for (const auto& p : points) {
    if (!p.allFinite()) throw std::invalid_argument("point to check against advice is not finite");
    AppendMarginProbes(p, margin, &pts);
  }
  RegionCheck r;
  r.understood = advice.understood();
  r.reason = advice.reason();
  if (!r.understood) return r;
  const std::vector<double> prob = advice.InsideProbability(pts);
  for (size_t i = 0; i < points.size(); ++i) r.accepted.push_back(AcceptedProbes(prob, i * kMarginProbes));
  return r;
}

FollowResult FollowRestrictiveAdvice(const GroundedAdvice& advice, const Eigen::Vector3d& point, double margin) {
  CheckRestrictive(advice, margin);
  if (!point.allFinite()) throw std::invalid_argument("point to follow advice from is not finite");
  const int n = static_cast<int>(std::lround(2 * kBoardHalf / kFollowGridStep)) + 1;  // grid cells per side
  const int reach = static_cast<int>(std::ceil(margin / kFollowGridStep - 1e-9));   // margin in cells
  auto coord = [&](int i) { return -kBoardHalf + kFollowGridStep * i; };
  // Every region of the advice language lies on the board, so first onto the board.
  const Eigen::Vector3d on_board(std::clamp(point.x(), -kBoardHalf, kBoardHalf), point.y(),
                                 std::clamp(point.z(), -kBoardHalf, kBoardHalf));
  FollowResult r;
  r.understood = advice.understood();
  r.reason = advice.reason();
  r.point = point;
  if (!r.understood) return r;
  // The point itself first: accepted, it needs no grid (a point's value does not depend on the
  // others asked with it).
  if (CheckInsideWithMargin(advice, {on_board}, margin).accepted[0]) {
    r.moved = on_board != point;
    r.point = on_board;
    return r;
  }
  std::vector<Eigen::Vector3d> pts;
  pts.reserve(static_cast<size_t>(n * n));
  for (int i = 0; i < n; ++i)
    for (int j = 0; j < n; ++j) pts.emplace_back(coord(i), point.y(), coord(j));  // (x_i, z_j)
  const std::vector<double> p = advice.InsideProbability(pts);
  // Erode the accepted grid by the margin (square neighbourhood; cells off the board do not
  // reject, so the board's edge is no boundary of the region), then take the nearest cell. The
  // square erosion is separable: along z within each row, then along x.
  auto accepted = [&](int i, int j) {
    return i < 0 || j < 0 || i >= n || j >= n || p[static_cast<size_t>(i * n + j)] > kFollowConfidence;
  };
  auto eroded = [&](int erode) {
    std::vector<char> rows(static_cast<size_t>(n * n)), out(static_cast<size_t>(n * n));
    for (int i = 0; i < n; ++i)
      for (int j = 0; j < n; ++j) {
        bool ok = true;
        for (int d = -erode; d <= erode && ok; ++d) ok = accepted(i, j + d);
        rows[static_cast<size_t>(i * n + j)] = ok;
      }
    for (int i = 0; i < n; ++i)
      for (int j = 0; j < n; ++j) {
        bool ok = true;
        for (int d = -erode; d <= erode && ok; ++d) ok = i + d < 0 || i + d >= n || rows[static_cast<size_t>((i + d) * n + j)];
        out[static_cast<size_t>(i * n + j)] = ok;
      }
    return out;
  };
  auto best = [&](int erode) {
    const std::vector<char> inside = eroded(erode);
    double best_d2 = std::numeric_limits<double>::infinity();
    Eigen::Vector3d best_p = point;
    for (int i = 0; i < n; ++i)
      for (int j = 0; j < n; ++j) {
        if (!inside[static_cast<size_t>(i * n + j)]) continue;
        const double d2 = std::pow(coord(i) - on_board.x(), 2) + std::pow(coord(j) - on_board.z(), 2);
        if (d2 < best_d2) {
          best_d2 = d2;
          best_p = Eigen::Vector3d(coord(i), point.y(), coord(j));
        }
      }
    return std::make_pair(best_d2 < std::numeric_limits<double>::infinity(), best_p);
  };
  auto [found, q] = best(reach);
  if (!found) std::tie(found, q) = best(0);  // a region narrower than the margin
  if (!found) {
    r.understood = false;
    r.reason = "the advice's region holds no point of the board";
    return r;
  }
  r.moved = true;
  r.point = q;
  return r;
}

}  // namespace blocks::learn
