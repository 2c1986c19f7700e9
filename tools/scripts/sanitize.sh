#!/usr/bin/env bash
# The test suite under the sanitizers: every test with AddressSanitizer + UBSan
# (-DBLOCKS_SANITIZE=ON, build-asan/), and the threaded tests with ThreadSanitizer
# (-DBLOCKS_SANITIZE_THREAD=ON, build-tsan/: the LSTM engine, training on two threads, simulate
# and replay --whole-tasks with 2 jobs). Usage: tools/scripts/sanitize.sh [asan|tsan|both]   (default both). Exits non-zero on any report.
set -euo pipefail
WHICH="${1:-both}"
cd "$(dirname "$0")/../.."
export ASAN_OPTIONS=detect_leaks=1:abort_on_error=1 UBSAN_OPTIONS=print_stacktrace=1:halt_on_error=1
export LSAN_OPTIONS="suppressions=$PWD/tools/scripts/lsan.supp"  # leaks inside libOSMesa
export TSAN_OPTIONS="halt_on_error=1:second_deadlock_stack=1:suppressions=$PWD/tools/scripts/tsan.supp"  # races inside libOSMesa
if [ "$WHICH" = asan ] || [ "$WHICH" = both ]; then
  cmake -S . -B build-asan -DCMAKE_BUILD_TYPE=RelWithDebInfo -DBLOCKS_SANITIZE=ON > /dev/null
  cmake --build build-asan -j"$(nproc)"
  ctest --test-dir build-asan --output-on-failure -j"$(nproc)" --timeout 3000
fi
if [ "$WHICH" = tsan ] || [ "$WHICH" = both ]; then
  cmake -S . -B build-tsan -DCMAKE_BUILD_TYPE=RelWithDebInfo -DBLOCKS_SANITIZE_THREAD=ON > /dev/null
  # Only what the threaded tests need (a whole second build would double the time).
  cmake --build build-tsan -j"$(nproc)" --target blocks test_learn test_tools
  ctest --test-dir build-tsan --output-on-failure -j"$(nproc)" --timeout 3000 \
    -R 'LstmEngine|TrainGolden|Cli.SimulateSurvives|Cli.WholeGold|Reliability.TwoSimulate|Reliability.ASimulateKilled'
fi
