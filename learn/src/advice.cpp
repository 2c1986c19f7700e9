#include "blocks/learn/advice.h"

#include <algorithm>
#include <cmath>
#include <map>
#include <set>
#include <stdexcept>

#include "blocks/learn/advice_reader.h"
#include "blocks/learn/tokenizer.h"

namespace blocks::learn {

namespace {

// {} is replaced by the region phrase; <s> by the subject word.
const std::vector<std::string> kRestrictiveTrain = {
    "The <s> is in the {}.", "In the {}.", "It is in the {}.", "The <s> is in the {} part.",
    "Look in the {}.",       "{}.",        "The <s> is {}.",  "Try the {}.",
};
const std::vector<std::string> kRestrictiveTest = {
    "The block's region is the {}.", "You will find it in the {}.", "Somewhere in the {}.",
    "The <s> lies in the {}.",        "Check the {} area.",
};
// {x} and {z} are the centre's coordinates in centimetres.
const std::vector<std::string> kCentredTrain = {
    "The <s> is in the 80 cm square around x {x}, z {z}.", "Within 40 cm of x {x}, z {z}.",
    "The <s> is near x {x} and z {z}.", "Around x {x}, z {z}.",
};
const std::vector<std::string> kCentredTest = {
    "The <s> lies in the square centred at x {x}, z {z}.", "Look close to x {x} and z {z}.",
    "Somewhere near x {x}, z {z}.",
};
const std::vector<std::string> kCorrectiveTrain = {"Move {}.", "Move it {}.", "Go {}.", "Further {}.", "{}."};
const std::vector<std::string> kCorrectiveTest = {"Shift it {}.", "Push it {} a bit.", "Needs to go {}."};

std::string Fill(std::string t, const std::string& phrase, const std::string& subject) {
  const auto b = t.find("{}");
  t.replace(b, 2, phrase);
  const auto s = t.find("<s>");
  if (s != std::string::npos) t.replace(s, 3, subject);
  t[0] = static_cast<char>(std::toupper(static_cast<unsigned char>(t[0])));
  return t;
}

// Synonyms of each region: the first is the canonical phrase.
const std::vector<std::vector<std::string>>& Phrases() {
  static const std::vector<std::vector<std::string>> kPhrases = {
      {"left half", "left side"},   {"right half", "right side"},   {"top half", "upper half"},
      {"bottom half", "lower half"}, {"upper left", "top left"},     {"upper right", "top right"},
      {"lower left", "bottom left"}, {"lower right", "bottom right"}};
  return kPhrases;
}

const char* SubjectWord(Quantity s) { return s == Quantity::kSource ? "block" : "target"; }

}  // namespace

// Both read by the advice reader (advice_reader.h), so that a verb particle ("wind up in the lower
// left"), an intensifier ("right in the corner") or "on top of" is neither a second region nor a
// direction, and "over on the right" is a region.
bool IsCorrectiveAdvice(const std::string& text) { return ReadAdviceText(text).kind == ReadingKind::kCorrection; }

std::optional<std::string> RefusedAdvice(const std::string& text) {
  const AdviceReading r = ReadAdviceText(text);
  if (r.kind != ReadingKind::kRefused) return std::nullopt;
  if (!r.no_content) return r.refusal;
  // No region or direction word read as such: refused only where such a word is there in another
  // sense (otherwise the grounding model's own check names what is missing, or it is a square).
  static const std::set<std::string> kContent = {"left", "right", "top", "bottom", "upper", "lower", "up", "down"};
  std::string other;
  for (const auto& w : TokenizeAdvice(text))
    if (kContent.count(w) && other.find("\"" + w + "\"") == std::string::npos) other += (other.empty() ? "\"" : ", \"") + w + "\"";
  if (other.empty()) return std::nullopt;
  return "no region or direction word: " + other +
         " is used in another sense here (a verb's particle as in \"pick it up\", \"on top of\", \"right in\")";
}

AdviceSubjectReading ReadAdviceSubject(const std::string& text) {
  const auto t = TokenizeAdvice(text);
  auto has = [&](const char* w) { return std::find(t.begin(), t.end(), w) != t.end(); };
  AdviceSubjectReading r;
  if (has("target")) {
    r.named = true;
  } else if (has("block") || has("source")) {
    r.named = true;
    r.about = Quantity::kSource;
  }
  return r;
}

Region RegionOf(RegionName name) {
  Region r;
  switch (name) {
    case RegionName::kLeft: r.x_max = 0; break;
    case RegionName::kRight: r.x_min = 0; break;
    case RegionName::kTop: r.z_min = 0; break;
    case RegionName::kBottom: r.z_max = 0; break;
    case RegionName::kUpperLeft: r.x_max = 0; r.z_min = 0; break;
    case RegionName::kUpperRight: r.x_min = 0; r.z_min = 0; break;
    case RegionName::kLowerLeft: r.x_max = 0; r.z_max = 0; break;
    case RegionName::kLowerRight: r.x_min = 0; r.z_max = 0; break;
  }
  return r;
}

const char* RegionPhrase(RegionName name) { return Phrases()[static_cast<size_t>(name)][0].c_str(); }

bool IsQuadrant(RegionName name) { return static_cast<int>(name) >= static_cast<int>(RegionName::kUpperLeft); }

RegionName QuadrantOf(const Eigen::Vector3d& p) {
  const bool right = p.x() >= 0, top = p.z() >= 0;
  if (top) return right ? RegionName::kUpperRight : RegionName::kUpperLeft;
  return right ? RegionName::kLowerRight : RegionName::kLowerLeft;
}

Region PointCentredRegion(const Eigen::Vector3d& p) {
  Region r;
  const double half = kBoardHalf / 2;  // a quadrant is 0.8 m on a side
  const double cx = std::clamp(p.x(), -kBoardHalf + half, kBoardHalf - half);
  const double cz = std::clamp(p.z(), -kBoardHalf + half, kBoardHalf - half);
  r.x_min = cx - half;
  r.x_max = cx + half;
  r.z_min = cz - half;
  r.z_max = cz + half;
  return r;
}

const char* DirectionWord(Direction d) {
  switch (d) {
    case Direction::kUp: return "up";
    case Direction::kDown: return "down";
    case Direction::kLeft: return "left";
    case Direction::kRight: return "right";
  }
  return "?";
}

bool Follows(Direction d, const Eigen::Vector3d& from, const Eigen::Vector3d& moved, double margin) {
  switch (d) {
    case Direction::kUp: return moved.z() > from.z() + margin;
    case Direction::kDown: return moved.z() < from.z() - margin;
    case Direction::kLeft: return moved.x() < from.x() - margin;
    case Direction::kRight: return moved.x() > from.x() + margin;
  }
  return false;
}

Direction DirectionTowards(const Eigen::Vector3d& from, const Eigen::Vector3d& gold) {
  const double dx = gold.x() - from.x(), dz = gold.z() - from.z();
  if (std::abs(dx) >= std::abs(dz)) return dx >= 0 ? Direction::kRight : Direction::kLeft;
  return dz >= 0 ? Direction::kUp : Direction::kDown;
}

std::optional<Direction> DirectionOf(const std::string& text) {
  std::optional<Direction> found;
  for (const auto& t : TokenizeAdvice(text))
    for (int d = 0; d < kNumDirections; ++d)
      if (t == DirectionWord(static_cast<Direction>(d))) {
        if (found && *found != static_cast<Direction>(d)) return std::nullopt;
        found = static_cast<Direction>(d);
      }
  return found;
}

std::string RestrictiveSentence(RegionName region, Quantity subject, SentenceSet set, Rng* rng) {
  const auto& templates = set == SentenceSet::kTrain ? kRestrictiveTrain : kRestrictiveTest;
  const auto& phrases = Phrases()[static_cast<size_t>(region)];
  const auto& t = templates[static_cast<size_t>(rng->Below(static_cast<int>(templates.size())))];
  const auto& ph = phrases[static_cast<size_t>(rng->Below(static_cast<int>(phrases.size())))];
  return Fill(t, ph, SubjectWord(subject));
}

std::string CorrectiveSentence(Direction d, SentenceSet set, Rng* rng) {
  const auto& templates = set == SentenceSet::kTrain ? kCorrectiveTrain : kCorrectiveTest;
  return Fill(templates[static_cast<size_t>(rng->Below(static_cast<int>(templates.size())))], DirectionWord(d), "");
}

std::vector<std::string> AllRestrictiveSentences(SentenceSet set) {
  std::vector<std::string> out;
  for (const auto& t : set == SentenceSet::kTrain ? kRestrictiveTrain : kRestrictiveTest)
    for (const auto& phrases : Phrases())
      for (const auto& ph : phrases)
        for (const char* s : {"block", "target"}) {
          const std::string f = Fill(t, ph, s);
          if (std::find(out.begin(), out.end(), f) == out.end()) out.push_back(f);
        }
  return out;
}

CentredSquare CentredSquare::Around(const Eigen::Vector3d& p, int step_cm) {
  if (step_cm < 1 || 40 % step_cm != 0) throw std::invalid_argument("square grid step " + std::to_string(step_cm) + " cm (a divisor of 40)");
  const Region r = PointCentredRegion(p);
  CentredSquare s;  // the centre in cm, on the grid
  s.x_cm = step_cm * static_cast<int>(std::lround(50 * (r.x_min + r.x_max) / step_cm));
  s.z_cm = step_cm * static_cast<int>(std::lround(50 * (r.z_min + r.z_max) / step_cm));
  return s;
}

Region CentredSquare::region() const {
  const double half = kBoardHalf / 2;
  Region r;
  r.x_min = x_cm / 100.0 - half;
  r.x_max = x_cm / 100.0 + half;
  r.z_min = z_cm / 100.0 - half;
  r.z_max = z_cm / 100.0 + half;
  return r;
}

std::string CentredSentence(const CentredSquare& square, Quantity subject, SentenceSet set, Rng* rng) {
  const auto& templates = set == SentenceSet::kTrain ? kCentredTrain : kCentredTest;
  std::string t = templates[rng == nullptr ? 0 : static_cast<size_t>(rng->Below(static_cast<int>(templates.size())))];
  t.replace(t.find("{x}"), 3, std::to_string(square.x_cm));
  t.replace(t.find("{z}"), 3, std::to_string(square.z_cm));
  const auto s = t.find("<s>");
  if (s != std::string::npos) t.replace(s, 3, SubjectWord(subject));
  return t;
}

std::vector<std::string> CentredVocabularySentences(SentenceSet set, int step_cm) {
  std::vector<std::string> out;
  for (const auto& t : set == SentenceSet::kTrain ? kCentredTrain : kCentredTest)
    for (const char* subject : {"block", "target"}) {
      std::string f = t;
      if (const auto at = f.find("<s>"); at != std::string::npos) f.replace(at, 3, subject);
      f.replace(f.find("{x}"), 3, "0");
      f.replace(f.find("{z}"), 3, "-1");
      out.push_back(f);
    }
  std::string numbers;
  for (int v = 0; v <= 40; v += step_cm) numbers += std::to_string(v) + " ";
  out.push_back(numbers);
  return out;
}

std::vector<std::string> AllCorrectiveSentences(SentenceSet set) {
  std::vector<std::string> out;
  for (const auto& t : set == SentenceSet::kTrain ? kCorrectiveTrain : kCorrectiveTest)
    for (int d = 0; d < kNumDirections; ++d) out.push_back(Fill(t, DirectionWord(static_cast<Direction>(d)), ""));
  return out;
}

std::vector<std::string> AdviceVocabularySentences() {
  std::vector<std::string> out = AllRestrictiveSentences(SentenceSet::kTrain);
  out.push_back(kAdviceSeparator);
  out.push_back(kAdviceSeparator);
  return out;
}

Vocabulary BuildVocabulary(const Split& train, int min_count, bool with_advice_words) {
  std::vector<std::vector<std::string>> sentences;
  sentences.reserve(train.examples.size());
  for (const auto& ex : train.examples) sentences.push_back(Tokenize(ex.instruction));
  if (with_advice_words)
    for (const auto& s : AdviceVocabularySentences()) sentences.push_back(Tokenize(s));
  return Vocabulary::Build(sentences, min_count);
}

}  // namespace blocks::learn
