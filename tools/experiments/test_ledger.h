// The test ledger: every evaluation that reads the test split (`eval`, `score`, `simulate` and
// `simulate --whole-tasks` with `--split test`, `table`, `cv`, `demo`) appends one line to
// test_ledger.jsonl, so how often a recipe's test figures have been looked at is on record
// (choices made after reading them are no longer a held-out measurement). The line is appended
// before any of the run's test figures is shown or written, so a run killed midway is counted.
//
// Where: in the parent folder of each model directory the run was given (DIR/models/ for a
// table's models, so one table's models share one ledger; /runs/ for /runs/m2-seed1). A run with
// model directories in several folders writes its line to each folder's ledger.
// A line: {"time": "2026-12-16T10:20:30Z" (UTC), "command": the command line as typed (quoted),
// "models": [{"dir": absolute path, "fingerprint": agent::ModelSet::Fingerprint()}],
// "rows": [{"name", "source": {"median", "mean"}, "target": {...}} or other figures]}.
// Each line is one write() on a file opened with O_APPEND, so concurrent runs cannot tear or
// interleave lines.
#pragma once

#include <filesystem>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "blocks/learn/metric.h"

namespace blocks::tools {

inline constexpr const char* kTestLedgerName = "test_ledger.jsonl";

struct LedgerModel {
  std::filesystem::path dir;  // a model directory given to the run
  std::string fingerprint;    // agent::ModelSet::Fingerprint() of the models loaded from it
};

// The ledger a model directory's test reads go to (its parent folder's test_ledger.jsonl).
std::filesystem::path TestLedgerFile(const std::filesystem::path& model_dir);

// Appends the run's line to the ledger of every model directory in `models` (once per ledger).
// `rows`: an array of the figures shown (LedgerRow). Throws std::runtime_error naming the ledger
// that cannot be written.
void AppendTestLedger(const std::vector<LedgerModel>& models, const nlohmann::json& rows);
// {"name": name, "source": {"median", "mean"}, "target": {"median", "mean"}}.
nlohmann::json LedgerRow(const std::string& name, const learn::ErrorSummary& source, const learn::ErrorSummary& target);

// How many lines of `ledger` name a model whose fingerprint is one of `fingerprints` (a recipe's
// models, e.g. its seeds): the times its test has been read. 0 when there is no ledger; a line
// that is not a ledger line throws std::runtime_error naming the file and line.
int CountTestReads(const std::filesystem::path& ledger, const std::vector<std::string>& fingerprints);

// The command line as typed, for the ledger (set once by main).
void SetCommandLine(int argc, const char* const* argv);
const std::string& CommandLine();

}  // namespace blocks::tools
