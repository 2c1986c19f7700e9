// Tables 1 and 2 assembled from a table folder's trained models (experiments/table.h trains them):
// the rows the options select, each evaluated on test over the seeds with its interval, its paired
// difference against its reference row and the published figure beside it, written as
// DIR/table1.json, DIR/table2.json and DIR/tables.md (or the selected rows' own files).
#pragma once

#include <chrono>
#include <filesystem>
#include <string>

#include "blocks/learn/data.h"
#include "experiments/table.h"

namespace blocks::tools {

// Whether the rows the options select evaluate models of `family` (a model directory prefix:
// m2, board, m4, ..., regions), directly or through what those are trained from (M6 continues M2).
bool TableNeeds(const TableOptions& options, const std::string& family);

// Evaluates the selected rows on `test`, appends the test ledger's line, then prints and writes
// the tables. `trained_seconds` and the run's `start`: for the closing line.
void AssembleTables(const TableOptions& options, const std::filesystem::path& models, const learn::Split& test,
                    double trained_seconds, std::chrono::steady_clock::time_point start);

}  // namespace blocks::tools
