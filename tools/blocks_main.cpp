// `blocks`: the advice-blocks command-line program.
#include <cstdio>
#include <exception>

#include "commands.h"

int main(int argc, char** argv) {
  CLI::App app{"advice-blocks: blocks-world instructions, advice, physics and rendering"};
  app.require_subcommand(1);
  blocks::tools::RegisterData(&app);
  blocks::tools::RegisterTrain(&app);
  blocks::tools::RegisterEval(&app);
  blocks::tools::RegisterBench(&app);
  blocks::tools::RegisterDemo(&app);
  blocks::tools::RegisterReplay(&app);
  blocks::tools::RegisterRender(&app);
  blocks::tools::RegisterAdvice(&app);
  blocks::tools::RegisterEpisode(&app);
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    return app.exit(e);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "blocks: error: %s\n", e.what());
    return 2;
  }
  return 0;
}
