# Benchmarks live in the `blocks bench` subcommands (tools/cli/bench.cpp) so that they run on the
# same data paths as the product; see docs/RESULTS.md.
