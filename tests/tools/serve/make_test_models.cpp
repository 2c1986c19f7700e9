// Writes the tiny M5 model directory of the server's tests (tests/tools/tiny_m5.h) to DIR, for the
// tests that run the program from Python (the browser test, the SIGKILL test): a ctest fixture.
// A DIR that holds the models already is kept. Usage: make_test_models DIR
#include <unistd.h>

#include <cstdio>
#include <filesystem>
#include <system_error>

#include "tools/tiny_m5.h"

int main(int argc, char** argv) {
  namespace fs = std::filesystem;
  if (argc != 2) {
    std::fprintf(stderr, "usage: make_test_models DIR\n");
    return 2;
  }
  const fs::path dir = argv[1];
  if (fs::exists(dir / "target.blkm")) return 0;
  const fs::path tmp = dir.string() + ".tmp." + std::to_string(::getpid());
  try {
    fs::remove_all(tmp);
    blocks::testing::BuildTinyM5(tmp);
    fs::remove_all(dir);
    fs::rename(tmp, dir);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "make_test_models: %s\n", e.what());
    fs::remove_all(tmp);
    return 1;
  }
  std::printf("tiny M5 models in %s\n", dir.c_str());
  return 0;
}
