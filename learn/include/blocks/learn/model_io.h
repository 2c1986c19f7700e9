// The end-to-end models' files (M2, M2-board, the advice models, auto) in the tensor-file
// container (tensor_file.h, whose declarations this header brings along).
#pragma once

#include <filesystem>
#include <string>
#include <vector>

#include "blocks/learn/baseline.h"
#include "blocks/learn/tensor.h"
#include "blocks/learn/tensor_file.h"

namespace blocks::learn {

// CRC-32 of a model's configuration and parameters (ties a continued training to its start).
uint32_t ModelFingerprint(const BaselineModel& model);

// File kinds of the models: the Bisk regression heads (M2, M-board, the advice models) and the
// reference mixture of the no-person model "auto" (a program that predates it refuses the file by
// its kind instead of misreading it).
inline constexpr const char* kBaselineModelKind = "baseline-model";
inline constexpr const char* kAutoModelKind = "auto-model";
const char* ModelKind(const BaselineConfig& config);

void SaveBaselineModel(const std::filesystem::path& path, const BaselineModel& model);
// Also checks that every tensor has the shape the stored configuration implies.
BaselineModel LoadBaselineModel(const std::filesystem::path& path);
BaselineModel BaselineModelFromFile(const TensorFile& file, const std::filesystem::path& path);

}  // namespace blocks::learn
