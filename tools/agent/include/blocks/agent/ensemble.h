// An ensemble's folder, as `blocks ensemble` writes it and ModelSet::Load reads it:
//   ensemble.json   {"kind": "ensemble", "version": 1, "name": "auto x5", "readout": "median",
//                    "members": [{"dir": "member-1", "from": "/runs/auto-seed1",
//                                 "source_fingerprint": N, "target_fingerprint": N}, ...]}
//   member-K/       copies of member K's source.blkm, target.blkm and train_log.json
// Copies, not links, so that the folder stays what was measured when the runs it came from are
// moved or retrained; the fingerprints refuse a member replaced afterwards.
#pragma once

#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

#include "blocks/learn/baseline.h"

namespace blocks::agent {

inline constexpr char kEnsembleFile[] = "ensemble.json";
inline constexpr int kEnsembleVersion = 1;
inline constexpr size_t kMaxEnsembleMembers = 64;

struct EnsembleMember {
  std::filesystem::path dir;  // relative to the ensemble's folder: member-K
  std::string from;           // the folder it was copied from (for the record only)
  uint32_t source_fingerprint = 0, target_fingerprint = 0;
};

struct EnsembleSpec {
  std::string name;  // row label
  learn::EnsembleReadout readout = learn::EnsembleReadout::kMedian;
  std::vector<EnsembleMember> members;
};

bool IsEnsembleDir(const std::filesystem::path& dir);  // holds ensemble.json
// Throws std::runtime_error naming the file and the field: a file over 1 MB, malformed JSON,
// duplicate keys, another kind or version, an unknown readout, a name over 80 characters or with a
// control character, fewer than 2 or more than 64 members, a member folder that is not a plain name
// inside the folder ("..", absolute), a fingerprint that is not a 32-bit count. (Two members of the
// same models, however listed, are ModelSet::LoadEnsemble's refusal.)
EnsembleSpec ReadEnsembleSpec(const std::filesystem::path& dir);

// Writes the ensemble folder `out` ("out/" is the same) of the model folders `members`: each a
// finished no-advice pair of one vocabulary, not an ensemble, and no two the same models (checked
// by loading them as one ensemble first). Refuses an `out` that exists; writes a temporary folder
// .NAME.tmp-PID beside it and renames it, so an interrupted or concurrent run leaves no partial
// ensemble. Errors it can catch remove the temporary folder; one left by a killed run is never
// written into (a run that meets it says so).
EnsembleSpec WriteEnsemble(const std::filesystem::path& out, const std::vector<std::filesystem::path>& members,
                           learn::EnsembleReadout readout, const std::string& name);

}  // namespace blocks::agent
