// The results viewer that `blocks view DIR` writes into DIR (and `blocks serve --results DIR`
// serves): DIR/index.html, a static page (tools/media/view/: plain HTML, CSS and JavaScript, no
// framework, no network) with its data beside it in DIR/view/ — data.js (the summary and one
// entry per episode or move), records.js (every entry's JSON record, read when a record is first
// opened), thumbs/ (about 200 px wide PNGs of the images) — so the folder can be copied anywhere
// and opened from disk. Every link is relative to DIR.
//
// Folders it reads (what the program writes): a `simulate`, `merge` or `score --physics` folder
// (episodes.jsonl), `simulate --whole-tasks` (tasks.json), `task` (task.json), `episode`
// (episode.json), and a folder of such folders (`demo`'s out/demo/, one episode folder per run).
#pragma once

#include <filesystem>
#include <string>
#include <vector>

namespace blocks::tools {

struct ViewOptions {
  int thumb_width = 200;  // px
  int threads = 2;        // thumbnails are made on this many threads
};

struct ViewResult {
  std::string kind;    // "simulate", "merge", "score", "whole-tasks", "task", "episode", "folders"
  size_t entries = 0;  // rows of the page (episodes or moves)
  int thumbs_written = 0, thumbs_kept = 0;  // kept: an up-to-date thumbnail from an earlier `view`
  // What the page shows with less than it could: a missing image, an unreadable PNG, a torn last
  // line of an unfinished run (each also on the page).
  std::vector<std::string> notes;
};

// Writes the viewer into `dir`. Throws std::invalid_argument naming `dir` when it is none of the
// folders above, and std::runtime_error naming the file (and line) when a record cannot be read.
// Each file is written whole (temporary file, then rename); index.html last.
ViewResult WriteView(const std::filesystem::path& dir, const ViewOptions& options = {});

}  // namespace blocks::tools
