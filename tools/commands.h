// The `blocks` program's subcommands. Each Register* adds its subcommand to the app; the handler
// runs from the callback and throws on user error (main prints the message and exits 2).
#pragma once

#include <CLI/CLI.hpp>

namespace blocks::tools {

void RegisterData(CLI::App* app);
void RegisterTrain(CLI::App* app);
void RegisterEval(CLI::App* app);
void RegisterBench(CLI::App* app);
void RegisterDemo(CLI::App* app);
void RegisterReplay(CLI::App* app);
void RegisterRender(CLI::App* app);
void RegisterAdvice(CLI::App* app);
void RegisterEpisode(CLI::App* app);
void RegisterInteractive(CLI::App* app);
void RegisterSimulate(CLI::App* app);
void RegisterTable(CLI::App* app);
void RegisterTask(CLI::App* app);
void RegisterView(CLI::App* app);
void RegisterBenchRender(CLI::App* bench);  // adds `bench render` to the bench command

}  // namespace blocks::tools
