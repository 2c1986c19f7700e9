// `blocks ensemble --out DIR --members D1 D2 ...`: one model folder of several trained no-advice
// pairs (seeds of `train auto`, say), which every command taking --models then runs as one model.
#include <cstdio>
#include <memory>

#include "blocks/agent/ensemble.h"
#include "cli/commands.h"

namespace blocks::tools {

namespace {

struct EnsembleOptions {
  std::string out;
  std::vector<std::string> members;
  std::string readout = "median";
  std::string name;
};

void RunEnsemble(const EnsembleOptions& o) {
  std::vector<std::filesystem::path> members(o.members.begin(), o.members.end());
  const agent::EnsembleSpec spec = agent::WriteEnsemble(o.out, members, learn::ParseEnsembleReadout(o.readout), o.name);
  std::printf("wrote %s: %s, %zu members read by the %s\n", o.out.c_str(), spec.name.c_str(), spec.members.size(),
              spec.readout == learn::EnsembleReadout::kMedian ? "geometric median of their pooled mixtures"
                                                              : "mean of their pooled mixtures");
}

}  // namespace

void RegisterEnsemble(CLI::App* app) {
  auto* cmd = app->add_subcommand("ensemble",
                                  "One model folder of several trained pairs that take no advice (e.g. seeds of train auto): "
                                  "their mixtures pooled, read by their geometric median");
  auto o = std::make_shared<EnsembleOptions>();
  cmd->add_option("--out", o->out, "The ensemble's folder (must not exist)")->required();
  cmd->add_option("--members", o->members, "Model folders of finished pairs (at least 2), e.g. runs/auto-seed{1..5}")
      ->required()
      ->expected(2, 64)
      ->check(CLI::ExistingDirectory);
  cmd->add_option("--readout", o->readout,
                  "median: the geometric median of the pooled mixture (the point of least expected distance); mean: its mean")
      ->capture_default_str()
      ->check(CLI::IsMember({"median", "mean"}));
  cmd->add_option("--name", o->name, "Row label (default: the first member's name and xK, e.g. 'auto x5')");
  cmd->callback([o] { RunEnsemble(*o); });
}

}  // namespace blocks::tools
