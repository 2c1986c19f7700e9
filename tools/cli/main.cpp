// `blocks`: the advice-blocks command-line program.
#include <malloc.h>

#include <cstdio>
#include <cstring>
#include <exception>
#include <string>

#include "blocks/learn/data.h"
#include "cli/commands.h"
#include "cli/errors.h"
#include "experiments/test_ledger.h"

namespace {

// Every command's --help, nested commands included, as one Markdown page (docs/CLI.md).
void AppendMarkdownHelp(const CLI::App& app, const std::string& path, std::string* out) {
  for (const CLI::App* sub : app.get_subcommands({})) {
    const std::string full = path + " " + sub->get_name();
    *out += "## " + full + "\n\n```\n" + sub->help(path) + "```\n\n";
    AppendMarkdownHelp(*sub, full, out);
  }
}

// A required option has no default to show: its help says REQUIRED alone.
void HideRequiredDefaults(CLI::App* app) {
  for (CLI::Option* opt : app->get_options())
    if (opt->get_required()) opt->default_str("");
  for (CLI::App* sub : app->get_subcommands({})) HideRequiredDefaults(sub);
}

}  // namespace

int main(int argc, char** argv) {
  // Keep large Eigen buffers in the heap instead of fresh mmap()s: every forward pass allocates
  // activation matrices, and page-faulting them in cost ~20% of prediction time.
  mallopt(M_MMAP_THRESHOLD, 256 << 20);
  mallopt(M_TRIM_THRESHOLD, 512 << 20);
  blocks::tools::SetCommandLine(argc, argv);  // for the test ledger
  CLI::App app{"advice-blocks: blocks-world instructions, advice, physics and rendering"};
  app.require_subcommand(1);
  // Every option's help shows its default (the references in docs/CLI.md too).
  app.option_defaults()->always_capture_default();
  // One flag for every command that reads the corpus, given before or after the command's name
  // (fallthrough: a subcommand passes what it does not know to the program).
  bool no_verify = false;
  app.add_flag("--no-verify", no_verify,
               "Do not check the corpus files against SHA256SUMS beside them (a file whose counts are not the "
               "published ones still gets a warning)");
  app.fallthrough();
  app.parse_complete_callback([&no_verify] {
    if (no_verify) blocks::learn::SetDefaultVerify(blocks::learn::Verify::kSkip);
  });
  blocks::tools::RegisterData(&app);
  blocks::tools::RegisterTrain(&app);
  blocks::tools::RegisterEval(&app);
  blocks::tools::RegisterCompare(&app);
  blocks::tools::RegisterEnsemble(&app);
  blocks::tools::RegisterBench(&app);
  blocks::tools::RegisterDemo(&app);
  blocks::tools::RegisterReplay(&app);
  blocks::tools::RegisterRender(&app);
  blocks::tools::RegisterAdvice(&app);
  blocks::tools::RegisterEpisode(&app);
  blocks::tools::RegisterInteractive(&app);
  blocks::tools::RegisterSimulate(&app);
  blocks::tools::RegisterTable(&app);
  blocks::tools::RegisterCv(&app);
  blocks::tools::RegisterTask(&app);
  blocks::tools::RegisterView(&app);
  blocks::tools::RegisterScore(&app);
  blocks::tools::RegisterServe(&app);
  HideRequiredDefaults(&app);
  app.set_version_flag("--version", "advice-blocks " BLOCKS_VERSION);
  bool markdown_help = false;  // (answered before parsing, below)
  app.add_flag("--markdown-help", markdown_help,
               "Print the whole command reference, every command's --help, as Markdown (docs/CLI.md is its output)");
  app.footer("The whole reference: docs/CLI.md (blocks --markdown-help). Exit codes: 0 done, 1 a gate or check "
             "failed where a command says so, 2 a mistake in the command line or its input (the message names "
             "it), 3 an internal error (a bug: please report it).");
  if (argc == 2 && std::strcmp(argv[1], "--markdown-help") == 0) {
    app.name("blocks");
    std::string out = "# The `blocks` command reference\n\n"
                      "Generated from the program's own help: `./build/tools/blocks --markdown-help > docs/CLI.md` "
                      "(a test fails when they differ). Any command's part of it: `blocks COMMAND --help`.\n\n"
                      "## blocks\n\n```\n" + app.help() + "```\n\n";
    AppendMarkdownHelp(app, "blocks", &out);
    std::fwrite(out.data(), 1, out.size(), stdout);
    return 0;
  }
  // CLI11 answers `blocks nosuch --help` with the top-level help and exit 0, as if nosuch were a
  // command: a first word that names no command is an error, whatever follows it.
  if (argc > 1 && argv[1][0] != '-') {
    bool known = false;
    for (const CLI::App* sub : app.get_subcommands({})) known = known || sub->get_name() == argv[1];
    if (!known) {
      std::fprintf(stderr, "blocks: error: '%s' is not a command (blocks --help lists them)\n", argv[1]);
      return 2;
    }
  }
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    // --help and --version are not errors; every bad command line exits 2, as other user errors do.
    const int code = app.exit(e);
    return code == 0 ? 0 : 2;
  } catch (const blocks::tools::ExitStatus& e) {
    return e.code;  // a command that ran to its answer (compare --fail-if-worse: worse)
  } catch (const std::exception& e) {
    return blocks::tools::ReportError(e, stderr);
  }
  return 0;
}
