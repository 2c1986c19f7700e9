#include "blocks/agent/predictions.h"

#include <zlib.h>

#include <cmath>
#include <fstream>
#include <sstream>
#include <stdexcept>

#include "blocks/agent/convert.h"
#include "blocks/learn/json_strict.h"

namespace blocks::agent {

namespace {

// A value as an error names it: scalars as written (cut at 60 characters), arrays and objects by
// their size -- a line may hold a megabyte of them, or nesting too deep to print.
std::string Describe(const nlohmann::json& v) {
  if (v.is_array()) return "an array of " + std::to_string(v.size()) + " values";
  if (v.is_object()) return "an object of " + std::to_string(v.size()) + " fields";
  const std::string s = v.dump(-1, ' ', false, nlohmann::json::error_handler_t::replace);
  return s.size() > 60 ? s.substr(0, 57) + "..." : s;
}

Eigen::Vector3d ReadPoint(const nlohmann::json& j, const char* key, const std::string& where) {
  const auto& v = j.at(key);
  if (!v.is_array() || v.size() != 3)
    throw std::runtime_error(where + ": \"" + key + "\" must be [x, y, z] (three numbers, metres), not " + Describe(v));
  Eigen::Vector3d p;
  for (int k = 0; k < 3; ++k) {
    // nlohmann reads NaN and Infinity as null (they are not JSON), an overflowing literal as inf.
    if (!v[static_cast<size_t>(k)].is_number())
      throw std::runtime_error(where + ": \"" + key + "\"[" + std::to_string(k) + "] is " + Describe(v[static_cast<size_t>(k)]) +
                               ", not a number (NaN and infinities are refused)");
    p(k) = v[static_cast<size_t>(k)].get<double>();
    if (!std::isfinite(p(k)) || std::abs(p(k)) > kMaxPredictionMagnitude)
      throw std::runtime_error(where + ": \"" + key + "\"[" + std::to_string(k) + "] = " + Describe(v[static_cast<size_t>(k)]) +
                               " is not a coordinate on the table (finite, within " +
                               std::to_string(static_cast<int>(kMaxPredictionMagnitude)) + " m)");
  }
  return p;
}

std::string Json3(const Eigen::Vector3d& p) { return nlohmann::json{p.x(), p.y(), p.z()}.dump(-1, ' ', false, nlohmann::json::error_handler_t::replace); }

}  // namespace

int PredictionSet::Count() const {
  int n = 0;
  for (const auto& p : by_index) n += p.has_value();
  return n;
}

std::vector<int> PredictionSet::Missing() const {
  std::vector<int> out;
  for (size_t i = 0; i < by_index.size(); ++i)
    if (!by_index[i]) out.push_back(static_cast<int>(i));
  return out;
}

PredictionSet ReadPredictions(const std::filesystem::path& file, const learn::Split& split, bool allow_partial) {
  if (std::filesystem::is_directory(file)) throw std::runtime_error(file.string() + ": is a directory, not a predictions file");
  std::ifstream in(file, std::ios::binary);
  if (!in) throw std::runtime_error(file.string() + ": cannot read the predictions file");
  std::stringstream ss;
  ss << in.rdbuf();
  return ParsePredictionsText(ss.str(), file, split, allow_partial);
}

PredictionSet ParsePredictionsText(const std::string& text, const std::filesystem::path& file, const learn::Split& split,
                                   bool allow_partial) {
  PredictionSet set;
  set.file = file;
  set.split = split.name;
  set.split_size = split.examples.size();
  set.by_index.assign(split.examples.size(), std::nullopt);
  set.checksum = static_cast<uint32_t>(
      crc32(crc32(0L, Z_NULL, 0), reinterpret_cast<const Bytef*>(text.data()), static_cast<uInt>(text.size())));
  size_t pos = 0;
  int line = 0;
  while (pos < text.size()) {
    size_t end = text.find('\n', pos);
    const bool last = end == std::string::npos;
    if (last) end = text.size();
    ++line;
    const std::string body = text.substr(pos, end - pos);
    pos = end + 1;
    const std::string where = file.string() + ":" + std::to_string(line);
    if (body.find_first_not_of(" \t\r") == std::string::npos) continue;  // blank lines carry nothing
    if (const size_t nul = body.find('\0'); nul != std::string::npos)
      throw std::runtime_error(where + ": a NUL byte at column " + std::to_string(nul + 1) + " (not text)");
    if (last)
      throw std::runtime_error(where + ": the file ends without a newline after its last line (cut short?); "
                               "every line, the last too, ends in a newline");
    nlohmann::json j;
    try {
      j = learn::ParseJsonStrict(body);
    } catch (const learn::JsonError& e) {
      throw std::runtime_error(where + ": not a JSON line: " + e.detail());
    }
    if (!j.is_object()) throw std::runtime_error(where + ": not a JSON object");
    for (const auto& [key, value] : j.items())
      if (key != "split" && key != "index" && key != "source" && key != "target" && key != "grasp")
        throw std::runtime_error(where + ": unknown field \"" + key + "\" (a line has split, index, source, target and optionally grasp)");
    for (const char* key : {"split", "index", "source", "target"})
      if (!j.contains(key)) throw std::runtime_error(where + ": no \"" + key + "\" field");
    if (!j["split"].is_string() || j["split"].get<std::string>() != split.name)
      throw std::runtime_error(where + ": a prediction for split " + Describe(j["split"]) + ", not for " + split.name);
    if (j["index"].is_number_float() && std::floor(j["index"].get<double>()) == j["index"].get<double>() &&
        (j["index"].get<double>() < 0 || j["index"].get<double>() >= static_cast<double>(split.examples.size())))
      throw std::runtime_error(where + ": index " + Describe(j["index"]) + " outside the " + split.name + " split (0.." +
                               std::to_string(split.examples.size() - 1) + ")");
    if (!j["index"].is_number_integer())
      throw std::runtime_error(where + ": \"index\" is " + Describe(j["index"]) + ", not a whole number (write it without a decimal point)");
    // (An unsigned value past int64's range read as int64 would wrap to -1: compared unsigned.)
    const bool negative = j["index"].is_number_integer() && !j["index"].is_number_unsigned() && j["index"].get<int64_t>() < 0;
    if (negative || j["index"].get<uint64_t>() >= split.examples.size())
      throw std::runtime_error(where + ": index " + Describe(j["index"]) + " outside the " + split.name + " split (0.." +
                               std::to_string(split.examples.size() - 1) + ")");
    const int64_t index = j["index"].get<int64_t>();
    auto& slot = set.by_index[static_cast<size_t>(index)];
    if (slot)
      throw std::runtime_error(where + ": index " + std::to_string(index) + " is predicted twice (first on line " +
                               std::to_string(slot->line) + ")");
    Prediction p;
    p.index = static_cast<int>(index);
    p.line = line;
    p.source = ReadPoint(j, "source", where);
    p.target = ReadPoint(j, "target", where);
    if (j.contains("grasp")) p.grasp = ReadPoint(j, "grasp", where);
    slot = p;
  }
  const std::vector<int> missing = set.Missing();
  if (!missing.empty() && !allow_partial) {
    throw std::runtime_error(file.string() + ": " + std::to_string(missing.size()) + " of " +
                             std::to_string(split.examples.size()) + " " + split.name + " instructions have no prediction (first: " +
                             FirstFew(missing) + "); predict every one, or pass --allow-partial to score those given");
  }
  if (set.Count() == 0) throw std::runtime_error(file.string() + ": no predictions");
  return set;
}

std::string FirstFew(const std::vector<int>& indices) {
  std::string s;
  for (size_t k = 0; k < indices.size() && k < 5; ++k) s += (k ? ", " : "") + std::to_string(indices[k]);
  return s + (indices.size() > 5 ? ", ..." : "");
}

std::string PredictionLine(const std::string& split, int index, const Eigen::Vector3d& source,
                           const Eigen::Vector3d& target, const std::optional<Eigen::Vector3d>& grasp) {
  // Written by hand to keep the documented field order; nlohmann prints doubles so that they read
  // back to the same bits.
  std::string s = "{\"split\": " + nlohmann::json(split).dump(-1, ' ', false, nlohmann::json::error_handler_t::replace) + ", \"index\": " + std::to_string(index) +
                  ", \"source\": " + Json3(source) + ", \"target\": " + Json3(target);
  if (grasp) s += ", \"grasp\": " + Json3(*grasp);
  return s + "}\n";
}

MovePlan PointPlan(const Eigen::Vector3d& source, const Eigen::Vector3d& target, const std::optional<Eigen::Vector3d>& grasp) {
  MovePlan p;
  p.source.about = learn::Quantity::kSource;
  p.source.unadvised.prediction = source;
  p.source.unadvised.likeliest = grasp;
  p.target.about = learn::Quantity::kTarget;
  p.target.unadvised.prediction = target;
  return p;
}

bool OffTheBoard(const Eigen::Vector3d& p) {
  return std::abs(p.x()) > learn::kMaxAbsXZ || std::abs(p.z()) > learn::kMaxAbsXZ || p.y() < 0 || p.y() > learn::kMaxHeight;
}

}  // namespace blocks::agent

