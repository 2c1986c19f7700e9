// Small helpers every room above shares: the corpus folder, printf into a string, a parallel loop.
#pragma once

#include <cstddef>
#include <filesystem>
#include <functional>
#include <string>

namespace blocks::tools {

// "--data" as given (empty = not given) resolved through learn::FindDataDir.
std::filesystem::path ResolveData(const std::string& flag);

// printf into a string: output held back until the test ledger has its line (experiments/test_ledger.h).
std::string StrPrintf(const char* format, ...) __attribute__((format(printf, 1, 2)));

// Threads for single-instruction prediction (see learn::LstmEngine): 2 where the machine has them;
// the result does not depend on it.
int InteractiveThreads();

// Calls job(i) for i in [0, n) on up to `threads` threads (the caller's among them); the first
// exception is rethrown after all finished.
void RunParallel(size_t n, int threads, const std::function<void(size_t)>& job);

}  // namespace blocks::tools
