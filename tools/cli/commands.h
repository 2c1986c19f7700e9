// The `blocks` program's subcommands. Each Register* adds its subcommand to the app; the handler
// runs from the callback and throws on user error (main prints the message and exits 2).
#pragma once

#include <CLI/CLI.hpp>

#include <cmath>
#include <cstdio>
#include <string>

#include "blocks/agent/models.h"

namespace blocks::tools {

// Number checks with a plain message (CLI11's own PositiveNumber says "Value 0 not in range
// 0.000000 to 1.797...e+308"). Every one refuses NaN and infinities: CLI11's Range compares with < and >,
// which NaN passes.
// The whole text as a finite number, or an error message.
inline std::string ParseFinite(const std::string& text, double* v) {
  size_t used = 0;
  try {
    *v = std::stod(text, &used);
  } catch (const std::exception&) {
    used = 0;
  }
  if (used == 0 || used != text.size() || !std::isfinite(*v)) return "'" + text + "' is not a finite number";
  return {};
}
inline CLI::Validator NumberAtLeast(double lowest, bool strictly, const char* what) {
  return CLI::Validator(
      [=](std::string& text) -> std::string {
        double v = 0;
        if (auto error = ParseFinite(text, &v); !error.empty()) return error;
        return (strictly ? v > lowest : v >= lowest) ? std::string() : text + " is not " + what;
      },
      what);
}
// A name that may not be empty (`--step NAME`: an empty one, from a driver's unset variable, must not
// read as no --step at all, which would train the whole job on one machine).
inline CLI::Validator NonEmptyName() {
  return CLI::Validator([](std::string& text) -> std::string { return text.empty() ? "an empty name" : ""; }, "NAME");
}
inline CLI::Validator PositiveNumber() { return NumberAtLeast(0, true, "a positive number"); }
inline CLI::Validator NonNegativeNumber() { return NumberAtLeast(0, false, "a number >= 0"); }
// A finite number in [lowest, highest], or (lowest, highest] when low_open; for floating-point options
// in place of CLI::Range. The message names the range: "--lr: 5 is not in (0, 1]".
inline CLI::Validator FiniteRange(double lowest, double highest, bool low_open = false) {
  char range[80];
  std::snprintf(range, sizeof range, "%s%g, %g]", low_open ? "(" : "[", lowest, highest);
  const std::string what = std::string("in ") + range;
  return CLI::Validator(
      [=](std::string& text) -> std::string {
        double v = 0;
        if (auto error = ParseFinite(text, &v); !error.empty()) return error;
        const bool in = (low_open ? v > lowest : v >= lowest) && v <= highest;
        return in ? std::string() : text + " is not " + what;
      },
      "NUMBER " + what);
}
// An option holding a bool, given as "true" or "false" (CLI11 alone would take any number, "--mirror 2"
// as true); its help says so and shows the default.
inline CLI::Option* AddTrueOrFalse(CLI::App* app, const std::string& name, bool* value, const std::string& help) {
  return app->add_option(name, *value, help + ": true or false")
      ->default_str(*value ? "true" : "false")
      ->check(CLI::IsMember({"true", "false"}));
}

// --allow-unfinished, on every command that loads models (agent::LoadOptions::allow_unfinished).
inline CLI::Option* AddAllowUnfinished(CLI::App* cmd, bool* allow) {
  return cmd->add_flag("--allow-unfinished", *allow,
                       "Use models whose training did not finish (killed or interrupted; by default refused, naming the "
                       "model and its epochs done), with a warning");
}

// After loading with --allow-unfinished: a warning on stderr naming what did not finish (nothing
// when everything did).
inline void WarnIfUnfinished(const agent::ModelSet& models) {
  if (!models.unfinished().empty())
    std::fprintf(stderr, "blocks: warning: %s; using the models as they are (--allow-unfinished)\n", models.unfinished().c_str());
}

void RegisterData(CLI::App* app);
void RegisterTrain(CLI::App* app);
void RegisterEval(CLI::App* app);
void RegisterCompare(CLI::App* app);
void RegisterEnsemble(CLI::App* app);
void RegisterBench(CLI::App* app);
void RegisterDemo(CLI::App* app);
void RegisterReplay(CLI::App* app);
void RegisterRender(CLI::App* app);
void RegisterAdvice(CLI::App* app);
void RegisterEpisode(CLI::App* app);
void RegisterInteractive(CLI::App* app);
void RegisterSimulate(CLI::App* app);
void RegisterTable(CLI::App* app);
void RegisterCv(CLI::App* app);
void RegisterTask(CLI::App* app);
void RegisterView(CLI::App* app);
void RegisterScore(CLI::App* app);
void RegisterServe(CLI::App* app);
void RegisterBenchRender(CLI::App* bench);  // adds `bench render` to the bench command

}  // namespace blocks::tools
