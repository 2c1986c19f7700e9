// The end-to-end network's options by name, as files and command lines spell them.
#include "blocks/learn/baseline.h"
#include "blocks/learn/tensor_file.h"

#include <algorithm>
#include <cmath>
#include <initializer_list>
#include <limits>
#include <stdexcept>

namespace blocks::learn {

namespace {

// The enum value whose name (as written in model files and on the command line) is `name`; throws
// std::invalid_argument naming it and the alternatives ("advice protocol 'x' (none, M4, M5 or M6)").
template <typename E>
E ParseByName(const std::string& name, std::initializer_list<E> values, const char* (*name_of)(E), const char* what) {
  std::string choices;
  size_t i = 0;
  for (const E v : values) {
    if (name == name_of(v)) return v;
    choices += (i == 0 ? "" : i + 1 == values.size() ? " or " : ", ") + std::string(name_of(v));
    ++i;
  }
  throw std::invalid_argument(std::string(what) + " '" + name + "' (" + choices + ")");
}

}  // namespace

const char* HeadObjectiveName(HeadObjective o) {
  return o == HeadObjective::kRegression ? "regression" : "reference_mixture";
}

HeadObjective ParseHeadObjective(const std::string& name) {
  return ParseByName(name, {HeadObjective::kRegression, HeadObjective::kReferenceMixture}, HeadObjectiveName, "head objective");
}

const char* MixtureReadoutName(MixtureReadout r) { return r == MixtureReadout::kMode ? "mode" : "mean"; }

MixtureReadout ParseMixtureReadout(const std::string& name) {
  return ParseByName(name, {MixtureReadout::kMode, MixtureReadout::kMean}, MixtureReadoutName, "mixture readout");
}

const char* EnsembleReadoutName(EnsembleReadout r) { return r == EnsembleReadout::kMedian ? "median" : "mean"; }

EnsembleReadout ParseEnsembleReadout(const std::string& name) {
  return ParseByName(name, {EnsembleReadout::kMedian, EnsembleReadout::kMean}, EnsembleReadoutName, "ensemble readout");
}

BlockFeatureSet ParseBlockFeatureSet(const std::string& name) {
  return ParseByName(name, {BlockFeatureSet::kBasic, BlockFeatureSet::kRelational}, BlockFeatureSetName, "block features");
}

const char* AdviceProtocolName(AdviceProtocol p) {
  switch (p) {
    case AdviceProtocol::kNone: return "none";
    case AdviceProtocol::kM4: return "M4";
    case AdviceProtocol::kM5: return "M5";
    case AdviceProtocol::kM6: return "M6";
  }
  return "?";
}

AdviceProtocol ParseAdviceProtocol(const std::string& name) {
  return ParseByName(name, {AdviceProtocol::kNone, AdviceProtocol::kM4, AdviceProtocol::kM5, AdviceProtocol::kM6},
                     AdviceProtocolName, "advice protocol");
}

const char* AbsentSlotsName(AbsentSlots a) {
  return a == AbsentSlots::kMasked ? "masked" : "bisk_padding";
}

AbsentSlots ParseAbsentSlots(const std::string& name) {
  return ParseByName(name, {AbsentSlots::kMasked, AbsentSlots::kBiskPadding}, AbsentSlotsName, "absent slots");
}

}  // namespace blocks::learn
