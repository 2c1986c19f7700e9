// `blocks simulate`: every episode of a split, headless, one JSON line per episode, resumable and
// shardable; `blocks merge`: joins shards. Each writes summary.json and an error-CDF plot.

#include <algorithm>
#include <cstdio>
#include <memory>
#include <sstream>

#include "blocks/agent/episode.h"
#include "blocks/agent/evaluate.h"
#include "blocks/learn/model_io.h"
#include "common/files.h"
#include "common/util.h"
#include "experiments/test_ledger.h"
#include "experiments/episode_log.h"
#include "experiments/task_batch.h"
#include "cli/commands.h"
#include "experiments/episode_batch.h"

namespace blocks::tools {

namespace fs = std::filesystem;
using nlohmann::json;

namespace {


struct SimulateOpts {
  std::string models, split = "test", protocol = "none", out, data, shard = "0/1", regions, advisor;
  bool images = false;
  bool animate = false;
  bool no_follow = false;
  bool whole_tasks = false;
  bool allow_unfinished = false;
  int jobs = 1;
};


// "i/n" in digits only, without leading zeros or signs: one run has one spelling, so that "01/2"
// or "+1/2" cannot claim a folder as another run than "1/2" (the run's identity records it).
std::pair<int, int> ParseShard(const std::string& s) {
  const size_t slash = s.find('/');
  auto number = [&](const std::string& digits, int* v) {
    if (digits.empty() || digits.size() > 6 || digits.find_first_not_of("0123456789") != std::string::npos ||
        (digits.size() > 1 && digits[0] == '0'))
      return false;
    *v = std::stoi(digits);
    return true;
  };
  int i = -1, n = -1;
  if (slash == std::string::npos || !number(s.substr(0, slash), &i) || !number(s.substr(slash + 1), &n) || n < 1 || i >= n)
    throw std::invalid_argument("--shard '" + s + "': expected i/n with 0 <= i < n, written in digits without leading zeros (e.g. 1/2)");
  return {i, n};
}

void RunSimulate(const SimulateOpts& o) {
  const auto [shard, shards] = ParseShard(o.shard);
  agent::LoadOptions lo;
  lo.regions_dir = o.regions;
  lo.advisor_dir = o.advisor;
  lo.allow_unfinished = o.allow_unfinished;
  const agent::ModelSet models = agent::ModelSet::Load(o.models, lo);
  WarnIfUnfinished(models);
  const agent::Protocol protocol = agent::ParseProtocol(o.protocol);
  if (!agent::ProtocolFits(protocol, models.advice()))
    throw std::invalid_argument(o.models + ": --protocol " + o.protocol + " needs models trained for it (these: " +
                                learn::AdviceProtocolName(models.advice()) + ")");
  const learn::Split split = learn::LoadSplit(ResolveData(o.data), o.split);
  // The advice sources before the folder is touched: a protocol these models cannot serve is
  // refused with nothing written (M7, M8 without a ranker; M9 without squares).
  for (const auto q : learn::kQuantities) agent::MakeAdviceSource(protocol, agent::AdviceMode::kWhenWrong, 1, models.Coordinate(q));
  const agent::FollowSettings follow = agent::FollowFor(protocol, models, o.no_follow);
  EpisodeBatch batch;
  batch.out = o.out;
  batch.identity = {{"models", fs::absolute(o.models).lexically_normal().string()}, {"split", o.split},
                    {"protocol", o.protocol}, {"shard", o.shard}, {"images", o.images},
                    {"follow", follow.enabled},
                    // The run's identity: a resume must be of the same models and data.
                    {"model_fingerprints", models.Fingerprint()}, {"data_crc32", split.checksum},
                    {"split_size", split.examples.size()}};
  // Results of models whose training did not finish say so (and a resume after it finishes is another run).
  if (!models.unfinished().empty()) batch.identity["unfinished_models"] = models.unfinished();
  if (o.animate) batch.identity["animate"] = true;  // only when set: earlier runs' identities stay valid
  if (!o.regions.empty()) batch.identity["regions"] = fs::absolute(o.regions).lexically_normal().string();
  if (!o.advisor.empty()) batch.identity["advisor"] = fs::absolute(o.advisor).lexically_normal().string();
  // Plans for the whole split at once (batched), with the protocol's advice, as `eval` and `table`
  // plan it (agent::PlanPair, run seed 1).
  std::vector<const learn::Example*> exs;
  for (const auto& ex : split.examples) exs.push_back(&ex);
  agent::PairRun run;
  run.protocol = protocol;
  run.follow = follow;
  agent::PairPlans p = agent::PlanPair(models, exs, run);
  batch.plans.resize(exs.size());
  for (const auto q : learn::kQuantities)
    for (size_t i = 0; i < exs.size(); ++i) batch.plans[i].of(q) = std::move(p.of(q)[i]);
  batch.split = &split;
  for (int i = 0; i < static_cast<int>(exs.size()); ++i)
    if (i % shards == shard) batch.indices.push_back(i);
  batch.models = models.dir().string();
  batch.protocol = protocol;
  batch.images = o.images;
  batch.animate = o.animate;
  batch.jobs = o.jobs;
  // The episodes' records (and their errors) are written as they finish, so a test read goes on the
  // ledger when its episodes start, with the folder that holds its figures: a run killed midway is counted.
  if (o.split == "test")
    batch.before_running = [&] {
      AppendTestLedger({{o.models, models.Fingerprint()}},
                       json::array({{{"name", models.name() + " simulate --protocol " + o.protocol + " --shard " + o.shard},
                                     {"figures", fs::absolute(o.out).lexically_normal().string()}}}));
    };
  std::printf("simulate %s, %s, protocol %s, shard %s\n", o.models.c_str(), o.split.c_str(), o.protocol.c_str(), o.shard.c_str());
  RunEpisodeBatch(batch);
}

struct MergeOpts {
  std::vector<std::string> shards;
  std::string out;
  bool allow_partial = false;
};

// Whether `inner` is `outer` or lies inside it (both canonical).
bool Within(const fs::path& inner, const fs::path& outer) {
  const fs::path rel = inner.lexically_relative(outer);
  return !rel.empty() && *rel.begin() != "..";
}

// The shards' folders as canonical paths, sorted: what "the very same inputs" of a merge are.
std::vector<std::string> CanonicalInputs(const std::vector<fs::path>& dirs) {
  std::vector<std::string> v;
  for (const auto& d : dirs) v.push_back(d.string());
  std::sort(v.begin(), v.end());
  return v;
}

// An existing --out may be replaced only when it is an earlier merge of the same shards: anything
// else there (a run of its own, another merge, files of the user) would be lost.
void CheckMergeOutput(const fs::path& out, const std::vector<std::string>& inputs) {
  std::error_code ec;
  if (!fs::exists(out)) return;
  if (!fs::is_directory(out)) throw std::runtime_error(out.string() + " exists and is not a folder; give a new --out");
  if (fs::is_empty(out, ec)) return;
  std::vector<std::string> earlier;
  if (fs::exists(out / "run.json")) {
    const json id = ReadJsonFile(out / "run.json", "a run description");
    if (id.value("command", std::string()) != "merge")
      throw std::runtime_error(out.string() + " holds " + DescribeRun(id) + ", not a merge: merging into it would replace its "
                               "episodes; give a new --out");
    if (id.contains("merged_from_canonical") && id["merged_from_canonical"].is_array())
      for (const auto& i : id["merged_from_canonical"]) earlier.push_back(i.is_string() ? i.get<std::string>() : "");
  } else if (fs::exists(out / "summary.json")) {
    // A merge written before run.json: its summary names the shards as they were given.
    const json sum = ReadJsonFile(out / "summary.json", "a summary");
    if (!sum.contains("merged_from") || !sum["merged_from"].is_array())
      throw std::runtime_error(out.string() + " holds a run that is not a merge (summary.json without merged_from); give a new --out");
    for (const auto& i : sum["merged_from"]) earlier.push_back(i.is_string() ? fs::weakly_canonical(i.get<std::string>()).string() : "");
  } else {
    throw std::runtime_error(out.string() + " exists, is not empty and is not an earlier merge (no run.json); give a new or empty --out");
  }
  std::sort(earlier.begin(), earlier.end());
  if (earlier != inputs) {
    std::string was;
    for (const auto& e : earlier) was += (was.empty() ? "" : " ") + e;
    throw std::runtime_error(out.string() + " is a merge of other shards (" + was + "): merging these into it would replace "
                             "its episodes; give a new --out");
  }
}

void RunMerge(const MergeOpts& o) {
  // The shards and the output, however they are spelled (relative, "..", symlinks): the output
  // is never one of the shards, inside one or around one.
  std::vector<fs::path> dirs;
  for (const auto& d : o.shards) {
    if (!fs::is_directory(d)) throw std::runtime_error(d + ": no such folder (a simulate --shard output directory)");
    dirs.push_back(fs::canonical(d));
  }
  for (size_t a = 0; a < dirs.size(); ++a)
    for (size_t b = a + 1; b < dirs.size(); ++b)
      if (dirs[a] == dirs[b])
        throw std::runtime_error(o.shards[a] + " and " + o.shards[b] + " are one folder (a shard given twice)");
  fs::path out = fs::weakly_canonical(fs::absolute(o.out));
  if (out.filename().empty()) out = out.parent_path();  // "DIR/"
  for (size_t k = 0; k < dirs.size(); ++k) {
    if (Within(out, dirs[k]))
      throw std::runtime_error("--out " + o.out + " is the shard " + o.shards[k] + (out == dirs[k] ? "" : " or inside it") +
                               ": a merge never writes into its inputs; give a new --out");
    if (Within(dirs[k], out))
      throw std::runtime_error("--out " + o.out + " holds the shard " + o.shards[k] + ": a merge would replace it; give a new --out");
  }
  const std::vector<std::string> inputs = CanonicalInputs(dirs);
  // Two merges into one output would each replace the other's folder: locked beside it.
  const DirectoryLock out_lock(out.parent_path(), out.filename().string());
  CheckMergeOutput(out, inputs);
  std::map<int, agent::MoveRecord> by_index;
  std::map<int, std::string> from;  // index -> shard directory
  std::map<int, fs::path> shard_of;  // index -> its shard's folder (images)
  std::vector<std::unique_ptr<DirectoryLock>> shard_locks;  // a shard still being simulated is not read
  json meta;
  for (size_t k = 0; k < dirs.size(); ++k) {
    const std::string& d = o.shards[k];
    const fs::path run = dirs[k] / "run.json";
    if (!fs::exists(run)) throw std::runtime_error(d + ": no run.json (not a simulate output directory)");
    shard_locks.push_back(std::make_unique<DirectoryLock>(dirs[k]));
    json m = ReadJsonFile(run, "a run description");
    if (m.contains("command"))
      throw std::runtime_error(d + ": holds " + DescribeRun(m) + ", not a simulate shard");
    m.erase("shard");
    m.erase("episodes_per_s_last_run");
    if (!meta.is_null() && !SameRun(m, meta)) {
      std::string differs;
      for (const auto& [key, value] : m.items())
        if (!meta.contains(key) || meta[key] != value) differs += (differs.empty() ? "" : ", ") + key;
      for (const auto& [key, value] : meta.items())
        if (!m.contains(key)) differs += (differs.empty() ? "" : ", ") + key;
      throw std::runtime_error(d + ": a run of other models, split, data or protocol than " + o.shards[0] +
                               " (run.json differs in " + differs + ")");
    }
    if (meta.is_null()) meta = m;
    for (auto& e : ReadEpisodeLog(dirs[k] / "episodes.jsonl", false)) {
      const int i = e.index;
      if (const auto it = from.find(i); it != from.end())
        throw std::runtime_error(d + ": episode " + std::to_string(i) + " is also in " + it->second +
                                 " (a shard given twice, or two runs of one shard)");
      from[i] = d;
      shard_of[i] = dirs[k];
      by_index[i] = std::move(e);
    }
  }
  // Every episode of the split exactly once.
  const int n = meta.value("split_size", -1);
  std::vector<int> missing;
  for (int i = 0; i < n; ++i)
    if (!by_index.count(i)) missing.push_back(i);
  if (n < 0 || !missing.empty()) {
    std::string msg = n < 0 ? std::string("the shards do not say how large their split is (run.json of an older simulate)")
                            : std::to_string(missing.size()) + " of " + std::to_string(n) + " episodes are missing (first: " +
                                  std::to_string(missing.front()) + "): a shard is incomplete or was not given";
    if (!o.allow_partial) throw std::runtime_error(msg + "; finish the shards, or --allow-partial");
    std::fprintf(stderr, "blocks: warning: %s; merging %zu episodes anyway (--allow-partial)\n", msg.c_str(), by_index.size());
    meta["partial"] = true;
  }
  // The shards' images and animations come along (images/episode_N.png, .gif), so the merged
  // folder is browsed as a shard is (blocks view); the records name the merged folder's copies.
  size_t pictures = 0;
  std::vector<std::pair<fs::path, std::string>> copies;  // source file, name under images/
  for (auto& [i, e] : by_index) {
    for (auto& image : e.images) {
      const std::string name = fs::path(image).filename().string();
      fs::path source = shard_of[i] / "images" / name;
      if (!fs::exists(source)) source = image;  // (a record naming a file elsewhere)
      if (!fs::exists(source))
        throw std::runtime_error(from[i] + ": episode " + std::to_string(i) + "'s image " + image + " is missing (not in " +
                                 (shard_of[i] / "images").string() + "); re-run that shard's simulate, or merge without it");
      copies.emplace_back(source, name);
      image = (fs::path(o.out) / "images" / name).string();
      ++pictures;
    }
  }
  meta["command"] = "merge";
  meta["merged_from_canonical"] = inputs;
  WriteFolderAtomically(out, "summary.json", [&](const fs::path& tmp) {
    if (!copies.empty()) MakeOutputDirectory(tmp / "images");
    for (const auto& [source, name] : copies) {
      // A hard link where the file system allows (writers replace files by renaming, so a shard's
      // later run never changes the merged copy), else a copy.
      std::error_code ec;
      fs::create_hard_link(source, tmp / "images" / name, ec);
      if (ec) fs::copy_file(source, tmp / "images" / name);
    }
    std::string all;
    std::vector<agent::MoveRecord> eps;
    for (auto& [i, e] : by_index) {
      all += agent::ToJson(e).dump(-1, ' ', false, nlohmann::json::error_handler_t::replace) + "\n";
      eps.push_back(e);
    }
    learn::WriteFileAtomic(tmp / "episodes.jsonl", all);
    json summary_meta = meta;
    summary_meta.erase("merged_from_canonical");
    summary_meta["merged_from"] = o.shards;
    WriteSummary(tmp, eps, summary_meta, o.out);
    learn::WriteFileAtomic(tmp / "run.json", meta.dump(2, ' ', false, nlohmann::json::error_handler_t::replace) + "\n");
  });
  std::printf("merged %zu episodes from %zu shard(s) into %s (%zu image file(s))\n", by_index.size(), dirs.size(), o.out.c_str(),
              pictures);
}

}  // namespace

void RegisterSimulate(CLI::App* app) {
  auto* cmd = app->add_subcommand("simulate", "Every episode of a split through prediction and physics, headless");
  cmd->footer("summary.json holds each instruction's errors, placement error and success (the gold block at rest within 1 "
              "block length of the gold target), so that blocks compare pairs two runs (blocks compare --help).");
  auto o = std::make_shared<SimulateOpts>();
  cmd->add_option("--models", o->models, "Model directory")->required();
  cmd->add_option("--split", o->split, "dev or test")->check(CLI::IsMember({"train", "dev", "test"}));
  cmd->add_option("--protocol", o->protocol, "none; M4 or M5: a person names the gold quadrant, M6: a person says which way to move (each where the "
                  "prediction is in the wrong quadrant); M7: the region classifier's quadrant, with retry; M8: its top two; "
                  "M9: the quadrant-sized square centred at the baseline's own prediction")
      ->check(CLI::IsMember(agent::ProtocolNames()));
  cmd->add_option("--regions", o->regions, "M7, M8: directory of the region classifiers (default: the models')");
  cmd->add_option("--advisor", o->advisor, "M7-M9: a pair that takes no advice (e.g. `train auto`) self-generates the advice: its quadrant mass ranks the quadrants (M7, M8) and its prediction centres the square (M9), in place of the region classifiers and the network's own prediction");
  cmd->add_option("--out", o->out, "Output directory (resumes an interrupted run)")->required();
  cmd->add_option("--data", o->data, "Data directory");
  AddAllowUnfinished(cmd, &o->allow_unfinished);
  auto* images = cmd->add_flag("--images", o->images, "Also render images/episode_N.png");
  cmd->add_flag("--animate", o->animate, "With --images: also images/episode_N.gif, the move in physics (perspective view)")
      ->needs(images);
  cmd->add_flag("--no-follow", o->no_follow, "M5: use the network's advised predictions as they are (no FollowRestrictiveAdvice)");
  cmd->add_option("--jobs", o->jobs, "Parallel episodes")->check(CLI::Range(1, 64));
  cmd->add_option("--shard", o->shard, "i/n: run only episodes with index % n == i (for batch schedulers)");
  cmd->add_flag("--whole-tasks", o->whole_tasks,
                "Every task's moves one after another in one simulator (the board carried over), for each of the 9 "
                "instruction sets; per-move error, drift and fallen blocks (tasks.json, summary.json)")
      ->excludes("--images");
  cmd->callback([o] {
    if (!o->whole_tasks) return RunSimulate(*o);
    if (o->shard != "0/1" || !o->regions.empty() || !o->advisor.empty())
      throw std::invalid_argument("--whole-tasks takes no --shard, --regions or --advisor");
    WholeTaskOptions w;
    w.models = o->models;
    w.protocol = o->protocol;
    w.split = o->split;
    w.data = o->data;
    w.out = o->out;
    w.no_follow = o->no_follow;
    w.allow_unfinished = o->allow_unfinished;
    w.jobs = o->jobs;
    SimulateWholeTasks(w);
  });

  auto* merge = app->add_subcommand("merge", "Join the output directories of simulate shards");
  auto m = std::make_shared<MergeOpts>();
  merge->add_option("shards", m->shards, "Shard output directories")->required();
  merge->add_option("--out", m->out, "Merged output directory")->required();
  merge->add_flag("--allow-partial", m->allow_partial, "Merge even when episodes are missing (with a warning)");
  merge->callback([m] { RunMerge(*m); });
}

}  // namespace blocks::tools
