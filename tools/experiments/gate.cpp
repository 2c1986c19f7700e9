#include "experiments/gate.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <set>
#include <stdexcept>

#include "experiments/error_rows.h"

namespace blocks::tools {

namespace fs = std::filesystem;
using nlohmann::json;

namespace {

constexpr Figure kFigures[] = {Figure::kSourceMedian,    Figure::kSourceMean,    Figure::kTargetMedian, Figure::kTargetMean,
                               Figure::kPlacementMedian, Figure::kPlacementMean, Figure::kSuccess};

// The per-instruction values a figure is computed from.
enum class GatedQuantity { kSource, kTarget, kPlacement, kSuccess };
GatedQuantity GatedQuantityOf(Figure f) {
  switch (f) {
    case Figure::kSourceMedian:
    case Figure::kSourceMean: return GatedQuantity::kSource;
    case Figure::kTargetMedian:
    case Figure::kTargetMean: return GatedQuantity::kTarget;
    case Figure::kPlacementMedian:
    case Figure::kPlacementMean: return GatedQuantity::kPlacement;
    case Figure::kSuccess: break;
  }
  return GatedQuantity::kSuccess;
}
const char* GatedQuantityKey(GatedQuantity q) {
  switch (q) {
    case GatedQuantity::kSource: return "source";
    case GatedQuantity::kTarget: return "target";
    case GatedQuantity::kPlacement: return "placement";
    case GatedQuantity::kSuccess: break;
  }
  return "success";
}
bool IsMedian(Figure f) { return f == Figure::kSourceMedian || f == Figure::kTargetMedian || f == Figure::kPlacementMedian; }

// The rows compared on one side: the first row, or every row of that model (its seeds).
struct Side {
  std::string model;
  std::vector<const ErrorFile::Row*> rows;
  bool has_physics = true;  // every row holds placement and success
  std::vector<std::vector<double>> Values(GatedQuantity q) const {
    std::vector<std::vector<double>> v;
    for (const ErrorFile::Row* r : rows)
      v.push_back(q == GatedQuantity::kSource ? r->source : q == GatedQuantity::kTarget ? r->target : q == GatedQuantity::kPlacement ? r->placement : r->success);
    return v;
  }
};

size_t RowIndex(const ErrorFile& f, const ErrorFile::Row& r) { return static_cast<size_t>(&r - f.rows.data()); }

Side Select(const ErrorFile& f, const std::string& model, const char* flag) {
  Side s;
  s.model = model.empty() ? f.rows.front().model : model;
  for (const ErrorFile::Row& r : f.rows) {
    if (r.model != s.model) continue;
    s.rows.push_back(&r);
    s.has_physics = s.has_physics && !r.placement.empty() && !r.success.empty();
    if (model.empty()) break;  // the first row only
  }
  if (s.rows.empty()) {
    std::string have;
    std::set<std::string> seen;
    for (const ErrorFile::Row& r : f.rows)
      if (seen.insert(r.model).second) have += (have.empty() ? "" : ", ") + r.model;
    throw std::invalid_argument(std::string(flag) + " " + model + ": no such row in " + f.file.string() + " (its models: " + have + ")");
  }
  // Seeds are averaged: one model's row twice (one folder given twice to eval, or a copy of it)
  // would weigh it double and shrink the spread.
  for (size_t i = 0; i < s.rows.size(); ++i)
    for (size_t j = 0; j < i; ++j) {
      const ErrorFile::Row &a = *s.rows[j], &b = *s.rows[i];
      const bool same_dir = !a.dir.empty() && fs::path(a.dir).lexically_normal() == fs::path(b.dir).lexically_normal();
      if (same_dir || (a.source == b.source && a.target == b.target))
        throw std::invalid_argument(std::string(flag) + " " + s.model + ": " + f.file.string() + " holds one model twice (rows " +
                                    std::to_string(RowIndex(f, a)) + " and " + std::to_string(RowIndex(f, b)) +
                                    (same_dir ? ", both of " + a.dir : ", every per-instruction error equal" +
                                                    (a.dir.empty() ? std::string() : ": " + a.dir + " and " + b.dir)) +
                                    "): a model's seeds are averaged, so each must be another model");
    }
  return s;
}

// Whether every instruction's value (averaged over a side's seeds) is the same on both sides but
// for numerical noise.
bool WithinNoise(const std::vector<std::vector<double>>& a, const std::vector<std::vector<double>>& b) {
  for (size_t i = 0; i < a.front().size(); ++i) {
    double sa = 0, sb = 0;
    for (const auto& s : a) sa += s[i];
    for (const auto& s : b) sb += s[i];
    if (std::abs(sa / static_cast<double>(a.size()) - sb / static_cast<double>(b.size())) >= kNoiseBlocks) return false;
  }
  return true;
}

std::string Label(Figure f) {
  switch (f) {
    case Figure::kSourceMedian: return "source median";
    case Figure::kSourceMean: return "source mean";
    case Figure::kTargetMedian: return "target median";
    case Figure::kTargetMean: return "target mean";
    case Figure::kPlacementMedian: return "placement median";
    case Figure::kPlacementMean: return "placement mean";
    case Figure::kSuccess: break;
  }
  return "success %";
}

double CheckMargin(const char* flag, double value, double max, const char* unit) {
  char buf[64];
  std::snprintf(buf, sizeof buf, "%g", value);
  if (!std::isfinite(value)) throw std::invalid_argument(std::string(flag) + " " + buf + ": not a finite number of " + unit);
  if (value < 0 || value > max) {
    char range[64];
    std::snprintf(range, sizeof range, "%g", max);
    throw std::invalid_argument(std::string(flag) + " " + buf + ": must lie in 0.." + range + " " + unit +
                                (value > max ? " (a larger margin would pass any model)" : ""));
  }
  return value;
}

std::string Signed(double v, int decimals) {
  char buf[64];
  std::snprintf(buf, sizeof buf, "%+.*f", decimals, v);
  return buf;
}

}  // namespace

std::string FigureName(Figure f) {
  std::string s = Label(f);
  if (f == Figure::kSuccess) return "success";
  for (char& c : s)
    if (c == ' ') c = '-';
  return s;
}

Figure ParseFigure(const std::string& name) {
  std::string all;
  for (const Figure f : kFigures) {
    if (FigureName(f) == name) return f;
    all += (all.empty() ? "" : ", ") + FigureName(f);
  }
  throw std::invalid_argument("--figures '" + name + "': no such figure (the figures: " + all + ")");
}

bool IsPlacementFigure(Figure f) { return GatedQuantityOf(f) == GatedQuantity::kPlacement || f == Figure::kSuccess; }

fs::path ResolveRowsFile(const fs::path& path) {
  if (!fs::is_directory(path)) return path;
  for (const char* name : {"score.json", "summary.json"})
    if (fs::exists(path / name)) return path / name;
  throw std::invalid_argument(path.string() + ": a folder without score.json or summary.json (give a file of rows: eval --json, "
                              "score's score.json, simulate's summary.json)");
}

CompareResult CompareFiles(const CompareRequest& q) {
  if (!q.fail_if_worse && (!q.figures.empty() || q.margin_blocks || q.success_margin_points))
    throw std::invalid_argument("--figures, --margin and --success-margin set the gate: they need --fail-if-worse");
  const double margin = CheckMargin("--margin", q.margin_blocks.value_or(kDefaultMarginBlocks), kMaxMarginBlocks, "block lengths");
  const double success_margin =
      CheckMargin("--success-margin", q.success_margin_points.value_or(kDefaultSuccessMarginPoints), 100.0, "points of percentage");
  const ErrorFile fa = ReadErrorFile(ResolveRowsFile(q.base)), fb = ReadErrorFile(ResolveRowsFile(q.fresh));
  CheckSameInstructions(fa, fb);
  const Side a = Select(fa, q.model_base, "--model-a"), b = Select(fb, q.model_fresh, "--model-b");
  const bool physics = a.has_physics && b.has_physics;
  // The figures judged: asked for (each one both files hold), or the defaults.
  std::vector<Figure> gated;
  for (const Figure f : q.figures)
    if (std::find(gated.begin(), gated.end(), f) == gated.end()) gated.push_back(f);
  if (q.fail_if_worse && gated.empty()) {
    gated = {Figure::kSourceMean, Figure::kTargetMean};
    if (physics) gated.insert(gated.end(), {Figure::kPlacementMean, Figure::kSuccess});
  }
  for (const Figure f : gated)
    if (IsPlacementFigure(f))
      for (const auto& [side, file] : {std::pair{&a, &fa}, std::pair{&b, &fb}})
        if (!side->has_physics)
          throw std::invalid_argument("--figures " + FigureName(f) + ": " + file->file.string() + " has no per-instruction placement " +
                                      "(row " + side->model + "; eval --json has none: give score --physics's score.json or "
                                      "simulate's summary.json)");
  learn::BootstrapOptions bo;
  bo.draws = q.draws;
  bo.seed = q.seed;
  CompareResult out;
  out.fail_if_worse = q.fail_if_worse;
  auto rows = [](const Side& s) { return std::to_string(s.rows.size()) + (s.rows.size() == 1 ? " row" : " rows, seeds averaged"); };
  char line[512];
  std::snprintf(line, sizeof line,
                "A = %s (%s, %s)\nB = %s (%s, %s)\n%s split, %d instructions in %zu moves; paired bootstrap over moves, %d draws, seed %llu\n",
                a.model.c_str(), q.base.c_str(), rows(a).c_str(), b.model.c_str(), q.fresh.c_str(), rows(b).c_str(), fa.split.c_str(),
                fa.n, fa.clusters.size(), q.draws, static_cast<unsigned long long>(q.seed));
  out.text += line;
  std::snprintf(line, sizeof line, "%-16s %7s %7s   %-22s %7s\n", "", "A", "B", "A - B [95% CI]", "p");
  out.text += line;
  json& j = out.json;
  j = {{"a", {{"file", q.base}, {"model", a.model}, {"rows", a.rows.size()}}},
       {"b", {{"file", q.fresh}, {"model", b.model}, {"rows", b.rows.size()}}},
       {"split", fa.split},
       {"n", fa.n},
       {"moves", fa.clusters.size()},
       {"draws", q.draws},
       {"seed", q.seed},
       {"level", bo.level}};
  int significant = 0;
  for (const GatedQuantity quantity : {GatedQuantity::kSource, GatedQuantity::kTarget, GatedQuantity::kPlacement, GatedQuantity::kSuccess}) {
    if ((quantity == GatedQuantity::kPlacement || quantity == GatedQuantity::kSuccess) && !physics) continue;
    const auto av = a.Values(quantity), bv = b.Values(quantity);
    // One draw per quantity, as before: the source and target cells are those compare always printed.
    const learn::Difference d = learn::BootstrapDifference(av, bv, fa.clusters, bo);
    const learn::ErrorEstimate ea = learn::BootstrapErrors(av, fa.clusters, bo), eb = learn::BootstrapErrors(bv, fa.clusters, bo);
    const bool noise = WithinNoise(av, bv);
    for (const Figure f : kFigures) {
      if (GatedQuantityOf(f) != quantity) continue;
      const bool med = IsMedian(f);
      FigureResult r;
      r.figure = f;
      r.a = med ? ea.point.median : ea.point.mean;
      r.b = med ? eb.point.median : eb.point.mean;
      r.a_ci = med ? ea.median_ci : ea.mean_ci;
      r.b_ci = med ? eb.median_ci : eb.mean_ci;
      r.difference = med ? d.median : d.mean;
      r.ci = med ? d.median_ci : d.mean_ci;
      r.p = med ? d.median_p : d.mean_p;
      r.excludes_zero = learn::ExcludesZero(r.ci);
      r.noise = noise;
      r.significant = r.excludes_zero && !noise;
      significant += r.significant;
      for (const Figure g : gated)
        if (g == f) r.gated = true;
      if (r.gated) {
        r.margin = f == Figure::kSuccess ? success_margin : margin;
        // NEW - BASE = -(A - B): errors are worse higher, success lower.
        const learn::Interval fresh_minus_base{0.0 - r.ci.hi, 0.0 - r.ci.lo};
        r.worse = !noise && (f == Figure::kSuccess ? fresh_minus_base.hi < -r.margin : fresh_minus_base.lo > r.margin);
        out.failed = out.failed || r.worse;
      }
      char cell[64];
      std::snprintf(cell, sizeof cell, "%+.2f [%+.2f, %+.2f]", r.difference, r.ci.lo, r.ci.hi);
      std::snprintf(line, sizeof line, "%-16s %7.2f %7.2f   %-22s %7.4f%s\n", Label(f).c_str(), r.a, r.b, cell, r.p, r.significant ? " *" : "");
      out.text += line;
      json cell_json = {{"a", r.a},
                        {"b", r.b},
                        {"a_ci95", IntervalJson(r.a_ci)},
                        {"b_ci95", IntervalJson(r.b_ci)},
                        {"difference", r.difference},
                        {"ci95", IntervalJson(r.ci)},
                        {"p", r.p},
                        {"excludes_zero", r.excludes_zero},
                        {"noise", noise},
                        {"significant", r.significant}};
      if (f == Figure::kSuccess)
        j["success"] = cell_json;
      else
        j[GatedQuantityKey(quantity)][med ? "median" : "mean"] = cell_json;
      out.figures.push_back(r);
    }
  }
  std::snprintf(line, sizeof line,
                "* the 95%% interval of A - B excludes 0 (%d of %zu); p: two-sided, from the draws' differences; a difference below "
                "%g block lengths on every instruction is numerical noise, never starred%s\n",
                significant, out.figures.size(), kNoiseBlocks, physics ? "; success in points of percentage" : "");
  out.text += line;
  if (!q.fail_if_worse) return out;
  // The verdict, NEW (B) against BASE (A), one line per figure judged.
  json verdicts = json::array();
  out.text += "gate: NEW = B against BASE = A, worse when the 95% interval of NEW - BASE lies wholly beyond the margin\n";
  for (const Figure g : gated)
    for (const FigureResult& r : out.figures) {
      if (r.figure != g) continue;
      const bool success = g == Figure::kSuccess;
      const int decimals = success ? 1 : 2;
      const double diff = 0.0 - r.difference;  // (0.0 - x: no "-0.00" for equal files)
      const learn::Interval ci{0.0 - r.ci.hi, 0.0 - r.ci.lo};
      const std::string margin_text = Signed(r.margin, decimals).substr(1) + (success ? " points" : "");
      std::string why;
      if (r.noise)
        why = "numerical noise (every instruction within 1e-6 block lengths), not worse";
      else if (r.worse)
        why = std::string("worse than the margin ") + margin_text;
      else
        why = std::string("not worse beyond the margin ") + margin_text;
      const std::string name = success ? "success" : Label(g);
      std::snprintf(line, sizeof line, "%s: %s [%s, %s] %s: %s\n", name.c_str(), Signed(diff, decimals).c_str(),
                    Signed(ci.lo, decimals).c_str(), Signed(ci.hi, decimals).c_str(), why.c_str(), r.worse ? "FAIL" : "pass");
      out.text += line;
      verdicts.push_back({{"figure", FigureName(g)},
                          {"new_minus_base", diff},
                          {"ci95", IntervalJson(ci)},
                          {"margin", r.margin},
                          {"unit", success ? "points of percentage" : "block lengths"},
                          {"worse_is", success ? "lower" : "higher"},
                          {"noise", r.noise},
                          {"worse", r.worse},
                          {"verdict", r.worse ? "fail" : "pass"}});
    }
  std::snprintf(line, sizeof line, "gate: %s\n", out.failed ? "FAIL (NEW is worse than BASE beyond the margin)" : "pass");
  out.text += line;
  j["gate"] = {{"base", q.base}, {"new", q.fresh}, {"figures", verdicts}, {"worse", out.failed}, {"verdict", out.failed ? "fail" : "pass"}};
  return out;
}

}  // namespace blocks::tools
