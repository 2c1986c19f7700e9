// Versioned binary tensor files for models and training checkpoints.
//   magic "BLKSTNSR" | u32 version | str kind | str metadata (JSON) | u32 nwords, str... |
//   u32 ntensors, (str name, u32 rows, u32 cols, f32 data[rows*cols] column-major)... | u32 CRC-32
// Strings are u32 length + bytes; integers little-endian. Written to a temporary file and renamed,
// so an interrupted write never leaves a partial file under the final name. The container alone:
// each model's own file (model_io.h, grounding.h, region_classifier.h) is written through it.
#pragma once

#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

#include "blocks/learn/tensor.h"

namespace blocks::learn {

inline constexpr char kTensorFileMagic[8] = {'B', 'L', 'K', 'S', 'T', 'N', 'S', 'R'};
inline constexpr uint32_t kTensorFileVersion = 1;

struct NamedTensor {
  std::string name;
  MatF value;
};

struct TensorFile {
  std::string kind;       // e.g. "baseline-model", "baseline-checkpoint"
  std::string metadata;   // JSON text
  std::vector<std::string> words;
  std::vector<NamedTensor> tensors;
  const MatF& Get(const std::string& name, const std::filesystem::path& file) const;  // throws
};

// A model dimension read from a file, checked before anything is allocated: throws
// std::runtime_error("NAME = V outside [LO, HI]").
int CheckedDimension(const char* name, int value, int lo, int hi);
inline constexpr int kMaxModelWidth = 4096;     // embedding, hidden, FC sizes
inline constexpr int kMaxVocabulary = 1000000;

void WriteTensorFile(const std::filesystem::path& path, const TensorFile& file);

// Copies the file's tensors into `params` by name, checking every shape against the one the
// configuration implies (throws naming the file and tensor). An absent tensor is accepted only
// where the expected tensor is empty (files written before that part existed).
void CopyTensors(const TensorFile& file, const TensorList<float>& params, const std::filesystem::path& path);
// Throws std::runtime_error naming the file and the problem (missing, truncated, bad magic,
// unsupported version, checksum mismatch).
TensorFile ReadTensorFile(const std::filesystem::path& path);
// The same from bytes already read (`path` names them in errors).
TensorFile ParseTensorFile(const std::string& bytes, const std::filesystem::path& path);

// Training checkpoints: every parameter with its Adam moments ("adam.m.NAME", "adam.v.NAME").
struct AdamState;
void AppendWithAdam(const TensorList<float>& params, const AdamState& adam, TensorFile* file);
// Reads them back into `params` and `adam` (shapes checked; an empty parameter and its moments may
// be absent, as in CopyTensors); throws naming the file and tensor.
void ReadWithAdam(const TensorFile& file, const std::filesystem::path& path, const TensorList<float>& params,
                  AdamState* adam);

// A training run's progress, stored beside its parameters and Adam state in a checkpoint.
struct CheckpointProgress {
  std::string history;    // JSON list of epoch records (the trainer's own shape)
  int best_epoch = 0;
  double best_dev = 0;    // +inf before the first evaluation
  // The epochs the run that wrote it was asked for (0: not recorded, checkpoints before it was):
  // outside the identity, since a resume may ask for more.
  int epochs = 0;
};
// Writes a checkpoint of `kind` whose `identity` (JSON: the run's configuration) a resume must
// match; the Adam step is stored with the moments.
// `extra` (named apart from the parameters, e.g. "average.*"): more state without Adam moments, such
// as a moving average of the parameters.
void WriteCheckpoint(const std::filesystem::path& path, const std::string& kind, const std::string& identity,
                     const CheckpointProgress& progress, const std::vector<std::string>& words,
                     const TensorList<float>& params, const AdamState& adam, const TensorList<float>& extra = {});
// Reads one back into `params` and `adam`: false when there is none; throws naming the file when it
// is of another kind, identity or vocabulary ("use a fresh --out directory").
bool ReadCheckpoint(const std::filesystem::path& path, const std::string& kind, const std::string& identity,
                    const std::vector<std::string>& words, const TensorList<float>& params, AdamState* adam,
                    CheckpointProgress* progress, const TensorList<float>& extra = {});

// CRC-32 of tensors' values, in order.
uint32_t TensorsFingerprint(const TensorList<float>& tensors, uint32_t seed = 0);

// Writes `bytes` to `path` atomically (temporary file in the same directory, then rename).
void WriteFileAtomic(const std::filesystem::path& path, const std::string& bytes);

}  // namespace blocks::learn
