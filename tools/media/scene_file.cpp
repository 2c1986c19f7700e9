#include "media/scene_file.h"

#include <cmath>
#include <fstream>
#include <nlohmann/json.hpp>
#include <set>
#include <sstream>
#include <stdexcept>

#include "blocks/learn/json_strict.h"
#include "blocks/learn/data.h"
#include "blocks/learn/model_io.h"

namespace blocks::tools {

namespace fs = std::filesystem;
using nlohmann::json;

namespace {

constexpr const char* kFormat = "blocks-scene-1";

[[noreturn]] void Fail(const fs::path& p, const std::string& what) { throw std::runtime_error(p.string() + ": " + what); }

void OnlyKeys(const json& j, const std::set<std::string>& allowed, const fs::path& p, const std::string& where) {
  for (const auto& [k, v] : j.items())
    if (!allowed.count(k)) Fail(p, where + ": unknown field '" + k + "'");
}

std::array<double, 3> Triple(const json& j, const fs::path& p, const std::string& where) {
  if (!j.is_array() || j.size() != 3) Fail(p, where + " must be [x, y, z]");
  std::array<double, 3> v{};
  for (int k = 0; k < 3; ++k) {
    if (!j[k].is_number()) Fail(p, where + "[" + std::to_string(k) + "] is not a number");
    v[static_cast<size_t>(k)] = j[k].get<double>();
    if (!std::isfinite(v[static_cast<size_t>(k)])) Fail(p, where + " is not finite");
  }
  return v;
}

}  // namespace

SceneFile LoadSceneFile(const fs::path& path) {
  std::ifstream in(path);
  if (!in) Fail(path, "cannot open");
  std::ostringstream ss;
  ss << in.rdbuf();
  return ParseSceneText(ss.str(), path);
}

namespace {
SceneFile SceneFromJson(const json& j, const fs::path& path);
}  // namespace

SceneFile ParseSceneText(const std::string& text, const fs::path& path) {
  const json j = learn::ParseJsonStrict(text, path.string());  // FILE:LINE for bad JSON or a key given twice
  try {
    return SceneFromJson(j, path);
  } catch (const json::exception& e) {  // a field of a type the checks did not foresee
    Fail(path, std::string("unexpected JSON: ") + e.what());
  }
}

namespace {
SceneFile SceneFromJson(const json& j, const fs::path& path) {
  if (!j.is_object()) Fail(path, "a scene must be a JSON object");
  OnlyKeys(j, {"format", "name", "blocks", "instructions"}, path, "scene");
  // json::value would throw a bare type_error on a field of the wrong type.
  if (!j.contains("format") || !j["format"].is_string() || j["format"].get<std::string>() != kFormat)
    Fail(path, std::string("'format' must be \"") + kFormat + "\"");
  if (j.contains("name") && !j["name"].is_string()) Fail(path, "'name' must be a string");
  SceneFile s;
  s.name = j.contains("name") ? j["name"].get<std::string>() : path.stem().string();
  if (!j.contains("blocks") || !j["blocks"].is_array() || j["blocks"].empty()) Fail(path, "'blocks' must be a non-empty list");
  if (j["blocks"].size() > static_cast<size_t>(learn::kMaxBlocks))
    Fail(path, "has " + std::to_string(j["blocks"].size()) + " blocks (at most " + std::to_string(learn::kMaxBlocks) + ")");
  for (size_t i = 0; i < j["blocks"].size(); ++i) {
    const json& b = j["blocks"][i];
    const std::string where = "blocks[" + std::to_string(i) + "]";
    if (!b.is_object()) Fail(path, where + " must be an object");
    OnlyKeys(b, {"position", "colour"}, path, where);
    if (!b.contains("position")) Fail(path, where + ": missing 'position'");
    s.blocks.push_back(Triple(b["position"], path, where + ".position"));
    if (b.contains("colour")) {
      const auto c = Triple(b["colour"], path, where + ".colour");
      for (double v : c)
        if (v < 0 || v > 1) Fail(path, where + ".colour components must be in [0, 1]");
      s.colours.push_back(std::array<float, 3>{static_cast<float>(c[0]), static_cast<float>(c[1]), static_cast<float>(c[2])});
    } else {
      s.colours.push_back(std::nullopt);
    }
  }
  if (j.contains("instructions")) {
    if (!j["instructions"].is_array()) Fail(path, "'instructions' must be a list");
    for (size_t i = 0; i < j["instructions"].size(); ++i) {
      const json& ins = j["instructions"][i];
      const std::string where = "instructions[" + std::to_string(i) + "]";
      if (!ins.is_object()) Fail(path, where + " must be an object");
      OnlyKeys(ins, {"text", "source", "target"}, path, where);
      SceneInstruction si;
      if (!ins.contains("text") || !ins["text"].is_string()) Fail(path, where + ": missing 'text'");
      si.text = ins["text"].get<std::string>();
      if (si.text.find_first_not_of(" \t\r\n") == std::string::npos) Fail(path, where + ": empty instruction");
      // As for the corpus and --instruction: every command reading the scene refuses it alike.
      if (si.text.size() > learn::kMaxInstructionChars)
        Fail(path, where + ": the instruction has " + std::to_string(si.text.size()) + " characters (at most " +
                       std::to_string(learn::kMaxInstructionChars) + ")");
      // A gold point off the table's box is scored as if it were a move (a target 5 m away, a
      // 37.9 block-length error; 1e308, a null error): refused like a block there.
      auto gold = [&](const char* key) {
        const auto v = Triple(ins[key], path, where + "." + key);
        const Eigen::Vector3d p(v[0], v[1], v[2]);
        if (!learn::InTableBox(p)) Fail(path, where + "." + key + " " + learn::OutsideTableBoxMessage(p));
        return v;
      };
      if (ins.contains("source")) si.source = gold("source");
      if (ins.contains("target")) si.target = gold("target");
      s.instructions.push_back(si);
    }
  }
  return s;
}
}  // namespace

void SaveSceneFile(const fs::path& path, const SceneFile& s) {
  json j;
  j["format"] = kFormat;
  j["name"] = s.name;
  j["blocks"] = json::array();
  for (size_t i = 0; i < s.blocks.size(); ++i) {
    json b = {{"position", s.blocks[i]}};
    if (i < s.colours.size() && s.colours[i]) b["colour"] = *s.colours[i];
    j["blocks"].push_back(b);
  }
  j["instructions"] = json::array();
  for (const auto& ins : s.instructions) {
    json o = {{"text", ins.text}};
    if (ins.source) o["source"] = *ins.source;
    if (ins.target) o["target"] = *ins.target;
    j["instructions"].push_back(o);
  }
  learn::WriteFileAtomic(path, j.dump(2, ' ', false, nlohmann::json::error_handler_t::replace) + "\n");
}

SceneFile SceneFromExample(const learn::Example& ex) {
  SceneFile s;
  s.name = ex.task + " move " + std::to_string(ex.move);
  for (int k = 0; k < ex.world.num_blocks; ++k) {
    s.blocks.push_back({ex.world.xyz(0, k), ex.world.xyz(1, k), ex.world.xyz(2, k)});
    s.colours.push_back(std::nullopt);
  }
  s.instructions.push_back({ex.instruction, std::array<double, 3>{ex.source.x(), ex.source.y(), ex.source.z()},
                            std::array<double, 3>{ex.target.x(), ex.target.y(), ex.target.z()}});
  return s;
}

learn::World WorldFromScene(const SceneFile& scene) {
  learn::World w;
  w.num_blocks = static_cast<int>(scene.blocks.size());
  for (int k = 0; k < w.num_blocks; ++k)
    for (int d = 0; d < 3; ++d) w.xyz(d, k) = scene.blocks[static_cast<size_t>(k)][static_cast<size_t>(d)];
  return w;
}

}  // namespace blocks::tools