namespace blocks::agent {

PredictionScore ScorePredictions(const PredictionSet& predictions, const learn::Split& split) {
  if (predictions.split != split.name || predictions.by_index.size() != split.examples.size())
    throw std::invalid_argument(predictions.file.string() + ": predictions of " + predictions.split + " (" +
                                std::to_string(predictions.by_index.size()) + " instructions) scored against " + split.name +
                                " (" + std::to_string(split.examples.size()) + ")");
  PredictionScore s;
  for (size_t i = 0; i < predictions.by_index.size(); ++i) {
    const auto& p = predictions.by_index[i];
    if (!p) continue;
    const learn::Example& ex = split.examples[i];
    s.indices.push_back(static_cast<int>(i));
    s.source_errors.push_back(learn::BlockDistance(p->source, ex.source));
    s.target_errors.push_back(learn::BlockDistance(p->target, ex.target));
    if (OffTheBoard(p->source)) s.source_off_board.push_back(static_cast<int>(i));
    if (OffTheBoard(p->target)) s.target_off_board.push_back(static_cast<int>(i));
  }
  s.source = learn::Summarize(s.source_errors);
  s.target = learn::Summarize(s.target_errors);
  return s;
}

}  // namespace blocks::agent

namespace blocks::agent {

learn::World WorldFromPoints(const std::vector<Eigen::Vector3d>& points) {
  if (points.empty() || points.size() > static_cast<size_t>(learn::kMaxBlocks))
    throw std::invalid_argument("a board has 1.." + std::to_string(learn::kMaxBlocks) + " blocks, not " +
                                std::to_string(points.size()));
  learn::World w;
  w.num_blocks = static_cast<int>(points.size());
  for (int k = 0; k < w.num_blocks; ++k) {
    const Eigen::Vector3d& p = points[static_cast<size_t>(k)];
    const bool inside = p.allFinite() && std::abs(p.x()) <= learn::kMaxAbsXZ && std::abs(p.z()) <= learn::kMaxAbsXZ &&
                        p.y() >= learn::kMinHeight && p.y() <= learn::kMaxHeight;
    if (!inside) {
      std::ostringstream os;
      os << "block " << k << " at (" << p.x() << ", " << p.y() << ", " << p.z() << ") is not on the table (|x|, |z| <= "
         << learn::kMaxAbsXZ << " m, " << learn::kMinHeight << " <= y <= " << learn::kMaxHeight << " m)";
      throw std::invalid_argument(os.str());
    }
    w.xyz.col(k) = p;
  }
  return w;
}

}  // namespace blocks::agent
