#include "blocks/learn/advice_reader.h"

#include <algorithm>
#include <cctype>
#include <set>

#include "blocks/learn/grounding.h"
#include "blocks/learn/tokenizer.h"

namespace blocks::learn {

namespace {

using Words = std::vector<std::string>;

bool In(const std::set<std::string>& s, const std::string& w) { return s.count(w) > 0; }
bool IsWord(const std::string& t) { return !t.empty() && (std::isalnum(static_cast<unsigned char>(t[0])) || static_cast<unsigned char>(t[0]) >= 0x80); }

// Words a reading uses without naming anything (not listed as ignored).
const std::set<std::string> kFunctionWords = {"the", "a", "an", "is", "are", "it", "its", "in", "on", "at", "of", "to",
                                              "s", "be", "and", "into", "onto", "there", "here"};
const std::set<std::string> kNegations = {"not", "no", "never", "nowhere", "except", "outside", "without",
                                          "neither", "nor", "anywhere"};
const std::set<std::string> kContracted = {"isn", "doesn", "aren", "won", "can", "don", "wasn", "shouldn", "couldn"};
const std::set<std::string> kInterjections = {"no", "nope", "wrong", "nah", "incorrect"};
// After these, "up" and "down" are verb particles ("wind up in", "set it down in", "pick up the").
const std::set<std::string> kParticleHeads = {"wind", "winds", "wound", "end", "ends", "ended", "pick", "picks", "set",
                                              "sets", "line", "lines", "look", "looks", "put", "puts", "sit", "sits",
                                              "lay", "lays", "turn", "turns", "show", "shows", "settle", "settles"};
// Between a particle's head and the particle.
const std::set<std::string> kParticleObjects = {"it", "them", "this", "that", "back", "one"};
// Before these, "up" and "down" say where, not which way ("way up in the top left", "down at the bottom").
const std::set<std::string> kParticleFollowers = {"in", "at", "on", "near", "into", "onto", "by", "over", "off", "there",
                                                  "here", "the", "inside", "within", "somewhere", "top", "bottom",
                                                  "beside", "next", "against", "along"};
// Before these, "right" is an intensifier ("right in the upper left", "right at the bottom").
const std::set<std::string> kIntensified = {"in", "at", "on", "there", "here", "by", "next", "near", "above", "below",
                                            "beside", "into", "onto", "over", "under", "inside", "against", "up", "down"};
// ... unless it follows one of these ("on the right at the bottom", "more to the right in ...").
const std::set<std::string> kNotIntensifier = {"the", "to", "toward", "towards", "more", "further", "farther", "bit",
                                               "little", "slightly", "and", "far"};
// After "the" and one of these, a lone "left" or "right" is a side of the board, not a direction.
const std::set<std::string> kLocative = {"on", "at", "in", "along", "over", "near", "by"};
// A lone "left" or "right" before one of these is a side of the board ("the left side").
const std::set<std::string> kRegionNouns = {"side", "half", "part", "area", "region", "quadrant", "corner", "hand",
                                            "edge", "of", "sides", "portion", "section"};
// ... and after a determiner before one of these ("the left block": the block on the left; but
// "move it left one block" is a direction).
const std::set<std::string> kBlockNouns = {"block", "blocks", "one", "ones", "stack", "tower", "cube", "pile"};
const std::set<std::string> kDeterminers = {"the", "that", "this", "a"};
// After these, a lone "left" or "right" says where it is ("the target is right"), not which way.
const std::set<std::string> kCopulas = {"is", "s", "are", "sits", "lies", "was"};
// Verbs that are also region words, at a clause's start before an object ("Lower the block into ...").
const std::set<std::string> kObjects = {"it", "the", "this", "that", "them", "a"};
// An instruction starts with one of these and speaks of two blocks.
const std::set<std::string> kMoveVerbs = {"move", "put", "place", "stack", "set", "slide", "take", "pick", "drop",
                                          "push", "shift", "bring", "grab", "lift", "carry", "transfer", "position", "lay"};
const std::set<std::string> kBlockWords = {"block", "blocks", "cube", "cubes", "box", "boxes", "stack", "stacks", "tower",
                                           "towers", "one", "ones", "it", "them", "leftmost", "rightmost", "topmost",
                                           "bottommost", "other", "pile"};
const std::set<std::string> kLeadIns = {"please", "now", "ok", "okay", "then", "so", "just", "and", "first", "next"};
// A correction's verbs ("move it up toward the top" is a correction, its region the direction's goal).
const std::set<std::string> kCorrectionVerbs = {"move", "shift", "push", "nudge", "slide", "scoot", "go", "bring", "drag"};

// A word that says where along an axis: vertical +1 (top) / -1 (bottom), horizontal -1 (left) / +1 (right).
struct Axis {
  int vertical = 0, horizontal = 0;
};
std::optional<Axis> RegionWord(const std::string& w) {
  if (w == "top" || w == "upper") return Axis{1, 0};
  if (w == "bottom" || w == "lower") return Axis{-1, 0};
  if (w == "left") return Axis{0, -1};
  if (w == "right") return Axis{0, 1};
  return std::nullopt;
}


RegionName RegionFrom(int v, int h) {
  if (v > 0) return h < 0 ? RegionName::kUpperLeft : h > 0 ? RegionName::kUpperRight : RegionName::kTop;
  if (v < 0) return h < 0 ? RegionName::kLowerLeft : h > 0 ? RegionName::kLowerRight : RegionName::kBottom;
  return h < 0 ? RegionName::kLeft : RegionName::kRight;
}

// One clause (no "or"): its region, or its direction, or why refused.
struct Clause {
  int v = 0, h = 0;            // the region's axes (0: not said)
  bool region = false;
  std::vector<Direction> directions;
  std::string refusal;
  std::set<size_t> used;       // token positions that took part
  std::vector<std::string> mentions;  // the region phrases, as said
};

bool ParticleAt(const Words& t, size_t i) {
  // "up" / "down" before a locative or a determiner: where, not which way.
  if (i + 1 < t.size() && In(kParticleFollowers, t[i + 1])) return true;
  // After a phrasal verb, with at most two object words between.
  for (size_t back = 1; back <= 3 && back <= i; ++back) {
    const std::string& w = t[i - back];
    if (In(kParticleHeads, w)) return true;
    if (!In(kParticleObjects, w)) break;
  }
  return false;
}

Clause ReadClause(const Words& t, size_t begin, size_t end) {
  Clause c;
  // Each token's role.
  enum class Role { kOther, kRegion, kDirection };
  std::vector<Role> role(t.size(), Role::kOther);
  std::vector<Axis> axis(t.size());
  for (size_t i = begin; i < end; ++i) {
    const std::string& w = t[i];
    const std::string prev = i > begin ? t[i - 1] : "", next = i + 1 < end ? t[i + 1] : "";
    if (w == "up" || w == "down") {
      if (ParticleAt(t, i)) continue;  // a verb particle: ignored
      role[i] = Role::kDirection;
      axis[i] = Axis{w == "up" ? 1 : -1, 0};
      continue;
    }
    const auto a = RegionWord(w);
    if (!a) continue;
    // "Lower the block into the left corner": a verb.
    if (w == "lower" && (i == begin || In(kLeadIns, prev)) && In(kObjects, next)) continue;
    // "on top of", "on top": a preposition.
    if (w == "top" && prev == "on" && (next == "of" || next.empty() || !IsWord(next))) continue;
    // "right in the corner": an intensifier; "..., right?": a tag question.
    if (w == "right" && In(kIntensified, next) && !In(kNotIntensifier, prev)) continue;
    if (w == "right" && prev == "," && next == "?" && i + 2 >= end) continue;
    role[i] = Role::kRegion;
    axis[i] = *a;
  }
  // A lone "left" / "right" (no other region word beside it) is a direction unless it is a side
  // of the board ("on the left", "the left side", "left of centre").
  for (size_t i = begin; i < end; ++i) {
    if (role[i] != Role::kRegion || axis[i].horizontal == 0) continue;
    const bool beside = (i > begin && role[i - 1] == Role::kRegion) || (i + 1 < end && role[i + 1] == Role::kRegion);
    if (beside) continue;
    const std::string next = i + 1 < end ? t[i + 1] : "";
    const bool side = In(kRegionNouns, next) || (i >= begin + 2 && t[i - 1] == "the" && In(kLocative, t[i - 2])) ||
                      (i > begin && In(kCopulas, t[i - 1])) || (i > begin && In(kDeterminers, t[i - 1]) && In(kBlockNouns, next));
    if (!side) role[i] = Role::kDirection;
  }
  // Region mentions: runs of region words. A run that says both ends of an axis contradicts itself.
  std::vector<Axis> runs;
  for (size_t i = begin; i < end;) {
    if (role[i] != Role::kRegion) {
      ++i;
      continue;
    }
    Axis run;
    std::string said;
    size_t j = i;
    for (; j < end && role[j] == Role::kRegion; ++j) {
      const Axis& a = axis[j];
      said += (said.empty() ? "" : " ") + t[j];
      if ((a.vertical && run.vertical && a.vertical != run.vertical) || (a.horizontal && run.horizontal && a.horizontal != run.horizontal))
        c.refusal = "contradiction";  // the message, with the whole run, below
      if (a.vertical) run.vertical = a.vertical;
      if (a.horizontal) run.horizontal = a.horizontal;
      c.used.insert(j);
    }
    if (!c.refusal.empty()) {
      c.refusal = "it contradicts itself (\"" + said + "\"): a region is one of upper or lower, and one of left or right";
      return c;
    }
    runs.push_back(run);
    c.mentions.push_back(said);
    i = j;
  }
  // Mentions that agree make one region ("left side, near the top" is the upper left); two that
  // disagree are two regions.
  for (const Axis& r : runs) {
    if ((r.vertical && c.v && r.vertical != c.v) || (r.horizontal && c.h && r.horizontal != c.h)) {
      std::string names;
      for (const auto& m : c.mentions) names += (names.empty() ? "" : ", ") + m;
      c.refusal = "it names two regions (" + names + "): say one, or join them with \"or\"";
      return c;
    }
    if (r.vertical) c.v = r.vertical;
    if (r.horizontal) c.h = r.horizontal;
  }
  c.region = !runs.empty();
  for (size_t i = begin; i < end; ++i) {
    if (role[i] != Role::kDirection) continue;
    const Axis& a = axis[i];
    const Direction d = a.vertical > 0 ? Direction::kUp : a.vertical < 0 ? Direction::kDown : a.horizontal < 0 ? Direction::kLeft : Direction::kRight;
    if (std::find(c.directions.begin(), c.directions.end(), d) == c.directions.end()) c.directions.push_back(d);
    c.used.insert(i);
  }
  if (c.directions.size() >= 2) {
    std::string names;
    for (const auto d : c.directions) names += (names.empty() ? "" : ", ") + std::string(DirectionWord(d));
    c.refusal = "it names two directions (" + names + "): say one";
    return c;
  }
  if (c.region && !c.directions.empty()) {
    // "Move it up toward the top": a correction whose region is the way it goes.
    const Direction d = c.directions[0];
    const bool same_way = (d == Direction::kUp && c.v > 0 && c.h == 0) || (d == Direction::kDown && c.v < 0 && c.h == 0) ||
                          (d == Direction::kLeft && c.h < 0 && c.v == 0) || (d == Direction::kRight && c.h > 0 && c.v == 0);
    size_t first = begin;
    while (first < end && (!IsWord(t[first]) || In(kLeadIns, t[first]))) ++first;
    if (same_way && first < end && In(kCorrectionVerbs, t[first])) {
      c.region = false;
      return c;
    }
    c.refusal = std::string("it names both a region (") + RegionPhrase(RegionFrom(c.v, c.h)) + ") and a direction (" +
                DirectionWord(d) + "): say where it is, or which way to move it";
  }
  return c;
}

}  // namespace

const char* ReadingKindName(ReadingKind k) {
  switch (k) {
    case ReadingKind::kRegion: return "region";
    case ReadingKind::kCorrection: return "correction";
    case ReadingKind::kSquare: return "square";
    case ReadingKind::kRefused: return "refused";
  }
  return "?";
}

AdviceReading ReadAdviceText(const std::string& text, bool squares) {
  AdviceReading r;
  r.subject = ReadAdviceSubject(text);
  const Words t = TokenizeAdvice(text);
  std::set<size_t> used;
  auto finish = [&](AdviceReading out) {
    for (size_t i = 0; i < t.size(); ++i)
      if (IsWord(t[i]) && !used.count(i) && !In(kFunctionWords, t[i]) && t[i] != "target" && t[i] != "block" && t[i] != "source" &&
          std::find(out.ignored.begin(), out.ignored.end(), t[i]) == out.ignored.end())
        out.ignored.push_back(t[i]);
    return out;
  };
  auto refuse = [&](std::string why) {
    r.kind = ReadingKind::kRefused;
    r.refusal = std::move(why);
    return finish(r);
  };
  if (t.empty()) return refuse("empty advice");
  if (text.size() > GroundedAdvice::kMaxAdviceChars)
    return refuse("advice is longer than " + std::to_string(GroundedAdvice::kMaxAdviceChars) + " characters");
  // "No, the lower left.": an interjection, not a negation.
  size_t start = 0;
  if (t.size() >= 2 && In(kInterjections, t[0]) && (t[1] == "," || t[1] == "." || t[1] == "!" || t[1] == ";")) start = 2;
  for (size_t i = start; i < t.size(); ++i) {
    const bool contraction = i + 2 < t.size() && In(kContracted, t[i]) && t[i + 1] == "'" && t[i + 2] == "t";
    if (In(kNegations, t[i]) || contraction)
      return refuse("it negates (\"" + (contraction ? t[i] + "'t" : t[i]) +
                    "\"): advice says where the block or target is, or which way to move it");
  }
  // An instruction: a move verb first, and two blocks ("Stack the block on the top right block.").
  {
    size_t first = start;
    while (first < t.size() && (!IsWord(t[first]) || In(kLeadIns, t[first]))) ++first;
    int blocks = 0;
    for (size_t i = first; i < t.size(); ++i) blocks += In(kBlockWords, t[i]);
    if (first < t.size() && In(kMoveVerbs, t[first]) && blocks >= 2) {
      r.instruction = true;
      return refuse("it reads like an instruction (\"" + t[first] +
                    "\" and two blocks), not advice: advice says where the block or target is (\"the target is in the "
                    "lower left\") or which way to move it (\"move it left\")");
    }
  }
  // Clauses joined by "or" are a choice of regions.
  std::vector<std::pair<size_t, size_t>> clauses = {{start, start}};
  for (size_t i = start; i < t.size(); ++i) {
    if (t[i] == "or") {
      clauses.back().second = i;
      clauses.emplace_back(i + 1, i + 1);
    }
  }
  clauses.back().second = t.size();
  std::vector<Clause> read;
  for (const auto& [b, e] : clauses) {
    read.push_back(ReadClause(t, b, e));
    used.insert(read.back().used.begin(), read.back().used.end());
    if (!read.back().refusal.empty()) return refuse(read.back().refusal);
  }
  if (read.size() > 1) {
    for (const Clause& c : read) {
      if (!c.directions.empty()) return refuse("corrective advice names one direction, not a choice of directions");
      if (!c.region) return refuse("\"or\" joins no two regions");
    }
    r.kind = ReadingKind::kRegion;
    for (const Clause& c : read) {
      const RegionName n = RegionFrom(c.v, c.h);
      if (std::find(r.regions.begin(), r.regions.end(), n) == r.regions.end()) r.regions.push_back(n);
    }
    return finish(r);
  }
  const Clause& c = read.front();
  if (c.region) {
    r.kind = ReadingKind::kRegion;
    r.regions = {RegionFrom(c.v, c.h)};
    return finish(r);
  }
  if (!c.directions.empty()) {
    r.kind = ReadingKind::kCorrection;
    r.direction = c.directions.front();
    return finish(r);
  }
  if (squares && std::find(t.begin(), t.end(), "x") != t.end() && std::find(t.begin(), t.end(), "z") != t.end()) {
    r.kind = ReadingKind::kSquare;
    for (size_t i = 0; i < t.size(); ++i) used.insert(i);
    return finish(r);
  }
  r.no_content = true;
  return refuse(std::string("no region or direction word (left, right, top, bottom, upper, lower, up, down") +
                (squares ? "; or a square's centre: x, z)" : ")"));
}

std::string AdviceReading::Summary() const {
  switch (kind) {
    case ReadingKind::kRegion: {
      std::string s;
      for (const auto n : regions) s += (s.empty() ? "the " : " or the ") + std::string(RegionPhrase(n));
      return s;
    }
    case ReadingKind::kCorrection: return std::string("move it ") + DirectionWord(*direction);
    case ReadingKind::kSquare: return "a square by its centre";
    case ReadingKind::kRefused: return "refused: " + refusal;
  }
  return "?";
}

std::string AdviceReading::Describe() const {
  std::string s = Summary();
  if (!ignored.empty()) {
    s += " (ignored: ";
    for (size_t i = 0; i < ignored.size(); ++i) s += (i ? ", " : "") + ignored[i];
    s += ")";
  }
  return s;
}

std::string AdviceReading::Restated() const {
  if (kind == ReadingKind::kCorrection) return std::string("Move it ") + DirectionWord(*direction) + ".";
  if (kind != ReadingKind::kRegion) return "";
  std::string s = subject.named ? std::string("The ") + (subject.about == Quantity::kSource ? "block" : "target") + " is in the "
                                : std::string("In the ");
  for (size_t i = 0; i < regions.size(); ++i) s += (i ? " or the " : "") + std::string(RegionPhrase(regions[i]));
  return s + ".";
}

RegionSet AdviceReading::Regions() const {
  RegionSet s;
  for (const auto n : regions) s.parts.push_back(RegionOf(n));
  return s;
}

bool IsLanguageSentence(const std::string& text) {
  static const std::set<std::string> kSentences = [] {
    std::set<std::string> s;
    for (const auto set : {SentenceSet::kTrain, SentenceSet::kTest}) {
      for (auto& x : AllRestrictiveSentences(set)) s.insert(x);
      for (auto& x : AllCorrectiveSentences(set)) s.insert(x);
    }
    return s;
  }();
  const auto b = text.find_first_not_of(" \t\r\n");
  if (b == std::string::npos) return false;
  return kSentences.count(text.substr(b, text.find_last_not_of(" \t\r\n") - b + 1)) > 0;
}

double RegionAgreement(const GroundedAdvice& grounded, const RegionSet& regions) {
  std::vector<Eigen::Vector3d> probes;
  const int n = 20;
  for (int i = 0; i < n; ++i)
    for (int j = 0; j < n; ++j)
      probes.emplace_back(-kBoardHalf + (i + 0.5) * 2 * kBoardHalf / n, 0.0762, -kBoardHalf + (j + 0.5) * 2 * kBoardHalf / n);
  const auto inside = grounded.InsideProbability(probes);
  int agree = 0;
  for (size_t k = 0; k < probes.size(); ++k) agree += (inside[k] > 0.5) == regions.Contains(probes[k]);
  return static_cast<double>(agree) / static_cast<double>(probes.size());
}

TypedAdvice GroundTypedAdvice(const std::string& text, const GroundingModel* restrictive, const GroundingModel* corrective) {
  TypedAdvice a;
  a.reading = ReadAdviceText(text, restrictive != nullptr && restrictive->config.centred_squares);
  if (a.reading.kind == ReadingKind::kRefused) {
    a.refusal = a.reading.refusal;
    return a;
  }
  const bool is_corrective = a.reading.kind == ReadingKind::kCorrection;
  const GroundingModel* model = is_corrective ? corrective : restrictive;
  if (model == nullptr) {
    a.missing_model = true;
    a.refusal = std::string(is_corrective ? "corrective" : "restrictive") + " advice needs a " +
                (is_corrective ? "corrective" : "restrictive") + " grounding model";
    return a;
  }
  // The language's own sentences as they are; anything else in the words of what was read.
  a.grounded_text = a.reading.kind == ReadingKind::kSquare || IsLanguageSentence(text) ? text : a.reading.Restated();
  auto g = std::make_shared<const GroundedAdvice>(*model, a.grounded_text);
  if (!g->understood()) {
    a.refusal = g->reason();
    return a;
  }
  if (a.reading.kind == ReadingKind::kRegion) {
    const double agree = RegionAgreement(*g, a.reading.Regions());
    if (agree < 0.8) {
      a.refusal = "the grounding model does not read it as " + a.reading.Summary() + " (it agrees on " +
                  std::to_string(static_cast<int>(100 * agree)) + "% of the board)";
      return a;
    }
  }
  a.grounded = std::move(g);
  return a;
}

}  // namespace blocks::learn
