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

namespace blocks::agent {

namespace fs = std::filesystem;
using nlohmann::json;

bool IsEnsembleDir(const fs::path& dir) { return fs::exists(dir / kEnsembleFile); }

EnsembleSpec ReadEnsembleSpec(const fs::path& dir) {
  const fs::path file = dir / kEnsembleFile;
  const json j = learn::ReadJsonFileStrict(file.string());
  auto bad = [&](const std::string& what) { return std::runtime_error(file.string() + ": " + what); };
  if (!j.is_object()) throw bad("not a JSON object");
  if (!j.contains("kind") || j["kind"] != "ensemble") throw bad("\"kind\" is not \"ensemble\"");
  if (!j.contains("version") || !j["version"].is_number_integer() || j["version"].get<int64_t>() != kEnsembleVersion)
    throw bad("\"version\" " + (j.contains("version") ? j["version"].dump() : std::string("missing")) + " (this program reads " +
              std::to_string(kEnsembleVersion) + ")");
  EnsembleSpec spec;
  if (!j.contains("name") || !j["name"].is_string() || j["name"].get<std::string>().empty()) throw bad("\"name\" is not a non-empty string");
  spec.name = j["name"].get<std::string>();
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

EnsembleSpec WriteEnsemble(const fs::path& out, const std::vector<fs::path>& members, learn::EnsembleReadout readout,
                           const std::string& name) {
  if (fs::exists(out)) throw std::runtime_error(out.string() + ": exists; remove it or choose another --out");
  if (members.size() > kMaxEnsembleMembers)
    throw std::runtime_error(std::to_string(members.size()) + " members (at most " + std::to_string(kMaxEnsembleMembers) + ")");
  // One run's folder given twice is a slip, not a weighting.
  for (size_t i = 0; i < members.size(); ++i)
    for (size_t j = 0; j < i; ++j)
      if (fs::weakly_canonical(members[i]) == fs::weakly_canonical(members[j]))
        throw std::runtime_error(members[i].string() + ": given twice as a member (members " + std::to_string(j + 1) + " and " +
                                 std::to_string(i + 1) + ")");
  // Load them as the ensemble they will be: every refusal (advice, vocabulary, unfinished) first.
  const ModelSet set = ModelSet::LoadEnsemble(out, members, readout, name);
  EnsembleSpec spec;
  spec.name = set.name();
  spec.readout = readout;
  const fs::path parent = out.has_parent_path() ? out.parent_path() : fs::path(".");
  const fs::path tmp = parent / ("." + out.filename().string() + ".tmp-" + std::to_string(::getpid()));
  try {
    fs::create_directories(tmp);
    json list = json::array();
    for (size_t k = 0; k < members.size(); ++k) {
      EnsembleMember m;
      m.dir = "member-" + std::to_string(k + 1);
      m.from = fs::absolute(members[k]).lexically_normal().string();
      const learn::ModelDir from(members[k]), to(tmp / m.dir);
      fs::create_directories(to.path());
      for (const auto q : learn::kQuantities) fs::copy_file(from.Model(q), to.Model(q));
      fs::copy_file(from.TrainLog(), to.TrainLog());
      m.source_fingerprint = learn::ModelFingerprint(learn::LoadBaselineModel(to.Model(learn::Quantity::kSource)));
      m.target_fingerprint = learn::ModelFingerprint(learn::LoadBaselineModel(to.Model(learn::Quantity::kTarget)));
      list.push_back({{"dir", m.dir.string()}, {"from", m.from}, {"source_fingerprint", m.source_fingerprint},
                      {"target_fingerprint", m.target_fingerprint}});
      spec.members.push_back(std::move(m));
    }
    const json j = {{"kind", "ensemble"}, {"version", kEnsembleVersion}, {"name", spec.name},
                    {"readout", learn::EnsembleReadoutName(readout)}, {"members", list}};
    learn::WriteFileAtomic(tmp / kEnsembleFile, j.dump(2) + "\n");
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
