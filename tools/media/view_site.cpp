#include "media/view_site.h"

#include <algorithm>
#include <fstream>
#include <map>
#include <mutex>
#include <optional>
#include <set>
#include <sstream>
#include <stdexcept>

#include <nlohmann/json.hpp>

#include "blocks/agent/success.h"
#include "blocks/agent/episode.h"
#include "blocks/learn/json_strict.h"
#include "blocks/learn/bootstrap.h"
#include "blocks/learn/model_io.h"
#include "blocks/render/renderer.h"
#include "common/files.h"
#include "common/util.h"
#include "media/view_assets.h"

namespace blocks::tools {

namespace fs = std::filesystem;
using nlohmann::json;

namespace {

// One row of the page: an episode (simulate, episode, demo) or a move (task, whole tasks).
struct Entry {
  std::string title;  // "test 12", "task 3, set 2, move 4"
  std::string kind;   // "episode" or "move"
  int index = -1;     // the example's index in its split
  std::string task;
  int move = -1;  // 0-based
  int instruction_set = -1;
  std::string models, protocol, instruction;
  json advice = json::array();  // [{"about": "target", "text": ...}]
  std::optional<double> source_error, target_error, placement_error, drift_max;  // block lengths
  // agent/success.h, as 100 or 0 points (a record with gold): the folder's rates resample them as errors.
  std::optional<double> success, right_block;
  int fallen = 0;
  std::optional<int> tilted;  // blocks left tilted, when the record says
  std::vector<std::string> images;  // links (relative to the viewed folder): the full sheet(s)
  std::string animation;            // link or ""
  std::string thumb_source;         // link of the image the thumbnail is made of, or ""
  std::string thumb;                // link of the thumbnail, filled once written
  std::string record_file;          // link of the file holding the record, or ""
  std::string record_where;         // "episodes.jsonl line 12", for the record's heading
  json record;
  std::string cluster;  // entries with one key are resampled together (a move's instructions)
};

struct Folder {
  std::string kind;
  json meta = json::object();  // models, split, protocol, ... as the folder's files say
  std::vector<Entry> entries;
  std::vector<std::string> notes;
};

std::string ReadText(const fs::path& file) {
  std::ifstream in(file, std::ios::binary);
  if (!in) throw std::runtime_error(file.string() + ": cannot read");
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

json ReadJson(const fs::path& file) {
  try {
    return learn::ParseJsonStrict(ReadText(file));
  } catch (const std::exception& e) {
    throw std::runtime_error(file.string() + ": not JSON: " + e.what());
  }
}

std::string Text(const json& j, const char* key) {
  return j.is_object() && j.contains(key) && j[key].is_string() ? j[key].get<std::string>() : std::string();
}

// The last part of a model directory's path ("out/models/demo-m5" -> "demo-m5").
std::string ModelsName(const std::string& dir) {
  if (dir.empty()) return "gold";
  fs::path p = fs::path(dir).lexically_normal();
  if (p.filename().empty()) p = p.parent_path();
  return p.filename().string();
}

// A file of the page, as a link relative to `root`: the recorded path when it lies inside root
// (records name images by the path the run was given), else `sub`/`fallback` when that exists;
// "" for none (a merged folder without its shards' images, a run without --images).
std::string Link(const fs::path& root, const fs::path& sub, const std::string& recorded, const std::string& fallback) {
  std::error_code ec;
  const fs::path base = fs::weakly_canonical(root, ec);
  if (!recorded.empty()) {
    const fs::path p = fs::weakly_canonical(recorded, ec);
    if (!ec) {
      const fs::path rel = p.lexically_relative(base);
      if (!rel.empty() && *rel.begin() != ".." && fs::is_regular_file(p)) return rel.generic_string();
    }
  }
  if (!fallback.empty() && fs::is_regular_file(root / sub / fallback)) return (sub / fallback).lexically_normal().generic_string();
  return "";
}

bool EndsWith(const std::string& s, const std::string& tail) {
  return s.size() >= tail.size() && s.compare(s.size() - tail.size(), tail.size(), tail) == 0;
}

// A record's physics says how many blocks were left tilted (a count, or true / false), when it does.
std::optional<int> Tilted(const json& record) {
  for (const json* j : {&record, record.contains("physics") ? &record["physics"] : nullptr}) {
    if (j == nullptr || !j->is_object() || !j->contains("tilted")) continue;
    const json& t = (*j)["tilted"];
    if (t.is_boolean()) return t.get<bool>() ? 1 : 0;
    if (t.is_number_integer()) return t.get<int>();
    if (t.is_array()) return static_cast<int>(t.size());
  }
  return std::nullopt;
}

// The fields every episode-like record gives (a MoveRecord and its JSON).
void FillFromRecord(Entry* e, const agent::MoveRecord& r, const json& raw) {
  e->index = r.index;
  e->task = r.task;
  e->move = r.move;
  e->instruction = r.instruction;
  e->models = ModelsName(r.models);
  e->protocol = agent::ProtocolName(r.protocol);
  for (const auto q : learn::kQuantities)
    for (const auto& s : r.of(q).advice) e->advice.push_back({{"about", learn::QuantityName(q)}, {"text", s.text}});
  if (r.gold) {
    e->source_error = r.ModelError(learn::Quantity::kSource);
    e->target_error = r.ModelError(learn::Quantity::kTarget);
    e->placement_error = r.PlacementErrorVsGold();
    e->success = agent::Succeeded(r) ? 100.0 : 0.0;
    e->right_block = agent::RightBlock(r) ? 100.0 : 0.0;
  }
  e->fallen = r.physics.fallen;
  e->tilted = Tilted(raw);
  e->record = raw;
  e->cluster = r.task.empty() ? "#" + std::to_string(r.index) : r.task + "/" + std::to_string(r.move);
}

// The recorded image whose file name starts with `stem` and ends with `ext`.
std::string Recorded(const agent::MoveRecord& r, const std::string& stem, const std::string& ext) {
  for (const auto& i : r.images) {
    const std::string name = fs::path(i).filename().string();
    if (name.rfind(stem, 0) == 0 && EndsWith(name, ext)) return i;
  }
  return "";
}

void ReadEpisodes(const fs::path& root, Folder* f) {
  const fs::path file = root / "episodes.jsonl";
  const std::string text = ReadText(file);
  size_t pos = 0;
  int line = 0;
  while (pos < text.size()) {
    const size_t end = text.find('\n', pos);
    ++line;
    if (end == std::string::npos) {
      f->notes.push_back("episodes.jsonl ends in a torn line (line " + std::to_string(line) +
                         ", an interrupted run): not shown");
      break;
    }
    const std::string body = text.substr(pos, end - pos);
    pos = end + 1;
    if (body.find_first_not_of(" \t\r") == std::string::npos) continue;
    json raw;
    agent::MoveRecord r;
    try {
      raw = learn::ParseJsonStrict(body);
      r = agent::MoveRecordFromJson(raw);
    } catch (const std::exception& e) {
      throw std::runtime_error(file.string() + ":" + std::to_string(line) + ": not an episode record: " + e.what());
    }
    Entry e;
    e.kind = "episode";
    FillFromRecord(&e, r, raw);
    e.title = r.name.empty() ? "episode " + std::to_string(r.index) : r.name;
    const std::string n = std::to_string(r.index);
    const std::string sheet = Link(root, "", Recorded(r, "episode", ".png"), "images/episode_" + n + ".png");
    if (!sheet.empty()) e.images.push_back(sheet);
    e.animation = Link(root, "", Recorded(r, "episode", ".gif"), "images/episode_" + n + ".gif");
    e.thumb_source = sheet;
    e.record_where = "episodes.jsonl, line " + std::to_string(line);
    f->entries.push_back(std::move(e));
  }
  if (f->entries.empty()) throw std::invalid_argument(file.string() + " holds no episodes");
  // Lines are in the order episodes finished (several jobs, resumed runs): rows go by example.
  std::stable_sort(f->entries.begin(), f->entries.end(), [](const Entry& a, const Entry& b) { return a.index < b.index; });
  if (fs::exists(root / "summary.json")) {
    const json s = ReadJson(root / "summary.json");
    for (const char* k : {"models", "split", "protocol", "predictions", "partial", "merged_from"})
      if (s.contains(k)) f->meta[k] = s[k];
  } else {
    f->notes.push_back("no summary.json: the run is unfinished");
  }
  if (fs::exists(root / "run.json") && !f->meta.contains("split")) {
    const json s = ReadJson(root / "run.json");
    for (const char* k : {"models", "split", "protocol", "predictions"})
      if (s.contains(k)) f->meta[k] = s[k];
  }
  f->kind = f->meta.contains("merged_from") ? "merge" : fs::exists(root / "score.json") ? "score" : "simulate";
  if (fs::exists(root / "error_cdf.png")) f->meta["error_cdf"] = "error_cdf.png";
  if (f->meta.contains("merged_from")) {
    size_t with = 0;
    for (const auto& e : f->entries) with += !e.images.empty();
    if (with == 0) f->notes.push_back("the merged shards' images are not in this folder: rows without pictures");
  }
}

void ReadWholeTasks(const fs::path& root, Folder* f) {
  const fs::path file = root / "tasks.json";
  const json t = ReadJson(file);
  if (!t.contains("runs") || !t["runs"].is_array()) throw std::runtime_error(file.string() + ": no 'runs' list");
  const json summary = t.value("summary", json::object());
  for (const char* k : {"models", "split", "protocol"})
    if (summary.contains(k)) f->meta[k] = summary[k];
  const std::string models = ModelsName(Text(summary, "models")), protocol = Text(summary, "protocol");
  for (size_t r = 0; r < t["runs"].size(); ++r) {
    const json& run = t["runs"][r];
    const std::string where = file.string() + ": runs[" + std::to_string(r) + "]";
    if (!run.is_object() || !run.contains("moves") || !run["moves"].is_array()) throw std::runtime_error(where + ": no 'moves' list");
    for (size_t m = 0; m < run["moves"].size(); ++m) {
      const json& mv = run["moves"][m];
      const auto number = [&](const char* key) -> std::optional<double> {
        if (!mv.contains(key)) return std::nullopt;
        if (!mv[key].is_number()) throw std::runtime_error(where + ".moves[" + std::to_string(m) + "]." + key + " is not a number");
        return mv[key].get<double>();
      };
      Entry e;
      e.kind = "move";
      e.task = Text(run, "task");
      e.move = static_cast<int>(m);
      e.instruction_set = run.value("instruction_set", -1);
      e.title = "task " + e.task + ", set " + std::to_string(e.instruction_set) + ", move " + std::to_string(m + 1);
      e.models = models;
      e.protocol = protocol;
      e.source_error = number("source_error");
      e.target_error = number("target_error");
      e.placement_error = number("placement_error");
      e.drift_max = number("drift_max");
      e.fallen = static_cast<int>(number("fallen").value_or(0));
      e.tilted = Tilted(mv);
      e.record = mv;
      e.record["task"] = e.task;
      e.record["instruction_set"] = e.instruction_set;
      e.record_file = "tasks.json";
      e.record_where = "tasks.json, runs[" + std::to_string(r) + "].moves[" + std::to_string(m) + "]";
      e.cluster = e.task;  // the 9 instruction sets of a task share its boards and gold moves
      f->entries.push_back(std::move(e));
    }
  }
  f->kind = "whole-tasks";
  f->notes.push_back("tasks.json records figures, not instructions or images: `blocks task` draws one task");
}

void ReadTask(const fs::path& root, const fs::path& sub, Folder* f) {
  const fs::path file = root / sub / "task.json";
  const json t = ReadJson(file);
  if (!t.contains("moves") || !t["moves"].is_array()) throw std::runtime_error(file.string() + ": no 'moves' list");
  const auto texts = [&](const char* key) {
    std::vector<std::string> out;
    if (t.contains(key) && t[key].is_array())
      for (const auto& i : t[key]) out.push_back(i.is_string() ? i.get<std::string>() : "");
    return out;
  };
  const std::vector<std::string> images = texts("images"), animations = texts("animations");
  for (const char* k : {"models", "split", "protocol"})
    if (t.contains(k) && !f->meta.contains(k)) f->meta[k] = t[k];
  for (size_t m = 0; m < t["moves"].size(); ++m) {
    const json& mv = t["moves"][m];
    agent::MoveRecord r;
    try {
      r = agent::MoveRecordFromJson(mv.at("record"));
    } catch (const std::exception& e) {
      throw std::runtime_error(file.string() + ": moves[" + std::to_string(m) + "]: " + e.what());
    }
    Entry e;
    e.kind = "move";
    FillFromRecord(&e, r, mv);
    e.tilted = Tilted(mv["record"]);
    e.instruction_set = t.value("instruction_set", -1);
    if (Text(t, "mover") == "gold") e.models = "gold";
    e.title = (sub.empty() ? "" : sub.generic_string() + ": ") + "task " + Text(t, "task") + ", move " + std::to_string(m + 1);
    if (mv.contains("drift_max") && mv["drift_max"].is_number()) e.drift_max = mv["drift_max"].get<double>();
    char name[32];
    for (size_t k : {m, m + 1}) {
      std::snprintf(name, sizeof name, "state_%02zu.png", k);
      const std::string img = Link(root, sub, k < images.size() ? images[k] : "", name);
      if (!img.empty()) e.images.push_back(img);
    }
    std::snprintf(name, sizeof name, "move_%02zu.gif", m + 1);
    e.animation = Link(root, sub, m < animations.size() ? animations[m] : "", name);
    e.thumb_source = e.images.empty() ? "" : e.images.back();  // the board after the move
    e.record_file = (sub / "task.json").generic_string();
    e.record_where = e.record_file + ", moves[" + std::to_string(m) + "]";
    e.cluster = sub.generic_string() + "#" + std::to_string(m);  // one task: every move its own unit
    f->entries.push_back(std::move(e));
  }
}

void ReadEpisodeFolder(const fs::path& root, const fs::path& sub, Folder* f) {
  const fs::path file = root / sub / "episode.json";
  const json raw = ReadJson(file);
  agent::MoveRecord r;
  try {
    r = agent::MoveRecordFromJson(raw);
  } catch (const std::exception& e) {
    throw std::runtime_error(file.string() + ": " + e.what());
  }
  Entry e;
  e.kind = "episode";
  FillFromRecord(&e, r, raw);
  e.title = sub.empty() ? (r.name.empty() ? "episode" : r.name) : sub.generic_string();
  const std::string sheet = Link(root, sub, Recorded(r, "episode", ".png"), "episode.png");
  if (!sheet.empty()) e.images.push_back(sheet);
  e.animation = Link(root, sub, Recorded(r, "episode", ".gif"), "episode.gif");
  e.thumb_source = sheet;
  e.record_file = (sub / "episode.json").generic_string();
  e.record_where = e.record_file;
  for (const char* k : {"split", "protocol"})
    if (raw.contains(k) && !f->meta.contains(k)) f->meta[k] = raw[k];
  f->entries.push_back(std::move(e));
}

Folder ReadFolder(const fs::path& root) {
  Folder f;
  if (fs::exists(root / "episodes.jsonl")) {
    ReadEpisodes(root, &f);
  } else if (fs::exists(root / "tasks.json")) {
    ReadWholeTasks(root, &f);
  } else if (fs::exists(root / "task.json")) {
    f.kind = "task";
    ReadTask(root, "", &f);
  } else if (fs::exists(root / "episode.json")) {
    f.kind = "episode";
    ReadEpisodeFolder(root, "", &f);
  } else {
    // A folder of episode or task folders (demo's out/demo/), in name order.
    std::vector<fs::path> subs;
    for (const auto& d : fs::directory_iterator(root))
      if (d.is_directory() && (fs::exists(d.path() / "episode.json") || fs::exists(d.path() / "task.json")))
        subs.push_back(d.path().filename());
    std::sort(subs.begin(), subs.end());
    for (const auto& s : subs) {
      if (fs::exists(root / s / "episode.json"))
        ReadEpisodeFolder(root, s, &f);
      else
        ReadTask(root, s, &f);
    }
    if (subs.empty())
      throw std::invalid_argument(root.string() + ": not a folder blocks writes (no episodes.jsonl, tasks.json, task.json or "
                                  "episode.json, nor subfolders holding episode.json or task.json)");
    f.kind = "folders";
    f.meta.erase("split");
  }
  return f;
}

json IntervalJson(const learn::Interval& i) { return json::array({i.lo, i.hi}); }

// Median and mean of one error over the entries that have it, with their 95% intervals by
// resampling clusters (a move's instructions together; learn::BootstrapErrors).
json ErrorFigures(const std::vector<Entry>& entries, std::optional<double> Entry::*field) {
  std::map<std::string, std::vector<double>> by_cluster;
  std::vector<std::string> order;
  for (const auto& e : entries) {
    if (!(e.*field)) continue;
    auto [it, fresh] = by_cluster.try_emplace(e.cluster);
    if (fresh) order.push_back(e.cluster);
    it->second.push_back(*(e.*field));
  }
  if (order.empty()) return nullptr;
  std::vector<double> errors;
  learn::Clusters clusters;
  for (const auto& c : order) {
    const auto& v = by_cluster[c];
    clusters.emplace_back(static_cast<int>(errors.size()), static_cast<int>(errors.size() + v.size()));
    errors.insert(errors.end(), v.begin(), v.end());
  }
  const learn::ErrorEstimate est = learn::BootstrapErrors(errors, clusters);
  return {{"n", errors.size()}, {"units", clusters.size()}, {"median", est.point.median}, {"median_ci95", IntervalJson(est.median_ci)},
          {"mean", est.point.mean}, {"mean_ci95", IntervalJson(est.mean_ci)}};
}

json EntryJson(const Entry& e, size_t record) {
  const auto opt = [](const std::optional<double>& v) { return v ? json(*v) : json(nullptr); };
  json j = {{"title", e.title},
            {"kind", e.kind},
            {"task", e.task},
            {"move", e.move},
            {"models", e.models},
            {"protocol", e.protocol},
            {"instruction", e.instruction},
            {"advice", e.advice},
            {"advised", !e.advice.empty()},
            {"source_error", opt(e.source_error)},
            {"target_error", opt(e.target_error)},
            {"placement_error", opt(e.placement_error)},
            {"fallen", e.fallen},
            {"images", e.images},
            {"animation", e.animation},
            {"thumb", e.thumb},
            {"record", record},
            {"record_file", e.record_file},
            {"record_where", e.record_where}};
  if (e.index >= 0) j["index"] = e.index;
  if (e.instruction_set >= 0) j["instruction_set"] = e.instruction_set;
  if (e.drift_max) j["drift_max"] = *e.drift_max;
  if (e.tilted) j["tilted"] = *e.tilted;
  j["success"] = e.success ? json(*e.success > 0) : json(nullptr);
  j["right_block"] = e.right_block ? json(*e.right_block > 0) : json(nullptr);
  return j;
}

// JSON as a script's value: nlohmann's text with invalid UTF-8 replaced (an instruction typed in
// another encoding must not stop the page).
std::string Script(const std::string& global, const json& value) {
  return "window." + global + " = " + value.dump(-1, ' ', false, json::error_handler_t::replace) + ";\n";
}

// The thumbnail's name in view/thumbs/: the image's link with its separators replaced, so a
// second `view` finds it again.
std::string ThumbName(const std::string& link) {
  std::string s = link;
  for (char& c : s)
    if (c == '/' || c == '\\') c = '_';
  return s;
}

}  // namespace

ViewResult WriteView(const fs::path& dir, const ViewOptions& options) {
  if (!fs::is_directory(dir)) throw std::invalid_argument(dir.string() + ": no such folder");
  if (options.thumb_width < 16 || options.thumb_width > 1024)
    throw std::invalid_argument("thumbnail width " + std::to_string(options.thumb_width) + " is not in [16, 1024]");
  Folder f = ReadFolder(dir);
  ViewResult result;
  result.kind = f.kind;
  result.entries = f.entries.size();

  // Thumbnails: one per distinct source image, kept from an earlier run when newer than its image.
  const fs::path view_dir = dir / "view", thumbs = view_dir / "thumbs";
  MakeOutputDirectory(thumbs);
  std::vector<std::string> sources;
  for (const auto& e : f.entries)
    if (!e.thumb_source.empty()) sources.push_back(e.thumb_source);
  std::sort(sources.begin(), sources.end());
  sources.erase(std::unique(sources.begin(), sources.end()), sources.end());
  std::map<std::string, std::string> thumb_of;  // source link -> thumbnail link ("" when it failed)
  std::mutex mu;
  RunParallel(sources.size(), options.threads, [&](size_t i) {
    const std::string& src = sources[i];
    const std::string name = ThumbName(src);
    const fs::path out = thumbs / name;
    std::string link = "view/thumbs/" + name, note;
    bool kept = false;
    std::error_code out_ec, src_ec;
    const auto out_time = fs::last_write_time(out, out_ec);
    const auto src_time = fs::last_write_time(dir / src, src_ec);
    if (!out_ec && !src_ec && out_time >= src_time) {
      kept = true;
    } else {
      try {
        render::WritePng(out, render::Downscale(render::ReadPng(dir / src), options.thumb_width));
      } catch (const std::exception& e) {
        link.clear();
        note = std::string(e.what()) + ": no thumbnail";
      }
    }
    std::lock_guard<std::mutex> lock(mu);
    thumb_of[src] = link;
    if (!note.empty()) result.notes.push_back(note);
    if (!link.empty()) ++(kept ? result.thumbs_kept : result.thumbs_written);
  });
  // Thumbnails of images no longer listed (an earlier view of other runs) go.
  std::set<std::string> live;
  for (const auto& [src, link] : thumb_of)
    if (!link.empty()) live.insert(fs::path(link).filename().string());
  for (const auto& t : fs::directory_iterator(thumbs)) {
    std::error_code ec;
    if (!live.count(t.path().filename().string())) fs::remove(t.path(), ec);
  }

  json entries = json::array(), records = json::array();
  for (size_t k = 0; k < f.entries.size(); ++k) {
    Entry& e = f.entries[k];
    if (!e.thumb_source.empty()) e.thumb = thumb_of[e.thumb_source];
    entries.push_back(EntryJson(e, k));
    records.push_back(std::move(e.record));
  }
  for (const auto& n : f.notes) result.notes.push_back(n);
  bool any_tilted = false;
  int advised = 0, fallen = 0, blocks_fallen = 0, tilted = 0;
  for (const auto& e : f.entries) {
    advised += !e.advice.empty();
    fallen += e.fallen > 0;
    blocks_fallen += e.fallen;
    if (e.tilted) {
      any_tilted = true;
      tilted += *e.tilted > 0;
    }
  }
  json summary = {{"entries", f.entries.size()},
                  {"advised", advised},
                  {"fallen", fallen},
                  {"blocks_fallen", blocks_fallen},
                  {"tilted", any_tilted ? json(tilted) : json(nullptr)},
                  // What the intervals resample (Entry::cluster): a task's runs share its boards and gold moves.
                  {"unit", f.kind == "whole-tasks" ? "tasks (each with its instruction sets)" : "moves (each with its instructions)"},
                  {"source_error", ErrorFigures(f.entries, &Entry::source_error)},
                  {"target_error", ErrorFigures(f.entries, &Entry::target_error)},
                  {"placement_error", ErrorFigures(f.entries, &Entry::placement_error)},
                  // Rates in points of percentage: the "mean" and "mean_ci95" of 100 / 0 per row.
                  {"success", ErrorFigures(f.entries, &Entry::success)},
                  {"right_block", ErrorFigures(f.entries, &Entry::right_block)}};
  std::string folder_name = fs::weakly_canonical(dir).filename().string();
  const json data = {{"folder", folder_name}, {"kind", f.kind},    {"meta", f.meta},
                     {"notes", result.notes}, {"summary", summary}, {"entries", entries}};
  learn::WriteFileAtomic(view_dir / "viewer.css", std::string(kViewCss));
  learn::WriteFileAtomic(view_dir / "viewer.js", std::string(kViewJs));
  learn::WriteFileAtomic(view_dir / "records.js", Script("BLOCKS_VIEW_RECORDS", records));
  learn::WriteFileAtomic(view_dir / "data.js", Script("BLOCKS_VIEW", data));
  learn::WriteFileAtomic(dir / "index.html", std::string(kViewHtml));
  return result;
}

}  // namespace blocks::tools
