#include "blocks/agent/study.h"

#include <algorithm>
#include <cctype>
#include <chrono>
#include <ctime>
#include <stdexcept>

#include "blocks/agent/convert.h"
#include "blocks/agent/episode.h"
#include "blocks/agent/success.h"
#include "blocks/agent/task.h"
#include "blocks/learn/grounding.h"
#include "text.h"

namespace blocks::agent {

using nlohmann::json;
using learn::Quantity;

namespace {

json Point(const Eigen::Vector3d& p) { return json::array({p.x(), p.y(), p.z()}); }

json Gold(const std::optional<GoldMove>& g) {
  if (!g) return nullptr;
  return {{"source", Point(g->source)}, {"target", Point(g->target)}, {"block", g->block}};
}

}  // namespace

std::string UtcTimestamp() {
  const auto now = std::chrono::system_clock::now();
  const std::time_t t = std::chrono::system_clock::to_time_t(now);
  const auto ms = std::chrono::duration_cast<std::chrono::milliseconds>(now.time_since_epoch()).count() % 1000;
  std::tm tm{};
  gmtime_r(&t, &tm);
  char buf[96];
  std::snprintf(buf, sizeof buf, "%04d-%02d-%02dT%02d:%02d:%02d.%03dZ", tm.tm_year + 1900, tm.tm_mon + 1, tm.tm_mday, tm.tm_hour,
                tm.tm_min, tm.tm_sec, static_cast<int>(ms));
  return buf;
}

json ToJson(const AdviceReading& r) {
  json cells = json::array();
  for (const learn::Region& c : r.cells) cells.push_back({c.x_min, c.x_max, c.z_min, c.z_max});
  json j = {{"text", r.text},
            {"kind", AdviceKindName(r.kind)},
            {"about", learn::QuantityName(r.about)},
            {"about_named", r.about_named},
            {"understood", r.understood},
            {"refusal", r.refusal},
            {"ignored_words", r.ignored_words},
            {"notes", r.notes},
            {"cells", cells}};
  if (r.corrected_from) j["corrected_from"] = Point(*r.corrected_from);
  if (r.corrected_to) j["corrected_to"] = Point(*r.corrected_to);
  return j;
}

AdviceReading ReadingOf(const Advice& advice) {
  AdviceReading r;
  r.text = advice.text();
  r.kind = advice.kind();
  r.about = advice.about;
  r.understood = true;
  if (advice.reading) {
    r.ignored_words = advice.reading->ignored;
    r.about_named = advice.reading->subject.named;
    r.notes = advice.reading->Summary();
  }
  if (advice.grounded != nullptr) {
    if (!r.notes.empty() && !advice.grounded->reason().empty()) r.notes += "; ";
    r.notes += advice.grounded->reason();
    if (r.kind == AdviceKind::kRestrictive) r.cells = learn::RegionCells(*advice.grounded, kReadingCells);
  } else if (r.kind == AdviceKind::kRestrictive) {
    r.notes += r.notes.empty() ? "" : "; ";
    r.notes += "read by the network itself (M4): no region to draw";
  }
  return r;
}

TypedAdviceRead ReadTypedAdvice(const ModelSet& models, const std::string& text, const MovePlan* plan) {
  const std::string t = Trim(text);
  const learn::AdviceReading words = learn::ReadAdviceText(t);
  const learn::Quantity about = words.subject.about;
  AdviceReading r;
  r.text = t;
  r.kind = KindOfText(t);
  r.about = about;
  r.about_named = words.subject.named;
  r.ignored_words = words.ignored;
  if (t.empty()) {
    r.refusal = "empty advice";
    return {r, std::nullopt};
  }
  // Exactly as the session will use it (ReadAdvice, its refusals included): a preview never
  // promises what "go" would refuse.
  try {
    AdviceText typed;
    typed.text = t;  // (typed: the reader gives its kind)
    Advice advice = ReadAdvice(models.Coordinate(about), typed, about);
    r = ReadingOf(advice);
    if (r.kind == AdviceKind::kCorrective && plan != nullptr && advice.grounded != nullptr) {
      const Eigen::Vector3d current = plan->of(about).point();
      r.corrected_from = current;
      r.corrected_to = advice.grounded->Corrected({current}).front();
    }
    return {r, std::move(advice)};
  } catch (const std::invalid_argument& e) {
    r.refusal = e.what();
  }
  return {r, std::nullopt};
}

StudySession::StudySession(const ModelSet& models, const learn::Split& split, int index, const FollowSettings& follow,
                           json identity, Sink sink)
    : models_(models),
      split_(&split),
      index_(index),
      session_(models, [&]() -> const learn::World& {
        if (index < 0 || index >= static_cast<int>(split.examples.size()))
          throw std::invalid_argument("index " + std::to_string(index) + " outside the " + split.name + " split (0.." +
                                      std::to_string(split.examples.size() - 1) + ")");
        return split.examples[static_cast<size_t>(index)].world;
      }(), follow),
      identity_(std::move(identity)),
      sink_(std::move(sink)) {
  const learn::Example& ex = board_example();
  for (const learn::Task& t : split.tasks)
    if (t.name == ex.task && t.line == ex.line) task_ = &t;
  if (task_ != nullptr) {
    task_move_ = static_cast<size_t>(ex.move);
    instruction_set_ = index - task_->moves[task_move_].begin;
  }
  json blocks = json::array();
  const learn::World w = WorldFromState(session_.simulator().State());
  for (int k = 0; k < w.num_blocks; ++k) blocks.push_back(Point(w.xyz.col(k)));
  Commit({{"event", "start"},
          {"models", models.dir().string()},
          {"model_name", models.name()},
          {"fingerprint", models.Fingerprint()},
          {"takes_advice", models.TakesAdvice()},
          {"board", {{"split", split.name}, {"index", index}, {"task", ex.task}, {"move", ex.move}, {"instruction_set", instruction_set_}}},
          {"blocks", blocks}});
}

std::optional<learn::Example> StudySession::CorpusMove() const {
  if (task_ == nullptr || task_move_ >= task_->moves.size()) return std::nullopt;
  const learn::Task::Move& tm = task_->moves[task_move_];
  const int set = std::min(instruction_set_, tm.end - tm.begin - 1);
  return TaskMoveOn(*split_, *task_, task_move_, WorldFromState(session_.simulator().State()), set);
}

std::optional<StudySession::RecordedMove> StudySession::Recorded() const {
  if (task_ == nullptr || task_move_ >= task_->moves.size()) return std::nullopt;
  const learn::Task::Move& tm = task_->moves[task_move_];
  RecordedMove r;
  r.before = task_->states[static_cast<size_t>(tm.start)];
  r.after = task_->states[static_cast<size_t>(tm.finish)];
  r.moved_block = tm.moved_block;
  const learn::World now = WorldFromState(session_.simulator().State());
  for (int k = 0; k < std::min(now.num_blocks, r.before.num_blocks); ++k) {
    const double d = (now.xyz.col(k) - r.before.xyz.col(k)).norm() / learn::kBlockSide;
    if (d > r.drift_block_lengths) {
      r.drift_block_lengths = d;
      r.drifted_block = k;
    }
  }
  return r;
}

json StudySession::PredictionJson() const {
  if (!session_.has_instruction()) return nullptr;
  const MovePlan& p = session_.plan();
  json advice = json::object();
  for (const auto q : learn::kQuantities) {
    json steps = json::array();
    for (const AdvisedStep& s : p.of(q).steps)
      steps.push_back({{"text", s.advice.text()}, {"kind", AdviceKindName(s.advice.kind())}, {"origin", AdviceOriginName(s.advice.given.origin)},
                       {"network", Point(s.network)}, {"point", Point(s.point)}, {"followed", s.followed}, {"moved", s.moved}});
    advice[learn::QuantityName(q)] = steps;
  }
  return {{"source", Point(p.source.point())},
          {"target", Point(p.target.point())},
          {"source_network", Point(p.source.unadvised.prediction)},
          {"target_network", Point(p.target.unadvised.prediction)},
          {"grasped_block", session_.GraspedBlock()},
          {"advice", advice}};
}

json StudySession::Instruct(const std::string& text, bool corpus) {
  std::string instruction = text;
  std::optional<GoldMove> gold;
  if (corpus) {
    const auto ex = CorpusMove();
    if (!ex) throw std::invalid_argument("the board's task has no recorded move left: type an instruction");
    instruction = ex->instruction;
    gold = GoldMove{ex->source, ex->target, ex->moved_block};
  }
  if (instruction.size() > kMaxInstructionChars)
    throw std::invalid_argument("the instruction is " + std::to_string(instruction.size()) + " characters long; at most " +
                                std::to_string(kMaxInstructionChars) + " are taken");
  session_.SetInstruction(instruction, gold);
  return {{"event", "instruction"},
          {"move", session_.moves()},
          {"text", session_.instruction()},
          {"from", corpus ? "corpus" : "typed"},
          {"gold", Gold(gold)},
          {"prediction", PredictionJson()}};
}

json StudySession::Advise(const std::string& text) {
  if (text.size() > kMaxAdviceTextChars)
    throw std::invalid_argument("the advice is " + std::to_string(text.size()) + " characters long; at most " +
                                std::to_string(kMaxAdviceTextChars) + " are taken");
  if (!session_.has_instruction()) throw std::invalid_argument("advice needs an instruction first");
  const json before = PredictionJson();
  const std::string t = Trim(text);
  if (Lower(t) == "retry") {
    json e = {{"event", "retry"}, {"move", session_.moves()}, {"text", t}, {"before", before}};
    std::optional<Advice> a;
    try {
      a = session_.Retry();
    } catch (const std::invalid_argument& err) {
      e["used"] = false;
      e["refusal"] = err.what();
      e["after"] = before;
      return e;
    }
    e["used"] = a.has_value();
    if (!a) e["refusal"] = "every quadrant has been tried; give advice or a new instruction";
    if (a) {
      e["advice"] = a->text();
      e["reading"] = ToJson(ReadingOf(*a));
    }
    e["after"] = PredictionJson();
    return e;
  }
  TypedAdviceRead read = ReadTypedAdvice(models_, t, &session_.plan());
  json e = {{"event", "advice"}, {"move", session_.moves()}, {"text", t}, {"before", before}};
  bool used = false;
  if (read.advice) {
    try {
      session_.Apply(std::move(*read.advice));
      used = true;
    } catch (const std::invalid_argument& err) {
      read.reading.refusal = err.what();
      read.reading.understood = false;
    }
  }
  e["reading"] = ToJson(read.reading);
  e["used"] = used;
  e["after"] = PredictionJson();
  return e;
}

AdviceReading StudySession::Preview(const std::string& text) const {
  if (text.size() > kMaxAdviceTextChars)
    throw std::invalid_argument("the advice is " + std::to_string(text.size()) + " characters long; at most " +
                                std::to_string(kMaxAdviceTextChars) + " are taken");
  return ReadTypedAdvice(models_, text, session_.has_instruction() ? &session_.plan() : nullptr).reading;
}

json StudySession::Go(Frames frames, Session::Executed* executed) {
  Session::Executed x = session_.Execute(frames);
  json e = {{"event", "go"}, {"move", session_.moves() - 1}, {"record", ToJson(x.record)}};
  if (x.record.gold) ++task_move_;  // the corpus's move was made: the task's next one follows
  if (executed != nullptr) *executed = std::move(x);
  return e;
}

json StudySession::End(const std::string& reason) { return {{"event", "end"}, {"reason", reason}, {"moves", session_.moves()}}; }

void StudySession::Commit(json event) {
  event["seq"] = seq_++;
  event["time"] = UtcTimestamp();
  for (const auto& [k, v] : identity_.items()) event[k] = v;
  sink_(event);
}

json SummarizeStudyLog(const std::vector<json>& lines) {
  json out = {{"started", ""}, {"last", ""}, {"ended", nullptr}, {"board", nullptr}, {"models", ""}, {"model_name", ""},
              {"events", 0}, {"moves", 0}, {"instructions", 0}, {"advice", 0}, {"advice_used", 0}, {"advice_refused", 0},
              {"retries", 0}, {"gold_moves", 0}, {"fallen", 0}, {"other_lines", 0}};
  double source = 0, target = 0, placement = 0;
  int gold = 0;
  std::vector<MoveRecord> gold_records;  // for the success rate (success.h)
  for (const json& l : lines) {
    if (!l.is_object() || !l.contains("event") || !l["event"].is_string()) {
      out["other_lines"] = out["other_lines"].get<int>() + 1;
      continue;
    }
    auto bump = [&](const char* k) { out[k] = out[k].get<int>() + 1; };
    bump("events");
    const std::string ev = l["event"];
    if (l.contains("time") && l["time"].is_string()) {
      if (out["started"] == "") out["started"] = l["time"];
      out["last"] = l["time"];
    }
    if (ev == "start") {
      out["board"] = l.value("board", json(nullptr));
      out["models"] = l.value("models", "");
      out["model_name"] = l.value("model_name", "");
    } else if (ev == "instruction") {
      bump("instructions");
    } else if (ev == "advice" || ev == "retry") {
      bump(ev == "advice" ? "advice" : "retries");
      if (l.value("used", false)) bump("advice_used");
      else bump("advice_refused");
    } else if (ev == "go") {
      bump("moves");
      const json& r = l.value("record", json::object());
      if (r.contains("physics") && r["physics"].is_object()) out["fallen"] = out["fallen"].get<int>() + r["physics"].value("fallen", 0);
      if (r.contains("model_error") && r["model_error"].is_object()) {
        ++gold;
        source += r["model_error"].value("source", 0.0);
        target += r["model_error"].value("target", 0.0);
        placement += r["physics"].value("placement_error_vs_gold", 0.0);
        try {
          gold_records.push_back(MoveRecordFromJson(r));
        } catch (const std::exception&) {
          // (a record the reader refuses counts in the means, as before, but not in the rate)
        }
      }
    } else if (ev == "end") {
      out["ended"] = l.value("reason", "");
    }
  }
  out["gold_moves"] = gold;
  out["source_error_mean"] = gold > 0 ? json(source / gold) : json(nullptr);
  out["target_error_mean"] = gold > 0 ? json(target / gold) : json(nullptr);
  out["placement_error_mean"] = gold > 0 ? json(placement / gold) : json(nullptr);
  // Each move of a session is one instruction: its own cluster.
  out["success"] = nullptr;
  out["right_block"] = nullptr;
  if (!gold_records.empty()) {
    const learn::Clusters singles = learn::SingletonClusters(static_cast<int>(gold_records.size()));
    out["success"] = RateJson(EstimateRate(SuccessPoints(gold_records), singles));
    out["right_block"] = RateJson(EstimateRate(RightBlockPoints(gold_records), singles));
  }
  return out;
}

}  // namespace blocks::agent
