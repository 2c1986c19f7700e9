#include "experiments/error_rows.h"

#include "common/files.h"
#include "blocks/learn/tensor.h"

#include <cmath>
#include <cstdio>
#include <stdexcept>

namespace blocks::tools {

namespace fs = std::filesystem;
using nlohmann::json;

namespace {

constexpr int kCellWidth = 18;  // "12.34 [10.00, 14.56]" fits with one space to spare below 10

std::string Cell(const std::string& text) {
  char buf[64];
  std::snprintf(buf, sizeof buf, " %-*s", kCellWidth, text.c_str());
  return buf;
}

std::string Label(const std::string& label) {
  char buf[256];
  std::snprintf(buf, sizeof buf, "%-*s", kErrorLabelWidth, label.c_str());
  return buf;
}

}  // namespace

ErrorRow MakeErrorRow(std::string label, std::vector<std::vector<double>> source_by_seed,
                      std::vector<std::vector<double>> target_by_seed, const learn::Clusters& clusters,
                      const learn::BootstrapOptions& options) {
  ErrorRow r;
  r.label = std::move(label);
  r.source.estimate = learn::BootstrapErrors(source_by_seed, clusters, options);
  r.target.estimate = learn::BootstrapErrors(target_by_seed, clusters, options);
  r.source.errors_by_seed = std::move(source_by_seed);
  r.target.errors_by_seed = std::move(target_by_seed);
  return r;
}

// nlohmann writes a NaN or an infinity as null: a number that is not finite here is a bug, never
// written.
double FiniteFigure(double v) {
  BLOCKS_CHECK(std::isfinite(v), "a figure to be written is not finite");
  return v;
}

json IntervalJson(const learn::Interval& ci) { return json::array({FiniteFigure(ci.lo), FiniteFigure(ci.hi)}); }

json DifferenceJson(const learn::Difference& d) {
  auto figure = [](double diff, const learn::Interval& ci, double p) {
    return json{{"difference", FiniteFigure(diff)}, {"ci95", IntervalJson(ci)}, {"p", FiniteFigure(p)}, {"excludes_zero", learn::ExcludesZero(ci)}};
  };
  return {{"median", figure(d.median, d.median_ci, d.median_p)}, {"mean", figure(d.mean, d.mean_ci, d.mean_p)}};
}

std::string DifferenceCells(const json& difference) {
  std::string cells;
  char buf[96];
  for (const char* q : {"source", "target"})
    for (const char* k : {"median", "mean"}) {
      const json& f = difference[q][k];
      std::snprintf(buf, sizeof buf, " %+.2f [%+.2f, %+.2f]%s |", f["difference"].get<double>(), f["ci95"][0].get<double>(),
                    f["ci95"][1].get<double>(), f["excludes_zero"].get<bool>() ? " *" : "");
      cells += buf;
    }
  return cells;
}

json ErrorSideJson(const ErrorSide& side) {
  json j = {{"median", FiniteFigure(side.estimate.point.median)},
            {"median_ci95", IntervalJson(side.estimate.median_ci)},
            {"mean", FiniteFigure(side.estimate.point.mean)},
            {"mean_ci95", IntervalJson(side.estimate.mean_ci)}};
  if (side.errors_by_seed.size() == 1)
    j["errors"] = side.errors_by_seed[0];
  else
    j["errors_by_seed"] = side.errors_by_seed;
  return j;
}

json ErrorRowJson(const ErrorRow& row) { return {{"source", ErrorSideJson(row.source)}, {"target", ErrorSideJson(row.target)}}; }

json ErrorFileJson(const learn::Split& split) {
  json clusters = json::array();
  for (const auto& [b, e] : learn::MoveClusters(split)) clusters.push_back({b, e});
  return {{"split", split.name}, {"n", split.examples.size()}, {"data_crc32", split.checksum}, {"clusters", clusters}};
}

std::string FormatEstimate(double point, const learn::Interval& ci) {
  char buf[96];
  std::snprintf(buf, sizeof buf, "%.2f [%.2f, %.2f]", point, ci.lo, ci.hi);
  return buf;
}

std::string FormatErrorRow(const ErrorRow& row, const double* sd) {
  std::string out = Label(row.label);
  int i = 0;
  for (const ErrorSide* side : {&row.source, &row.target}) {
    if (side == &row.target) out += "  ";
    const learn::ErrorEstimate& e = side->estimate;
    for (const auto& [point, ci] : {std::pair{e.point.median, e.median_ci}, std::pair{e.point.mean, e.mean_ci}}) {
      if (sd == nullptr) {
        out += Cell(FormatEstimate(point, ci));
      } else {
        char buf[128];
        std::snprintf(buf, sizeof buf, "%.2f+-%.2f [%.2f, %.2f]", point, sd[i], ci.lo, ci.hi);
        out += Cell(buf);
      }
      ++i;
    }
  }
  while (!out.empty() && out.back() == ' ') out.pop_back();
  return out;
}

std::string ErrorTableHeader() {
  auto line = [](std::string s) {
    while (!s.empty() && s.back() == ' ') s.pop_back();
    return s + "\n";
  };
  return line(Label("") + Cell("Source") + Cell("") + "  " + Cell("Target")) +
         line(Label("Model") + Cell("Median [95% CI]") + Cell("Mean [95% CI]") + "  " + Cell("Median [95% CI]") + Cell("Mean [95% CI]"));
}

std::string FormatPaperErrorRow(const PaperRow& r) {
  std::string out = Label(r.cited != nullptr ? r.cited : std::string(r.id) + " (paper)");
  const double v[4] = {r.source_median, r.source_mean, r.target_median, r.target_mean};
  for (int i = 0; i < 4; ++i) {
    char buf[32];
    if (std::isnan(v[i]))
      std::snprintf(buf, sizeof buf, "-");
    else
      std::snprintf(buf, sizeof buf, "%.2f", v[i]);
    if (i == 2) out += "  ";
    out += Cell(buf);
  }
  while (!out.empty() && out.back() == ' ') out.pop_back();
  return out;
}

namespace {

[[noreturn]] void Bad(const fs::path& file, const std::string& field, const std::string& what) {
  throw std::runtime_error(file.string() + ": " + field + " " + what);
}

const json& Field(const fs::path& file, const json& object, const std::string& at, const char* key) {
  if (!object.is_object() || !object.contains(key)) Bad(file, at.empty() ? key : at + "." + key, "is missing");
  return object[key];
}

// A rate's per-instruction booleans as 100 / 0 points, its stated count and rate checked against them.
void ReadRate(const fs::path& file, const json& rate, const std::string& at, int n, std::vector<double>* points) {
  const json& values = Field(file, rate, at, "per_instruction");
  if (!values.is_array() || values.size() != static_cast<size_t>(n))
    Bad(file, at + ".per_instruction", "is not an array of n = " + std::to_string(n) + " booleans");
  int count = 0;
  for (size_t i = 0; i < values.size(); ++i) {
    if (!values[i].is_boolean()) Bad(file, at + ".per_instruction[" + std::to_string(i) + "]", "is not a boolean: " + values[i].dump(-1, ' ', false, nlohmann::json::error_handler_t::replace));
    count += values[i].get<bool>();
    points->push_back(values[i].get<bool>() ? 100.0 : 0.0);
  }
  const json& stated = Field(file, rate, at, "count");
  if (!stated.is_number_integer() || stated.get<int64_t>() != count)
    Bad(file, at + ".count", stated.dump(-1, ' ', false, nlohmann::json::error_handler_t::replace) + " is not the count of its per_instruction values (" + std::to_string(count) + ")");
}

}  // namespace

ErrorFile ReadErrorFile(const fs::path& file) {
  const json j = ReadJsonFile(file, "a JSON file of rows (blocks eval --json)");
  ErrorFile f;
  f.file = file;
  const json& split = Field(file, j, "", "split");
  if (!split.is_string()) Bad(file, "split", "is not a string");
  f.split = split.get<std::string>();
  const json& n = Field(file, j, "", "n");
  if (!n.is_number_integer() || n.get<int64_t>() < 1 || n.get<int64_t>() > 100000000)
    Bad(file, "n", "is not a number of instructions (1..10^8): " + n.dump(-1, ' ', false, nlohmann::json::error_handler_t::replace));
  f.n = n.get<int>();
  {
    // Without it, two files of different corpora could be paired.
    const json& crc = Field(file, j, "", "data_crc32");
    if (!crc.is_number_unsigned()) Bad(file, "data_crc32", "is not a checksum: " + crc.dump(-1, ' ', false, nlohmann::json::error_handler_t::replace));
    f.data_crc32 = crc.get<int64_t>();
  }
  const json& clusters = Field(file, j, "", "clusters");
  if (!clusters.is_array()) Bad(file, "clusters", "is not an array (a file of an eval without intervals?)");
  for (size_t k = 0; k < clusters.size(); ++k) {
    const json& c = clusters[k];
    if (!c.is_array() || c.size() != 2 || !c[0].is_number_integer() || !c[1].is_number_integer() ||
        c[0].get<int64_t>() < 0 || c[0].get<int64_t>() > f.n || c[1].get<int64_t>() < 0 || c[1].get<int64_t>() > f.n)
      Bad(file, "clusters[" + std::to_string(k) + "]", "is not [begin, end] within 0.." + std::to_string(f.n) + ": " + c.dump(-1, ' ', false, nlohmann::json::error_handler_t::replace));
    f.clusters.emplace_back(c[0].get<int>(), c[1].get<int>());
  }
  try {
    learn::CheckClusters(f.clusters, static_cast<size_t>(f.n));
  } catch (const std::invalid_argument& e) {
    Bad(file, "clusters", std::string("do not cover its n = ") + std::to_string(f.n) + " instructions: " + e.what());
  }
  // A partial score names the split's instructions it holds; every other file holds 0..n-1.
  if (j.contains("indices")) {
    const json& ix = j["indices"];
    if (!ix.is_array() || ix.size() != static_cast<size_t>(f.n)) Bad(file, "indices", "is not an array of n = " + std::to_string(f.n) + " indices");
    for (const auto& i : ix) {
      if (!i.is_number_integer() || i.get<int64_t>() < 0) Bad(file, "indices", "holds " + i.dump(-1, ' ', false, nlohmann::json::error_handler_t::replace) + ", not an index");
      f.indices.push_back(i.get<int64_t>());
    }
  } else {
    for (int64_t i = 0; i < f.n; ++i) f.indices.push_back(i);
  }
  const json& rows = Field(file, j, "", "rows");
  if (!rows.is_array() || rows.empty()) Bad(file, "rows", "is not a non-empty array");
  for (size_t r = 0; r < rows.size(); ++r) {
    const std::string at = "rows[" + std::to_string(r) + "]";
    ErrorFile::Row row;
    const json& model = Field(file, rows[r], at, "model");
    if (!model.is_string()) Bad(file, at + ".model", "is not a string");
    row.model = model.get<std::string>();
    if (rows[r].contains("dir")) {
      if (!rows[r]["dir"].is_string()) Bad(file, at + ".dir", "is not a string");
      row.dir = rows[r]["dir"].get<std::string>();
    }
    for (const char* q : {"source", "target", "placement"}) {
      if (std::string(q) == "placement" && !rows[r].contains(q)) continue;  // (no physics)
      const std::string side_at = at + "." + q;
      const json& side = Field(file, rows[r], at, q);
      const json& errors = Field(file, side, side_at, "errors");
      if (!errors.is_array() || errors.size() != static_cast<size_t>(f.n))
        Bad(file, side_at + ".errors", "is not an array of n = " + std::to_string(f.n) + " errors (" +
                                           (errors.is_array() ? std::to_string(errors.size()) + " given" : errors.type_name()) + ")");
      std::vector<double>& v = std::string(q) == "source" ? row.source : std::string(q) == "target" ? row.target : row.placement;
      for (size_t i = 0; i < errors.size(); ++i) {
        if (!errors[i].is_number() || !std::isfinite(errors[i].get<double>()) || errors[i].get<double>() < 0 ||
            errors[i].get<double>() > kMaxErrorBlocks)
          Bad(file, side_at + ".errors[" + std::to_string(i) + "]",
              "is not a distance (finite, 0 to 1e6 block lengths): " + errors[i].dump(-1, ' ', false, nlohmann::json::error_handler_t::replace));
        v.push_back(errors[i].get<double>());
      }
      // The stated figures must be those of the errors (a file edited by hand, or mixed up).
      const learn::ErrorSummary s = learn::Summarize(v);
      for (const auto& [key, value] : {std::pair<const char*, double>{"median", s.median}, {"mean", s.mean}}) {
        const json& stated = Field(file, side, side_at, key);
        if (!stated.is_number() || std::abs(stated.get<double>() - value) > 1e-9 * std::max(1.0, std::abs(value)))
          Bad(file, side_at + "." + key, stated.dump(-1, ' ', false, nlohmann::json::error_handler_t::replace) + " is not the " + key + " of its errors (" + std::to_string(value) + ")");
      }
    }
    for (const char* q : {"success", "right_block"})
      if (rows[r].contains(q)) ReadRate(file, rows[r][q], at + "." + q, f.n, std::string(q) == "success" ? &row.success : &row.right_block);
    f.rows.push_back(std::move(row));
  }
  return f;
}

void CheckSameInstructions(const ErrorFile& a, const ErrorFile& b) {
  const std::string both = a.file.string() + " and " + b.file.string();
  if (a.split != b.split) throw std::runtime_error(both + " are of different splits (" + a.split + ", " + b.split + ")");
  if (a.n != b.n)
    throw std::runtime_error(both + " have different numbers of instructions (" + std::to_string(a.n) + ", " +
                             std::to_string(b.n) + ")");
  if (a.data_crc32 >= 0 && b.data_crc32 >= 0 && a.data_crc32 != b.data_crc32)
    throw std::runtime_error(both + " are of different data (data_crc32 " + std::to_string(a.data_crc32) + ", " +
                             std::to_string(b.data_crc32) + ")");
  if (a.clusters != b.clusters) throw std::runtime_error(both + " have different clusters (moves) of their instructions");
  if (a.indices != b.indices)
    throw std::runtime_error(both + " score different instructions of the split (a partial score's \"indices\")");
}

}  // namespace blocks::tools
