// Small helpers shared by the subcommands.
#pragma once

#include <chrono>
#include <cstdio>
#include <filesystem>
#include <functional>
#include <mutex>
#include <optional>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "blocks/agent/models.h"
#include "blocks/learn/region_classifier.h"
#include "blocks/learn/train.h"

namespace blocks::tools {

// After loading with --allow-unfinished: a warning on stderr naming what did not finish (nothing
// when everything did).
void WarnIfUnfinished(const agent::ModelSet& models);

// "--data" as given (empty = not given) resolved through learn::FindDataDir.
std::filesystem::path ResolveData(const std::string& flag);

std::string FormatDuration(double seconds);  // "1m05s"
// printf into a string: output held back until the test ledger has its line (test_ledger.h).
std::string StrPrintf(const char* format, ...) __attribute__((format(printf, 1, 2)));
// Threads for single-instruction prediction (see learn::LstmEngine): 2 where the machine has them;
// the result does not depend on it.
int InteractiveThreads();

// Creates `dir` (and parents) or throws naming it.
void MakeOutputDirectory(const std::filesystem::path& dir);

// Reads a JSON file; throws std::runtime_error naming the file ("cannot read", or "not WHAT: …").
nlohmann::json ReadJsonFile(const std::filesystem::path& file, const std::string& what);

// An exclusive lock on a directory for the object's lifetime: flock() on DIR/.lock, which holds
// the holder's pid. Throws std::runtime_error naming the directory and the holder's pid when
// another process has it. The kernel drops the lock when the process ends, even by SIGKILL.
// With `file` (a name in DIR), the lock is on that one output (DIR/FILE.lock), so two runs may
// write different files of one folder.
class DirectoryLock {
 public:
  explicit DirectoryLock(const std::filesystem::path& dir, const std::string& file = {});
  ~DirectoryLock();
  DirectoryLock(const DirectoryLock&) = delete;
  DirectoryLock& operator=(const DirectoryLock&) = delete;

 private:
  int fd_ = -1;
};

// A log of whole lines (JSON Lines) that other processes may read while it grows: the file is opened
// with O_APPEND and each line goes out in one write(), so a reader, a crash or SIGKILL sees every
// line whole or not at all (at most the last line torn by a power failure mid-write, never by a
// killed process). With `sync`, each line is flushed to the disk (fdatasync) before Append
// returns: a line acknowledged is on disk. Append is thread-safe. Throws std::runtime_error naming
// the file when it cannot be opened or written.
class LineLog {
 public:
  LineLog(const std::filesystem::path& file, bool sync);
  ~LineLog();
  LineLog(const LineLog&) = delete;
  LineLog& operator=(const LineLog&) = delete;
  void Append(std::string line);  // a '\n' is added when missing; a line must hold no other newline
  const std::filesystem::path& file() const { return file_; }

 private:
  std::filesystem::path file_;
  bool sync_;
  int fd_ = -1;
  std::mutex mu_;
};

// Writes a whole folder at once: `write` fills a temporary sibling (DIR.tmp.PID), which then
// replaces DIR (an existing DIR is moved aside to DIR.old.PID and removed), so an interrupted run
// leaves the old folder or the new one, never a mix. An existing DIR must hold `marker` (it is a
// folder of ours) or be empty; otherwise it is refused, naming it. Leftovers of killed runs
// (siblings DIR.tmp.P / DIR.old.P of processes no longer running) are removed first.
void WriteFolderAtomically(const std::filesystem::path& dir, const std::string& marker,
                           const std::function<void(const std::filesystem::path& tmp)>& write);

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

// One line per training epoch (train baseline/advice, table, demo).
// Calls job(i) for i in [0, n) on up to `threads` threads (the caller's among them); the first
// exception is rethrown after all finished.
void RunParallel(size_t n, int threads, const std::function<void(size_t)>& job);

void PrintEpoch(const learn::ProgressEvent& ev);
void PrintRegionEpoch(learn::Quantity q, const learn::RegionEpoch& e, int epochs, double eta_seconds);

// Published numbers of the paper's Table 1, for reference rows.
struct PaperRow {
  const char* id;
  const char* label;
  double source_median, source_mean, target_median, target_mean;
  const char* cited = nullptr;  // whose figures, when not the advice paper's (printed instead of "<id> (paper)")
};
const std::optional<PaperRow> FindPaperRow(const std::string& id);  // a NaN figure: not published
// "<id> (paper)" padded to `width`, then the four figures (a dash where one is not published).
std::string FormatPaperRow(const PaperRow& row, int width);

}  // namespace blocks::tools
