// Progress for people and for log files.
#pragma once

#include <chrono>
#include <cstdio>
#include <string>

namespace blocks::tools {

std::string FormatDuration(double seconds);  // "1m05s"

// Progress through `total` items, for people and for log files: on a terminal one line redrawn in
// place; otherwise (output to a file or a pipe) a whole line at every 5% of the work or 30 s, whichever
// comes first, so a log holds one line per step. Each line has the count, the rate and the ETA.
// Not thread-safe: callers that update from several threads hold their own lock.
class ProgressLine {
 public:
  ProgressLine(std::FILE* out, std::string unit, int total);
  void Update(int done);
  // Work that is not a count of items (training: a share of the run's cost): `fraction` in [0, 1],
  // the caller's ETA (negative: unknown) and a text of what runs, shown after them.
  void Update(double fraction, double eta_seconds, const std::string& text);
  // A whole line of its own (a message between progress reports); on a terminal the redrawn line
  // is ended first, and drawn again at the next update.
  void Say(const std::string& line);
  // Ends a redrawn line (a terminal); a log's lines are already whole.
  void Finish();
  bool terminal() const { return terminal_; }

 private:
  // Whether a log line is due at this share of the work (each 5%, 30 s, or the end).
  bool LogLineDue(double fraction, std::chrono::steady_clock::time_point now) const;
  void Redraw(const std::string& line);  // terminal: the line in place, cut to the terminal's width
  std::FILE* out_;
  std::string unit_;
  int total_;
  bool terminal_;
  bool drawn_ = false;  // a redrawn line is showing
  std::chrono::steady_clock::time_point start_, last_line_;
  int last_done_ = 0;
  double last_fraction_ = -1;  // of the last log line
};

}  // namespace blocks::tools
