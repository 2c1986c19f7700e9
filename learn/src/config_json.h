// The baseline configuration's fields added after the first model-file format, written only where
// they are not the defaults, so the fingerprints of models and the identities of checkpoints
// written before them stay the same (private header: model files and checkpoints share it).
#pragma once

#include <nlohmann/json.hpp>

#include "blocks/learn/baseline.h"

namespace blocks::learn {

void AddNewerConfigFields(const BaselineConfig& config, nlohmann::json* j);

}  // namespace blocks::learn
