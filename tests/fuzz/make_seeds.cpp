// Writes seed inputs for the fuzz targets that cannot be copied from real files as they are:
// small model files of every kind (as bodies without their CRC, see fuzz_model_file.cpp) and the
// advice sentences of the templates. Usage: make_seeds OUT_DIR
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <sstream>

#include "blocks/learn/advice.h"
#include "blocks/learn/baseline.h"
#include "blocks/learn/grounding.h"
#include "blocks/learn/model_io.h"
#include "blocks/learn/region_classifier.h"

namespace fs = std::filesystem;
namespace learn = blocks::learn;

namespace {

void WriteBody(const fs::path& from, const fs::path& to) {
  std::ifstream in(from, std::ios::binary);
  std::ostringstream ss;
  ss << in.rdbuf();
  const std::string bytes = ss.str();
  std::ofstream(to, std::ios::binary).write(bytes.data(), static_cast<std::streamsize>(bytes.size() - 4));
  fs::remove(from);
}

}  // namespace

int main(int argc, char** argv) {
  if (argc != 2) {
    std::fprintf(stderr, "usage: make_seeds OUT_DIR\n");
    return 2;
  }
  const fs::path out = argv[1];
  fs::create_directories(out / "model_file");
  fs::create_directories(out / "advice");
  learn::Rng rng(1);
  learn::BaselineModel b;
  b.config.vocab = 3;
  b.config.embed = 2;
  b.config.hidden = 2;
  b.config.slots = 3;
  b.config.directions = 2;
  b.vocabulary = learn::Vocabulary::FromWords({"<unk>", "move", "left"});
  b.params.Init(b.config, &rng);
  learn::SaveBaselineModel(out / "b.blkm", b);
  WriteBody(out / "b.blkm", out / "model_file" / "baseline");
  learn::GroundingModel g;
  g.config.embed = 2;
  g.config.hidden = 2;
  g.config.fc = 2;
  g.SetVocabulary(learn::Vocabulary::FromWords({"<unk>", "upper", "left"}));
  g.params.Init(g.config, &rng);
  learn::SaveGroundingModel(out / "g.blkm", g);
  WriteBody(out / "g.blkm", out / "model_file" / "grounding");
  learn::RegionClassifierModel r;
  r.config.embed = 2;
  r.config.hidden = 2;
  r.config.board = 2;
  r.config.slots = 2;
  r.vocabulary = learn::Vocabulary::FromWords({"<unk>", "move"});
  r.config.vocab = r.vocabulary.size();
  r.params.Init(r.config, &rng);
  learn::SaveRegionClassifier(out / "r.blkm", r);
  WriteBody(out / "r.blkm", out / "model_file" / "regions");
  int n = 0;
  for (const auto set : {learn::SentenceSet::kTrain, learn::SentenceSet::kTest}) {
    std::vector<std::string> all = learn::AllRestrictiveSentences(set);
    for (const auto& c : learn::AllCorrectiveSentences(set)) all.push_back(c);
    for (const auto& c : learn::CentredVocabularySentences(set)) all.push_back(c);
    for (size_t i = 0; i < all.size(); i += 7) std::ofstream(out / "advice" / ("s" + std::to_string(n++))) << all[i];
  }
  for (const char* s : {"not in the upper left", "the upper left or the lower-right", "move it left and up", "Somewhere near x -41, z 3."})
    std::ofstream(out / "advice" / ("s" + std::to_string(n++))) << s;
  // Predictions files for the five-instruction split of fuzz_predictions.cpp: whole, partial, with
  // grasp points (the first byte, odd or even, chooses whether a partial file is allowed).
  fs::create_directories(out / "predictions");
  std::string whole, partial;
  for (int i = 0; i < 5; ++i) {
    const std::string line = "{\"split\": \"test\", \"index\": " + std::to_string(i) +
                             ", \"source\": [0.1, 0.0762, -0.2], \"target\": [-0.3, 0.0762, 0.25]" +
                             (i % 2 ? ", \"grasp\": [0.1, 0.0762, -0.2]" : "") + "}\n";
    whole += line;
    if (i < 2) partial += line;
  }
  std::ofstream(out / "predictions" / "whole") << whole;
  std::ofstream(out / "predictions" / "partial") << partial;
  std::ofstream(out / "predictions" / "partial-allowed") << "\n" << partial;
  std::printf("wrote seeds to %s\n", out.c_str());
  return 0;
}
