// `blocks view DIR`: one static HTML page (DIR/index.html) for a `simulate` or `task` output
// folder -- the error CDF at the top, a table of episodes or moves with their errors, sortable by
// any column (a few lines of plain JavaScript; no server, no framework), each row linking its
// images. Links are relative to DIR, so the folder can be copied off a server and opened anywhere.
#include <algorithm>
#include <cstdio>
#include <fstream>
#include <sstream>

#include "blocks/agent/episode.h"
#include "blocks/learn/model_io.h"
#include "cli_util.h"
#include "commands.h"
#include "episode_log.h"

namespace blocks::tools {

namespace fs = std::filesystem;
using nlohmann::json;

namespace {

std::string Escape(const std::string& s) {
  std::string o;
  for (char c : s) {
    switch (c) {
      case '&': o += "&amp;"; break;
      case '<': o += "&lt;"; break;
      case '>': o += "&gt;"; break;
      case '"': o += "&quot;"; break;
      default: o += c;
    }
  }
  return o;
}

// A file the page links, relative to DIR: the recorded path when it lies inside DIR (records
// name images by the path the run was given), else DIR/fallback when that exists; "" for none.
std::string Link(const fs::path& dir, const std::string& recorded, const std::string& fallback) {
  const fs::path base = fs::weakly_canonical(dir);
  if (!recorded.empty()) {
    const fs::path p = fs::weakly_canonical(recorded);
    const fs::path rel = p.lexically_relative(base);
    if (!rel.empty() && *rel.begin() != ".." && fs::exists(p)) return rel.generic_string();
  }
  if (!fallback.empty() && fs::exists(dir / fallback)) return fallback;
  return "";
}

// A list of strings of a task file ("" for an entry of another type; empty when absent).
std::vector<std::string> Texts(const json& j, const char* key) {
  std::vector<std::string> out;
  if (j.contains(key) && j[key].is_array())
    for (const auto& i : j[key]) out.push_back(i.is_string() ? i.get<std::string>() : "");
  return out;
}

// A move's animation: a link under the row's images (the GIF is not inlined: 720 of them would
// all play at once).
std::string AnimationLink(const std::string& gif) {
  return "<br><a class=\"anim\" href=\"" + Escape(gif) + "\">animation</a>";
}

// A string field of a summary or task file, "" when absent or of another type.
std::string Text(const json& j, const char* key) {
  return j.contains(key) && j[key].is_string() ? j[key].get<std::string>() : std::string();
}

std::string Cell(double v) {
  char b[64];
  std::snprintf(b, sizeof b, "<td data-v=\"%.6f\">%.2f</td>", v, v);
  return b;
}

struct Row {
  std::string cells;  // <td>s
};

std::string Page(const std::string& title, const std::string& header_html, const std::vector<std::string>& columns,
                 const std::vector<Row>& rows) {
  std::ostringstream h;
  h << "<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\"><title>" << Escape(title) << "</title>\n<style>\n"
    << "body{font-family:sans-serif;margin:1.5em;color:#222} table{border-collapse:collapse;font-size:13px}\n"
    << "th,td{border:1px solid #ccc;padding:3px 6px;text-align:left;vertical-align:top} th{background:#eee;cursor:pointer}\n"
    << "td[data-v]{text-align:right;font-variant-numeric:tabular-nums} img.cdf{max-width:640px;display:block}\n"
    << "img.thumb{width:160px}\n</style></head><body>\n<h1>" << Escape(title) << "</h1>\n"
    << header_html << "\n<p>Click a column header to sort (again to reverse). Errors in block lengths (0.1524 m).</p>\n"
    << "<table id=\"episodes\"><thead><tr>";
  for (const auto& c : columns) h << "<th>" << Escape(c) << "</th>";
  h << "</tr></thead>\n<tbody>\n";
  for (const auto& r : rows) h << "<tr>" << r.cells << "</tr>\n";
  h << "</tbody></table>\n<script>\n"
    << "document.querySelectorAll('#episodes th').forEach(function(th,i){th.addEventListener('click',function(){\n"
    << " var tb=document.querySelector('#episodes tbody'),rows=Array.from(tb.rows),up=th.dataset.up!=='1';th.dataset.up=up?'1':'0';\n"
    << " rows.sort(function(a,b){var x=a.cells[i],y=b.cells[i],u=x.dataset.v,v=y.dataset.v;\n"
    << "  var c=(u!==undefined&&v!==undefined)?(parseFloat(u)-parseFloat(v)):x.textContent.localeCompare(y.textContent);return up?c:-c;});\n"
    << " rows.forEach(function(r){tb.appendChild(r);});});});\n</script>\n</body></html>\n";
  return h.str();
}

std::string SimulatePage(const fs::path& dir, int* rows_out) {
  const std::vector<agent::MoveRecord> eps = ReadEpisodeLog(dir / "episodes.jsonl", false);
  if (eps.empty()) throw std::invalid_argument(dir.string() + "/episodes.jsonl holds no episodes");
  std::ostringstream head;
  if (fs::exists(dir / "summary.json")) {
    const json s = ReadJsonFile(dir / "summary.json", "JSON");
    head << "<p>" << Escape(Text(s, "models")) << ", " << Escape(Text(s, "split"))
         << ", protocol " << Escape(Text(s, "protocol")) << ": " << eps.size() << " episodes.</p>\n";
  } else {
    head << "<p>" << eps.size() << " episodes (no summary.json: the run is unfinished).</p>\n";
  }
  if (fs::exists(dir / "error_cdf.png")) head << "<img class=\"cdf\" src=\"error_cdf.png\" alt=\"error CDF\">";
  std::vector<Row> rows;
  for (const auto& e : eps) {
    std::ostringstream c;
    c << "<td data-v=\"" << e.index << "\">" << e.index << "</td><td>" << Escape(e.task) << " " << e.move << "</td><td>"
      << Escape(e.instruction) << "</td>";
    if (e.gold) {
      c << Cell(e.ModelError(learn::Quantity::kSource)) << Cell(e.ModelError(learn::Quantity::kTarget))
        << Cell(e.PlacementErrorVsGold());
    } else {
      c << "<td></td><td></td><td></td>";
    }
    std::string advice;
    for (const auto q : learn::kQuantities)
      for (const auto& s : e.of(q).advice) advice += (advice.empty() ? "" : " / ") + s.text;
    c << "<td>" << Escape(advice) << "</td><td data-v=\"" << e.physics.fallen << "\">" << e.physics.fallen << "</td><td>";
    const std::string img = Link(dir, e.images.empty() ? "" : e.images[0], "images/episode_" + std::to_string(e.index) + ".png");
    if (!img.empty()) c << "<a href=\"" << Escape(img) << "\"><img class=\"thumb\" src=\"" << Escape(img) << "\" alt=\"episode\"></a>";
    const std::string gif = Link(dir, e.images.size() > 1 ? e.images[1] : "", "images/episode_" + std::to_string(e.index) + ".gif");
    if (!gif.empty()) c << AnimationLink(gif);
    c << "</td>";
    rows.push_back({c.str()});
  }
  *rows_out = static_cast<int>(rows.size());
  return Page("simulate: " + dir.filename().string(), head.str(),
              {"#", "task move", "instruction", "source error", "target error", "placement vs gold", "advice", "fallen", "images"},
              rows);
}

std::string TaskPage(const fs::path& dir, int* rows_out) {
  const json t = ReadJsonFile(dir / "task.json", "JSON");
  if (!t.contains("moves") || !t["moves"].is_array()) throw std::runtime_error((dir / "task.json").string() + ": no 'moves' list");
  std::ostringstream head;
  head << "<p>" << Escape(Text(t, "split")) << " " << Escape(Text(t, "task")) << ", "
       << Escape(Text(t, "mover")) << ": " << t["moves"].size() << " moves, the board carried over.</p>\n";
  const std::vector<std::string> images = Texts(t, "images"), animations = Texts(t, "animations");
  std::vector<Row> rows;
  for (size_t m = 0; m < t["moves"].size(); ++m) {
    const json& mv = t["moves"][m];
    const agent::MoveRecord r = agent::MoveRecordFromJson(mv.at("record"));
    std::ostringstream c;
    c << "<td data-v=\"" << m + 1 << "\">" << m + 1 << "</td><td>" << Escape(r.instruction) << "</td>"
      << Cell(r.ModelError(learn::Quantity::kSource)) << Cell(r.ModelError(learn::Quantity::kTarget))
      << Cell(r.PlacementErrorVsGold()) << Cell(mv.contains("drift_max") && mv["drift_max"].is_number() ? mv["drift_max"].get<double>() : 0.0) << "<td>";
    char name[32];
    for (size_t k : {m, m + 1}) {
      std::snprintf(name, sizeof name, "state_%02zu.png", k);
      const std::string img = Link(dir, k < images.size() ? images[k] : "", name);
      if (!img.empty()) c << "<a href=\"" << Escape(img) << "\"><img class=\"thumb\" src=\"" << Escape(img) << "\" alt=\"state\"></a>";
    }
    std::snprintf(name, sizeof name, "move_%02zu.gif", m + 1);
    const std::string gif = Link(dir, m < animations.size() ? animations[m] : "", name);
    if (!gif.empty()) c << AnimationLink(gif);
    c << "</td>";
    rows.push_back({c.str()});
  }
  *rows_out = static_cast<int>(rows.size());
  return Page("task: " + (Text(t, "task").empty() ? dir.filename().string() : Text(t, "task")), head.str(),
              {"move", "instruction", "source error", "target error", "placement vs gold", "worst drift", "before / after"}, rows);
}

}  // namespace

void RegisterView(CLI::App* app) {
  auto* cmd = app->add_subcommand("view", "Write DIR/index.html: one static page for a simulate or task output folder");
  auto dir = std::make_shared<std::string>();
  cmd->add_option("DIR", *dir, "A simulate or task output folder")->required();
  cmd->callback([dir] {
    const fs::path d(*dir);
    if (!fs::is_directory(d)) throw std::invalid_argument(*dir + ": no such folder");
    int rows = 0;
    std::string html;
    if (fs::exists(d / "episodes.jsonl")) {
      html = SimulatePage(d, &rows);
    } else if (fs::exists(d / "task.json")) {
      html = TaskPage(d, &rows);
    } else {
      throw std::invalid_argument(*dir + ": neither a simulate folder (episodes.jsonl) nor a task folder (task.json)");
    }
    learn::WriteFileAtomic(d / "index.html", html);
    std::printf("wrote %s (%d rows)\n", (d / "index.html").c_str(), rows);
  });
}

}  // namespace blocks::tools
