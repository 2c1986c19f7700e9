#include "blocks/agent/ensemble.h"

#include <unistd.h>

#include <limits>
#include <nlohmann/json.hpp>
#include <stdexcept>
#include <system_error>

#include "blocks/agent/models.h"
#include "blocks/learn/json_strict.h"
#include "blocks/learn/model_dir.h"
#include "blocks/learn/model_io.h"
#include "blocks/learn/train.h"

namespace blocks::agent {

namespace fs = std::filesystem;
using nlohmann::json;

// A dangling link counts too: the folder is then refused as a damaged ensemble, not read as a pair.
bool IsEnsembleDir(const fs::path& dir) {
  std::error_code ec;
  return fs::symlink_status(dir / kEnsembleFile, ec).type() != fs::file_type::not_found && !ec;
}

namespace {

constexpr size_t kMaxNameChars = 80;
constexpr uintmax_t kMaxSpecBytes = 1 << 20;  // 64 members take about 10 KB

// A row label: printable, one line, short (it goes into tables and JSON rows).
std::string CheckedName(const std::string& name, const std::string& where) {
  if (name.size() > kMaxNameChars)
    throw std::runtime_error(where + "the name has " + std::to_string(name.size()) + " characters (at most " +
                             std::to_string(kMaxNameChars) + ")");
  for (const char c : name)
    if (static_cast<unsigned char>(c) < 0x20 || c == 0x7f)
      throw std::runtime_error(where + "the name has a control character (a row label is one line)");
  return name;
}

}  // namespace

EnsembleSpec ReadEnsembleSpec(const fs::path& dir) {
  const fs::path file = dir / kEnsembleFile;
  auto bad = [&](const std::string& what) { return std::runtime_error(file.string() + ": " + what); };
  std::error_code ec;
  const uintmax_t bytes = fs::file_size(file, ec);
  if (ec) throw bad("cannot read it (" + ec.message() + ")");
  if (bytes > kMaxSpecBytes) throw bad(std::to_string(bytes) + " bytes (at most " + std::to_string(kMaxSpecBytes) + ")");
  const json j = learn::ReadJsonFileStrict(file.string());
  if (!j.is_object()) throw bad("not a JSON object");
  if (!j.contains("kind") || j["kind"] != "ensemble") throw bad("\"kind\" is not \"ensemble\"");
  if (!j.contains("version") || !j["version"].is_number_integer() || j["version"].get<int64_t>() != kEnsembleVersion)
    throw bad("\"version\" " + (j.contains("version") ? j["version"].dump(-1, ' ', false, nlohmann::json::error_handler_t::replace) : std::string("missing")) + " (this program reads " +
              std::to_string(kEnsembleVersion) + ")");
  EnsembleSpec spec;
  if (!j.contains("name") || !j["name"].is_string() || j["name"].get<std::string>().empty()) throw bad("\"name\" is not a non-empty string");
  spec.name = CheckedName(j["name"].get<std::string>(), file.string() + ": ");
  if (!j.contains("readout") || !j["readout"].is_string()) throw bad("\"readout\" is not a string");
  try {
    spec.readout = learn::ParseEnsembleReadout(j["readout"].get<std::string>());
  } catch (const std::invalid_argument& e) {
    throw bad(e.what());
  }
  if (!j.contains("members") || !j["members"].is_array()) throw bad("\"members\" is not an array");
  const json& members = j["members"];
  if (members.size() < 2 || members.size() > kMaxEnsembleMembers)
    throw bad(std::to_string(members.size()) + " members (2 to " + std::to_string(kMaxEnsembleMembers) + ")");
  for (size_t k = 0; k < members.size(); ++k) {
    const json& e = members[k];
    const std::string at = "members[" + std::to_string(k) + "]";
    if (!e.is_object() || !e.contains("dir") || !e["dir"].is_string()) throw bad(at + ": no \"dir\" string");
    EnsembleMember m;
    m.dir = e["dir"].get<std::string>();
    // A plain name inside the folder: an ensemble never reads outside itself.
    if (m.dir.empty() || m.dir.is_absolute() || m.dir.filename() != m.dir || m.dir == "." || m.dir == "..")
      throw bad(at + ".dir \"" + m.dir.string() + "\" is not a folder name inside " + dir.string());
    m.from = e.contains("from") && e["from"].is_string() ? e["from"].get<std::string>() : "";
    for (const char* key : {"source_fingerprint", "target_fingerprint"}) {
      if (!e.contains(key) || !e[key].is_number_unsigned() || e[key].get<uint64_t>() > std::numeric_limits<uint32_t>::max())
        throw bad(at + "." + key + " is not a 32-bit fingerprint");
      (std::string(key) == "source_fingerprint" ? m.source_fingerprint : m.target_fingerprint) = e[key].get<uint32_t>();
    }
    spec.members.push_back(std::move(m));
  }
  return spec;
}

EnsembleSpec WriteEnsemble(const fs::path& given_out, const std::vector<fs::path>& members, learn::EnsembleReadout readout,
                           const std::string& name) {
  // "runs/ens/" is "runs/ens": the temporary folder goes beside it, never inside it.
  fs::path out = given_out.lexically_normal();
  if (!out.empty() && out.filename().empty()) out = out.parent_path();
  if (out.empty() || out.filename() == "." || out.filename() == "..")
    throw std::runtime_error("--out '" + given_out.string() + "': not a folder name to create");
  if (fs::exists(fs::symlink_status(out))) throw std::runtime_error(out.string() + ": exists; remove it or choose another --out");
  CheckedName(name, "--name: ");
  if (members.size() > kMaxEnsembleMembers)
    throw std::runtime_error(std::to_string(members.size()) + " members (at most " + std::to_string(kMaxEnsembleMembers) + ")");
  // One run's folder given twice is a slip, not a weighting.
  for (size_t i = 0; i < members.size(); ++i)
    for (size_t j = 0; j < i; ++j)
      if (fs::weakly_canonical(members[i]) == fs::weakly_canonical(members[j]))
        throw std::runtime_error(members[i].string() + ": given twice as a member (members " + std::to_string(j + 1) + " and " +
                                 std::to_string(i + 1) + ")");
  // An unfinished member's copy would look finished (its checkpoints are not copied): refused here.
  for (size_t k = 0; k < members.size(); ++k) {
    if (IsEnsembleDir(members[k])) continue;  // LoadEnsemble refuses it by name
    if (!fs::exists(learn::ModelDir(members[k]).Model(learn::Quantity::kSource)) &&
        !fs::exists(learn::ModelDir(members[k]).Checkpoint(learn::Quantity::kSource)))
      throw std::runtime_error(members[k].string() + ": not a trained model folder (no source.blkm)");
    const std::string unfinished = learn::UnfinishedTraining(members[k], learn::TrainedPair::kModels);
    if (!unfinished.empty())
      throw std::runtime_error(unfinished + ": an ensemble takes finished trainings only; finish it by running the same train "
                               "command again");
  }
  // Load them as the ensemble they will be: every refusal (advice, vocabulary, mirror averaging) first.
  const ModelSet set = ModelSet::LoadEnsemble(out, members, readout, name);
  EnsembleSpec spec;
  spec.name = set.name();
  spec.readout = readout;
  const fs::path parent = out.has_parent_path() ? out.parent_path() : fs::path(".");
  const fs::path tmp = parent / ("." + out.filename().string() + ".tmp-" + std::to_string(::getpid()));
  fs::create_directories(parent);
  // A folder of this name is a killed run's (same pid, long ago): never written into.
  if (!fs::create_directory(tmp))
    throw std::runtime_error(tmp.string() + ": a temporary folder left by an interrupted run; remove it and run again");
  try {
    json list = json::array();
    for (size_t k = 0; k < members.size(); ++k) {
      EnsembleMember m;
      m.dir = "member-" + std::to_string(k + 1);
      m.from = fs::absolute(members[k]).lexically_normal().string();
      const learn::ModelDir from(members[k]), to(tmp / m.dir);
      fs::create_directories(to.path());
      for (const auto q : learn::kQuantities) fs::copy_file(from.Model(q), to.Model(q));
      fs::copy_file(from.TrainLog(), to.TrainLog());
      // Of the models loaded above; Load checks them against the copies every time.
      m.source_fingerprint = set.member_fingerprints()[k][0];
      m.target_fingerprint = set.member_fingerprints()[k][1];
      list.push_back({{"dir", m.dir.string()}, {"from", m.from}, {"source_fingerprint", m.source_fingerprint},
                      {"target_fingerprint", m.target_fingerprint}});
      spec.members.push_back(std::move(m));
    }
    const json j = {{"kind", "ensemble"}, {"version", kEnsembleVersion}, {"name", spec.name},
                    {"readout", learn::EnsembleReadoutName(readout)}, {"members", list}};
    learn::WriteFileAtomic(tmp / kEnsembleFile, j.dump(2, ' ', false, nlohmann::json::error_handler_t::replace) + "\n");
    std::error_code ec;
    fs::rename(tmp, out, ec);
    if (ec) throw std::runtime_error(out.string() + ": cannot move the new ensemble there (" + ec.message() + ")");
  } catch (...) {
    std::error_code ignored;
    fs::remove_all(tmp, ignored);
    throw;
  }
  return spec;
}

}  // namespace blocks::agent
