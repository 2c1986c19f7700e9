// The one place a move record's JSON is written and read.
#include <algorithm>
#include <limits>
#include <type_traits>
#include <stdexcept>

#include "blocks/agent/episode.h"
#include "blocks/learn/metric.h"

namespace blocks::agent {

using nlohmann::json;

namespace {

json Point(const Eigen::Vector3d& p) { return json::array({p.x(), p.y(), p.z()}); }

json RegionJson(const learn::Region& r) {
  return {{"x_min", r.x_min}, {"x_max", r.x_max}, {"z_min", r.z_min}, {"z_max", r.z_max}};
}

// Reading with the field's path in every error.
struct Reader {
  const json& j;
  std::string path;
  const json& At(const char* key) const {
    if (!j.is_object() || !j.contains(key)) throw std::runtime_error("record: missing field '" + path + key + "'");
    return j.at(key);
  }
  Reader Sub(const char* key) const { return {At(key), path + key + "."}; }
  template <typename T>
  T Get(const char* key) const {
    // nlohmann narrows a whole number that does not fit (99999999999 as int is 1215752191, and an
    // unsigned past int64's range is -1): such a value is refused as written.
    if constexpr (std::is_integral_v<T> && !std::is_same_v<T, bool>) {
      const json& v = At(key);
      const bool fits = v.is_number_unsigned() ? v.get<uint64_t>() <= static_cast<uint64_t>(std::numeric_limits<T>::max())
                        : v.is_number_integer() ? v.get<int64_t>() >= static_cast<int64_t>(std::numeric_limits<T>::min()) &&
                                                      v.get<int64_t>() <= static_cast<int64_t>(std::numeric_limits<T>::max())
                                                : false;
      if (!fits)
        throw std::runtime_error("record: field '" + path + key + "' = " + v.dump(-1, ' ', false, json::error_handler_t::replace) +
                                 " is not a whole number in " + std::to_string(std::numeric_limits<T>::min()) + ".." +
                                 std::to_string(std::numeric_limits<T>::max()));
    }
    try {
      return At(key).get<T>();
    } catch (const json::exception&) {
      throw std::runtime_error("record: field '" + path + key + "' has the wrong type (" + At(key).dump(-1, ' ', false, nlohmann::json::error_handler_t::replace) + ")");
    }
  }
  Eigen::Vector3d Point(const char* key) const {
    const json& a = At(key);
    if (!a.is_array() || a.size() != 3 || !a[0].is_number() || !a[1].is_number() || !a[2].is_number())
      throw std::runtime_error("record: field '" + path + key + "' is not [x, y, z]");
    return {a[0].get<double>(), a[1].get<double>(), a[2].get<double>()};
  }
  bool Has(const char* key) const { return j.is_object() && j.contains(key) && !j.at(key).is_null(); }
};

learn::Region ReadRegion(const Reader& r) {
  learn::Region g;
  g.x_min = r.Get<double>("x_min");
  g.x_max = r.Get<double>("x_max");
  g.z_min = r.Get<double>("z_min");
  g.z_max = r.Get<double>("z_max");
  return g;
}

json CoordinateJson(const CoordinateRecord& c) {
  json steps = json::array();
  for (const auto& s : c.advice) {
    json a = {{"text", s.text},         {"kind", AdviceKindName(s.kind)}, {"origin", AdviceOriginName(s.origin)},
              {"network", Point(s.network)}, {"point", Point(s.point)},  {"followed", s.followed},
              {"moved", s.moved}};
    if (s.named_region) {
      a["named_region"] = json::array();
      for (const auto& r : s.named_region->parts) a["named_region"].push_back(RegionJson(r));
    }
    steps.push_back(std::move(a));
  }
  return {{"unadvised", Point(c.unadvised)}, {"advice", steps}, {"prediction", Point(c.prediction)}};
}

CoordinateRecord ReadCoordinate(const Reader& r) {
  CoordinateRecord c;
  c.unadvised = r.Point("unadvised");
  c.prediction = r.Point("prediction");
  const json& steps = r.At("advice");
  if (!steps.is_array()) throw std::runtime_error("record: field '" + r.path + "advice' is not a list");
  for (size_t i = 0; i < steps.size(); ++i) {
    const Reader s{steps[i], r.path + "advice[" + std::to_string(i) + "]."};
    CoordinateRecord::Step st;
    st.text = s.Get<std::string>("text");
    try {
      st.kind = ParseAdviceKind(s.Get<std::string>("kind"));
      st.origin = ParseAdviceOrigin(s.Get<std::string>("origin"));
    } catch (const std::invalid_argument& e) {
      throw std::runtime_error("record: " + s.path + ": " + e.what());
    }
    if (s.Has("named_region")) {
      const json& parts = s.At("named_region");
      if (!parts.is_array()) throw std::runtime_error("record: field '" + s.path + "named_region' is not a list");
      st.named_region = learn::RegionSet{};
      for (size_t k = 0; k < parts.size(); ++k)
        st.named_region->parts.push_back(ReadRegion(Reader{parts[k], s.path + "named_region[" + std::to_string(k) + "]."}));
    }
    st.network = s.Point("network");
    st.point = s.Point("point");
    st.followed = s.Get<bool>("followed");
    st.moved = s.Get<bool>("moved");
    c.advice.push_back(std::move(st));
  }
  return c;
}

}  // namespace

std::optional<learn::RegionSet> CoordinateRecord::AdvisedRegion() const {
  std::optional<learn::RegionSet> r;
  for (const auto& s : advice)
    if (s.kind == AdviceKind::kRestrictive) r = s.named_region;
  return r;
}

double MoveRecord::ModelError(learn::Quantity q) const {
  BLOCKS_CHECK(gold.has_value(), "model error without a gold move");
  return learn::BlockDistance(of(q).prediction, q == learn::Quantity::kSource ? gold->source : gold->target);
}

double MoveRecord::PlacementErrorVsGold() const {
  BLOCKS_CHECK(gold.has_value(), "placement error without a gold move");
  return learn::BlockDistance(physics.rest, gold->target);
}

double MoveRecord::PlacementErrorVsPrediction() const { return learn::BlockDistance(physics.rest, target.prediction); }

std::optional<bool> MoveRecord::RestInAdvisedRegion() const {
  const auto region = target.AdvisedRegion();
  if (!region) return std::nullopt;
  return InsideOnTable(*region, physics.rest);
}

json ToJson(const MoveRecord& r) {
  json j = {{"name", r.name},
            {"index", r.index},
            {"task", r.task},
            {"move", r.move},
            {"instruction", r.instruction},
            {"models", r.models},
            {"protocol", ProtocolName(r.protocol)},
            {"source", CoordinateJson(r.source)},
            {"target", CoordinateJson(r.target)}};
  if (r.gold) {
    j["gold"] = {{"source", Point(r.gold->source)}, {"target", Point(r.gold->target)}, {"block", r.gold->block}};
    j["model_error"] = {{"source", r.ModelError(learn::Quantity::kSource)}, {"target", r.ModelError(learn::Quantity::kTarget)}};
  }
  const PhysicsRecord& p = r.physics;
  j["physics"] = {{"grasped_block", p.grasped_block},
                  {"placement", Point(p.placement)},
                  {"placed_in_advised_region", p.placed_in_advised_region},
                  {"placement_found", p.placement_found},
                  {"rest_position", Point(p.rest)},
                  {"target_clamped", p.target_clamped},
                  {"max_other_displacement", p.max_other_displacement},
                  {"fallen", p.fallen},
                  {"settled", p.settled},
                  {"sim_seconds", p.sim_seconds},
                  {"wall_seconds", p.wall_seconds},
                  {"placement_error_vs_prediction", r.PlacementErrorVsPrediction()}};
  if (p.tilted) {
    j["physics"]["tilted"] = *p.tilted;
    j["physics"]["on_two_supports"] = p.on_two_supports.value_or(0);
    j["physics"]["unsteady_blocks"] = p.unsteady_blocks;
  }
  if (r.gold) {
    j["physics"]["placement_error_vs_gold"] = r.PlacementErrorVsGold();
    // success.h's definitions, derived (not read back): the view, Env's info and a study read them.
    j["physics"]["right_block"] = RightBlock(r);
    j["physics"]["success"] = Succeeded(r);
  }
  if (const auto in = r.RestInAdvisedRegion()) j["physics"]["rest_in_advised_region"] = *in;
  j["images"] = r.images;
  return j;
}

MoveRecord MoveRecordFromJson(const json& j) {
  const Reader r{j, ""};
  MoveRecord m;
  m.name = r.Get<std::string>("name");
  m.index = r.Get<int>("index");
  m.task = r.Get<std::string>("task");
  m.move = r.Get<int>("move");
  m.instruction = r.Get<std::string>("instruction");
  m.models = r.Get<std::string>("models");
  try {
    m.protocol = ParseProtocol(r.Get<std::string>("protocol"));
  } catch (const std::invalid_argument& e) {
    throw std::runtime_error(std::string("record: ") + e.what());
  }
  m.source = ReadCoordinate(r.Sub("source"));
  m.target = ReadCoordinate(r.Sub("target"));
  if (r.Has("gold")) {
    const Reader g = r.Sub("gold");
    m.gold = GoldMove{g.Point("source"), g.Point("target"), g.Get<int>("block")};
  }
  const Reader p = r.Sub("physics");
  m.physics.grasped_block = p.Get<int>("grasped_block");
  m.physics.placement = p.Point("placement");
  m.physics.placed_in_advised_region = p.Get<bool>("placed_in_advised_region");
  m.physics.placement_found = p.Get<bool>("placement_found");
  m.physics.rest = p.Point("rest_position");
  m.physics.target_clamped = p.Get<bool>("target_clamped");
  m.physics.max_other_displacement = p.Get<double>("max_other_displacement");
  m.physics.fallen = p.Get<int>("fallen");
  if (p.Has("tilted")) {  // (records from before these fields have none)
    m.physics.tilted = p.Get<int>("tilted");
    m.physics.on_two_supports = p.Get<int>("on_two_supports");
    m.physics.unsteady_blocks = p.Get<std::vector<int>>("unsteady_blocks");
  }
  m.physics.settled = p.Get<bool>("settled");
  m.physics.sim_seconds = p.Get<double>("sim_seconds");
  m.physics.wall_seconds = p.Get<double>("wall_seconds");
  m.images = r.Get<std::vector<std::string>>("images");
  return m;
}

RunSummary Summarize(const std::vector<MoveRecord>& records) {
  if (records.empty()) throw std::invalid_argument("no episodes to summarise");
  RunSummary s;
  std::vector<double> ms, mt, pg, pp, other;
  for (const auto& e : records) {
    if (!e.gold) throw std::invalid_argument("episode '" + e.name + "' has no gold move to score");
    ms.push_back(e.ModelError(learn::Quantity::kSource));
    mt.push_back(e.ModelError(learn::Quantity::kTarget));
    pg.push_back(e.PlacementErrorVsGold());
    pp.push_back(e.PlacementErrorVsPrediction());
    other.push_back(e.physics.max_other_displacement);
    s.blocks_fallen += e.physics.fallen;
    if (e.physics.tilted) {
      s.blocks_tilted += *e.physics.tilted;
      s.blocks_on_two_supports += e.physics.on_two_supports.value_or(0);
      s.episodes_unsteady += !e.physics.unsteady_blocks.empty();
    } else {
      ++s.unsteady_not_recorded;
    }
    s.grasped_gold_block += e.physics.grasped_block == e.gold->block;
    s.targets_clamped += e.physics.target_clamped;
    if (const auto in = e.RestInAdvisedRegion()) {
      ++s.target_advice_given;
      s.rest_in_advised_region += *in;
    }
  }
  s.episodes = static_cast<int>(records.size());
  s.model_source = learn::Summarize(ms);
  s.model_target = learn::Summarize(mt);
  s.placement_vs_gold = learn::Summarize(pg);
  s.placement_vs_prediction = learn::Summarize(pp);
  s.max_other_displacement = learn::Summarize(other);
  // The rates' intervals resample moves, which are consecutive records in index order.
  std::vector<MoveRecord> ordered = records;
  std::stable_sort(ordered.begin(), ordered.end(), [](const MoveRecord& a, const MoveRecord& b) { return a.index < b.index; });
  const learn::Clusters clusters = MoveClustersOf(ordered);
  s.success = EstimateRate(SuccessPoints(ordered), clusters);
  s.right_block = EstimateRate(RightBlockPoints(ordered), clusters);
  return s;
}

json ToJson(const RunSummary& s) {
  auto summ = [](const learn::ErrorSummary& e) { return json{{"median", e.median}, {"mean", e.mean}}; };
  return {{"episodes", s.episodes},
          {"model_error", {{"source", summ(s.model_source)}, {"target", summ(s.model_target)}}},
          {"placement_error_vs_gold", summ(s.placement_vs_gold)},
          {"placement_error_vs_prediction", summ(s.placement_vs_prediction)},
          {"max_other_displacement", summ(s.max_other_displacement)},
          {"blocks_fallen", s.blocks_fallen},
          {"blocks_tilted", s.blocks_tilted},
          {"blocks_on_two_supports", s.blocks_on_two_supports},
          {"episodes_with_unsteady_blocks", s.episodes_unsteady},
          {"episodes_without_unsteady_record", s.unsteady_not_recorded},
          {"grasped_gold_block", s.grasped_gold_block},
          {"targets_clamped", s.targets_clamped},
          {"target_advice_given", s.target_advice_given},
          {"rest_in_advised_region", s.rest_in_advised_region},
          {"success", RateJson(s.success)},
          {"right_block", RateJson(s.right_block)}};
}

json RateJson(const RateEstimate& r) {
  return {{"count", r.count}, {"n", r.n}, {"rate_percent", r.percent}, {"ci95", json::array({r.ci95.lo, r.ci95.hi})}};
}

}  // namespace blocks::agent
