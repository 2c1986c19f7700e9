#include "serve/server.h"

#include <arpa/inet.h>
#include <sys/socket.h>
#include <sys/stat.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <condition_variable>
#include <cstdio>
#include <deque>
#include <fstream>
#include <functional>
#include <future>
#include <map>
#include <mutex>
#include <random>
#include <regex>
#include <shared_mutex>
#include <sstream>
#include <stdexcept>
#include <thread>
#include <vector>

#include <nlohmann/json.hpp>

#include "blocks/agent/convert.h"
#include "blocks/learn/json_strict.h"
#include "blocks/agent/scene.h"
#include "blocks/agent/study.h"
#include "blocks/learn/data.h"
#include "common/files.h"
#include "common/util.h"
#include "media/episode_images.h"
#include "serve/page.h"

// Last: it brings <resolv.h>, whose macro _res breaks Eigen headers included after it.
#include <httplib.h>

namespace blocks::tools::serve {

namespace fs = std::filesystem;
using nlohmann::json;

bool IsLoopback(const std::string& address) {
  if (address == "localhost" || address == "::1" || address == "[::1]") return true;
  in_addr a4{};
  if (::inet_pton(AF_INET, address.c_str(), &a4) == 1) return (ntohl(a4.s_addr) >> 24) == 127;
  return false;
}

namespace {

int HexDigit(char c) {
  if (c >= '0' && c <= '9') return c - '0';
  if (c >= 'a' && c <= 'f') return c - 'a' + 10;
  if (c >= 'A' && c <= 'F') return c - 'A' + 10;
  return -1;
}

// Whether `inner` (canonical) lies in `root` (canonical), component by component.
bool Within(const fs::path& root, const fs::path& inner) {
  auto r = root.begin(), i = inner.begin();
  for (; r != root.end(); ++r, ++i)
    if (i == inner.end() || *i != *r) return false;
  return true;
}

}  // namespace

std::optional<fs::path> ResolveServedPath(const fs::path& root, const std::string& raw_target, const std::string& prefix,
                                          std::string* why) {
  auto refuse = [&](const std::string& w) -> std::optional<fs::path> {
    if (why != nullptr) *why = w;
    return std::nullopt;
  };
  std::string raw = raw_target.substr(0, raw_target.find('?'));
  if (raw.compare(0, prefix.size(), prefix) != 0) return refuse("outside " + prefix);
  raw = raw.substr(prefix.size());
  // Decode, refusing what could name another folder once decoded: an encoded '/', '\\' or NUL.
  std::vector<std::string> segments(1);
  for (size_t i = 0; i < raw.size(); ++i) {
    char c = raw[i];
    if (c == '%') {
      const int hi = i + 2 < raw.size() ? HexDigit(raw[i + 1]) : -1;
      const int lo = i + 2 < raw.size() ? HexDigit(raw[i + 2]) : -1;
      if (hi < 0 || lo < 0) return refuse("malformed percent-encoding");
      c = static_cast<char>(hi * 16 + lo);
      i += 2;
      if (c == '/' || c == '\\') return refuse("an encoded slash");
      if (c == '\0') return refuse("an encoded NUL");
    } else if (c == '/') {
      segments.emplace_back();
      continue;
    }
    if (c == '\\') return refuse("a backslash");
    if (static_cast<unsigned char>(c) < 0x20 || c == 0x7f) return refuse("a control character");
    segments.back() += c;
  }
  fs::path rel;
  for (const std::string& s : segments) {
    if (s.empty()) continue;
    if (s == "." || s == "..") return refuse("a '.' or '..' segment");
    if (s[0] == '.') return refuse("a hidden name");
    rel /= s;
  }
  std::error_code ec;
  const fs::path real_root = fs::canonical(root, ec);
  if (ec) return refuse("the served folder is gone");
  fs::path candidate = real_root / rel;
  if (rel.empty() || fs::is_directory(candidate, ec)) candidate /= "index.html";
  const fs::path real = fs::canonical(candidate, ec);
  if (ec) return refuse("no such file");
  if (!Within(real_root, real)) return refuse("outside the served folder");
  if (!fs::is_regular_file(real, ec)) return refuse("not a file");
  return real;
}

namespace {

const char* ContentType(const fs::path& p) {
  static const std::map<std::string, const char*> kTypes = {
      {".html", "text/html; charset=utf-8"}, {".js", "text/javascript; charset=utf-8"}, {".css", "text/css; charset=utf-8"},
      {".png", "image/png"}, {".gif", "image/gif"}, {".jpg", "image/jpeg"}, {".svg", "image/svg+xml"},
      {".json", "application/json"}, {".jsonl", "application/x-ndjson"}, {".txt", "text/plain; charset=utf-8"},
      {".md", "text/plain; charset=utf-8"}};
  const auto it = kTypes.find(p.extension().string());
  return it == kTypes.end() ? "application/octet-stream" : it->second;
}

void Reply(httplib::Response& res, int status, const json& body) {
  res.status = status;
  res.set_header("Cache-Control", "no-store");
  // Invalid UTF-8 (a parser's message quoting the bad bytes) is replaced, never thrown.
  res.set_content(body.dump(-1, ' ', false, json::error_handler_t::replace), "application/json");
}
void Error(httplib::Response& res, int status, const std::string& message) { Reply(res, status, {{"error", message}}); }

// An HTTP answer other than 200 from deep inside a handler.
struct HttpError : std::runtime_error {
  HttpError(int s, const std::string& m) : std::runtime_error(m), status(s) {}
  int status;
};

// Jobs that run moves and draw, on `workers` threads each with its own renderer (an OSMesa
// context serves one thread at a time); at most `capacity` wait.
class WorkPool {
 public:
  using Job = std::function<void(render::Renderer&)>;
  WorkPool(int workers, int capacity) : capacity_(static_cast<size_t>(capacity)) {
    for (int i = 0; i < workers; ++i) threads_.emplace_back([this] { Work(); });
  }
  ~WorkPool() { Shutdown(); }
  // False when `capacity` jobs wait already, or the pool is shutting down.
  bool Submit(Job job, std::future<void>* done) {
    std::packaged_task<void(render::Renderer&)> task(std::move(job));
    *done = task.get_future();
    {
      const std::lock_guard<std::mutex> lock(mu_);
      if (stopping_ || queue_.size() >= capacity_) return false;
      queue_.push_back(std::move(task));
    }
    cv_.notify_one();
    return true;
  }
  // Finishes the jobs already queued, then joins.
  void Shutdown() {
    {
      const std::lock_guard<std::mutex> lock(mu_);
      stopping_ = true;
    }
    cv_.notify_all();
    for (auto& t : threads_)
      if (t.joinable()) t.join();
  }
  size_t waiting() const {
    const std::lock_guard<std::mutex> lock(mu_);
    return queue_.size();
  }

 private:
  void Work() {
    render::Renderer renderer;
    for (;;) {
      std::packaged_task<void(render::Renderer&)> task;
      {
        std::unique_lock<std::mutex> lock(mu_);
        cv_.wait(lock, [&] { return stopping_ || !queue_.empty(); });
        if (queue_.empty()) return;
        task = std::move(queue_.front());
        queue_.pop_front();
      }
      task(renderer);
    }
  }
  size_t capacity_;
  mutable std::mutex mu_;
  std::condition_variable cv_;
  std::deque<std::packaged_task<void(render::Renderer&)>> queue_;
  std::vector<std::thread> threads_;
  bool stopping_ = false;
};

constexpr int kRejectThreads = 2;      // threads that answer connections over the bound with a 503
constexpr int kListenBacklog = 1024;  // connections the kernel holds before accept (capped by net.core.somaxconn)

// Set on the threads that answer connections over the bound: such a connection gets a 503 at once.
thread_local bool t_over_connection_bound = false;

// httplib's connection queue with a bound: `threads` serve connections and at most `capacity` wait
// for them. A connection past that is answered by one of `reject_threads` threads with a 503 and
// Retry-After (the pre-routing handler reads t_over_connection_bound), so a client of a full server
// hears why; only when `reject_capacity` of those wait too does accepting pause (the kernel's
// backlog holds the rest) instead of queueing without end.
class ConnectionQueue : public httplib::TaskQueue {
 public:
  ConnectionQueue(int threads, int capacity, int reject_threads, int reject_capacity)
      : capacity_(static_cast<size_t>(capacity)), reject_capacity_(static_cast<size_t>(reject_capacity)) {
    for (int i = 0; i < threads; ++i) threads_.emplace_back([this] { Work(&jobs_, false); });
    for (int i = 0; i < reject_threads; ++i) threads_.emplace_back([this] { Work(&rejects_, true); });
  }
  void enqueue(std::function<void()> fn) override {
    {
      std::unique_lock<std::mutex> lock(mu_);
      space_.wait(lock, [&] { return jobs_.size() < capacity_ || rejects_.size() < reject_capacity_ || stopping_; });
      (jobs_.size() < capacity_ ? jobs_ : rejects_).push_back(std::move(fn));
    }
    ready_.notify_all();  // (the two kinds of thread wait on one variable)
  }
  void shutdown() override {
    {
      const std::lock_guard<std::mutex> lock(mu_);
      stopping_ = true;
    }
    ready_.notify_all();
    space_.notify_all();
    for (auto& t : threads_) t.join();
  }

 private:
  void Work(std::deque<std::function<void()>>* queue, bool over_bound) {
    t_over_connection_bound = over_bound;
    for (;;) {
      std::function<void()> fn;
      {
        std::unique_lock<std::mutex> lock(mu_);
        ready_.wait(lock, [&] { return stopping_ || !queue->empty(); });
        if (queue->empty()) return;
        fn = std::move(queue->front());
        queue->pop_front();
      }
      space_.notify_one();
      fn();
    }
  }
  size_t capacity_, reject_capacity_;
  std::mutex mu_;
  std::condition_variable ready_, space_;
  std::deque<std::function<void()>> jobs_, rejects_;
  std::vector<std::thread> threads_;
  bool stopping_ = false;
};

// A session being run: its study session, its log, its images.
struct LiveSession {
  std::string id, participant, split;
  fs::path folder;  // SESSIONS/<participant>/<id>/: the images
  std::unique_ptr<LineLog> log;
  std::unique_ptr<agent::StudySession> study;
  std::mutex busy;  // one request at a time
  std::chrono::steady_clock::time_point last_used = std::chrono::steady_clock::now();
  int images = 0;
  std::string last_board;  // the latest board image's name
  bool ended = false;
  json last_event;
};

bool ValidParticipant(const std::string& p) {
  if (p.empty() || p.size() > 64) return false;
  return std::all_of(p.begin(), p.end(), [](char c) { return std::isalnum(static_cast<unsigned char>(c)) || c == '_' || c == '-'; });
}

std::string NewSessionId(std::mt19937_64& rng) {
  const std::string t = agent::UtcTimestamp();  // 2026-12-17T22:31:29.123Z
  std::string stamp;
  for (char c : t.substr(0, 19))
    if (std::isdigit(static_cast<unsigned char>(c))) stamp += c;
  char suffix[16];
  std::snprintf(suffix, sizeof suffix, "%08llx", static_cast<unsigned long long>(rng() & 0xffffffffULL));
  return stamp.substr(0, 8) + "-" + stamp.substr(8) + "-" + suffix;
}

json PointJson(const Eigen::Vector3d& p) { return json::array({p.x(), p.y(), p.z()}); }

}  // namespace

struct Server::Impl {
  ServeOptions o;
  fs::path sessions_root;
  std::optional<agent::ModelSet> models;
  std::map<std::string, learn::Split> splits;
  std::unique_ptr<WorkPool> pool;
  httplib::Server http;
  int listen_fd = -1;  // the listening socket, as httplib's socket options see it
  std::shared_mutex sessions_mu;
  std::map<std::string, std::shared_ptr<LiveSession>> sessions;
  std::mutex rng_mu;
  std::mt19937_64 rng;
  std::atomic<bool> stopping{false};

  explicit Impl(ServeOptions options) : o(std::move(options)), rng(o.seed) {}

  // --- the session's steps, run on a worker -------------------------------------------------

  std::string ImageName(LiveSession& s, const char* ext) {
    char name[32];
    std::snprintf(name, sizeof name, "i%04d%s", s.images++, ext);
    return name;
  }
  // The URL path of an image in the session's folder.
  std::string ImageUrl(const LiveSession& s, const std::string& name) const {
    return "/files/" + s.participant + "/" + s.id + "/" + name;
  }

  render::RenderOptions ViewOptions(render::View view) const {
    render::RenderOptions ro;
    ro.width = ro.height = o.image_size;
    ro.view = view;
    return ro;
  }

  // A board with its marks and advice regions: the top view with the caption and the markers'
  // legend beside the perspective view without them (as episode.png draws its rows).
  render::Image Sheet(render::Renderer& r, const sim::WorldModel& wm, const sim::WorldState& state, const agent::SceneMarks& marks,
                      const agent::MovePlan* plan, const std::vector<std::string>& caption) const {
    render::Scene scene = agent::EpisodeScene(wm, state, marks, plan, caption);
    const render::Image top = r.Render(scene, ViewOptions(render::View::kTop));
    scene.caption.clear();
    scene.legend.clear();
    return render::SideBySide({top, r.Render(scene, ViewOptions(render::View::kPerspective))});
  }

  // The board as it stands with the current prediction and advice regions, top beside perspective.
  std::string DrawPrediction(render::Renderer& r, LiveSession& s, const std::string& label) {
    const agent::Session& session = s.study->session();
    agent::SceneMarks marks;
    const agent::MovePlan* plan = nullptr;
    std::vector<std::string> caption;
    if (session.has_instruction()) {
      plan = &session.plan();
      marks.source = plan->source.point();
      marks.target = plan->target.point();
      marks.highlighted = session.GraspedBlock();
      caption.push_back(label + ": " + session.instruction());
      for (const auto q : learn::kQuantities)
        for (const auto& st : plan->of(q).steps)
          caption.push_back(std::string(learn::QuantityName(q)) + " " + agent::AdviceKindName(st.advice.kind()) + " advice: " + st.advice.text());
    } else {
      caption.push_back(label);
    }
    const auto& sim = session.simulator();
    const std::string name = ImageName(s, ".png");
    render::WritePng(s.folder / name, Sheet(r, sim.model(), sim.State(), marks, plan, caption), {{"Instruction", session.instruction()}});
    return name;
  }

  // Commits the event with its images; returns what the page reads.
  json CommitWithImages(LiveSession& s, json event, const json& images) {
    json urls = json::object();
    if (images.contains("board")) s.last_board = images["board"];
    for (const auto& [k, v] : images.items()) {
      event["images"][k] = s.participant + "/" + s.id + "/" + v.get<std::string>();
      urls[k] = ImageUrl(s, v.get<std::string>());
    }
    s.study->Commit(event);
    s.last_event = event;
    json out = StateJson(s);
    out["event"] = event;
    out["images"] = urls;
    return out;
  }

  json StateJson(const LiveSession& s) const {
    const agent::StudySession& st = *s.study;
    const learn::Example& ex = st.board_example();
    json corpus = nullptr, blocks = json::array();
    const learn::World w = agent::WorldFromState(st.session().simulator().State());
    for (int k = 0; k < w.num_blocks; ++k) blocks.push_back(PointJson(w.xyz.col(k)));
    if (const auto move = st.CorpusMove()) corpus = {{"instruction", move->instruction}, {"task_move", move->move}};
    return {{"session", s.id},
            {"participant", s.participant},
            {"board", {{"split", s.split}, {"index", st.index()}, {"task", ex.task}, {"move", st.task_move()}}},
            {"moves", st.session().moves()},
            {"corpus", corpus},
            {"instruction", st.session().has_instruction() ? json(st.session().instruction()) : json(nullptr)},
            {"prediction", st.PredictionJson()},
            {"ended", s.ended},
            {"blocks", blocks},
            {"images", s.last_board.empty() ? json::object() : json{{"board", ImageUrl(s, s.last_board)}}},
            {"log", "/files/" + s.participant + "/" + s.id + ".jsonl"}};
  }

  // --- HTTP ----------------------------------------------------------------------------------

  json Body(const httplib::Request& req) const {
    if (req.body.empty()) return json::object();
    json j;
    try {
      j = learn::ParseJsonStrict(req.body);
    } catch (const std::exception& e) {
      throw HttpError(400, std::string("the request body is not JSON: ") + e.what());
    }
    if (!j.is_object()) throw HttpError(400, "the request body is not a JSON object");
    return j;
  }
  static std::string TextField(const json& body, const char* key, bool required) {
    if (!body.contains(key)) {
      if (required) throw HttpError(400, std::string("the request has no \"") + key + "\"");
      return "";
    }
    if (!body[key].is_string()) throw HttpError(400, std::string("\"") + key + "\" is not a string");
    return body[key].get<std::string>();
  }
  static void CheckLength(const std::string& text, size_t limit, const char* what) {
    const size_t n = text.size();
    if (n > limit)
      throw HttpError(413, std::string("the ") + what + " is " + std::to_string(n) + " characters long; at most " +
                               std::to_string(limit) + " are taken");
  }

  std::shared_ptr<LiveSession> Find(const std::string& id) {
    std::shared_lock<std::shared_mutex> lock(sessions_mu);
    const auto it = sessions.find(id);
    if (it == sessions.end()) throw HttpError(404, "no live session \"" + id + "\" (ended, or never started)");
    return it->second;
  }

  // Runs `step` for session `id` on a worker: one request per session at a time (409 when busy),
  // 503 when the work queue is full.
  void OnSession(const httplib::Request& req, httplib::Response& res,
                 const std::function<json(LiveSession&, render::Renderer&)>& step) {
    const std::shared_ptr<LiveSession> s = Find(req.matches[1]);
    std::unique_lock<std::mutex> busy(s->busy, std::try_to_lock);
    if (!busy.owns_lock()) throw HttpError(409, "the session is still working on the previous request");
    if (s->ended) throw HttpError(404, "session \"" + s->id + "\" has ended");
    s->last_used = std::chrono::steady_clock::now();
    json out;
    std::future<void> done;
    using Clock = std::chrono::steady_clock;
    const Clock::time_point queued = Clock::now();
    Clock::time_point began;
    if (!pool->Submit([&](render::Renderer& r) {
          began = Clock::now();
          out = step(*s, r);
        }, &done)) {
      res.set_header("Retry-After", "1");
      throw HttpError(503, "the server is busy (" + std::to_string(o.queue) + " requests wait already); try again in a second");
    }
    done.get();  // rethrows the step's exception
    // Where the time went (the load benchmark reads it): waiting for a worker, then the step itself.
    out["timing"] = {{"queue_s", std::chrono::duration<double>(began - queued).count()},
                     {"work_s", std::chrono::duration<double>(Clock::now() - began).count()}};
    Reply(res, 200, out);
  }

  void Route() {
    http.set_payload_max_length(64 * 1024);
    http.set_keep_alive_timeout(2);
    http.set_keep_alive_max_count(1000);
    http.set_read_timeout(10);
    http.set_write_timeout(10);
    http.set_socket_options([this](socket_t sock) {
      httplib::default_socket_options(sock);
      listen_fd = sock;
    });
    const int threads = o.http_threads, backlog = o.http_threads * 4;
    http.new_task_queue = [threads, backlog] { return new ConnectionQueue(threads, backlog, kRejectThreads, backlog); };
    http.set_default_headers({{"X-Content-Type-Options", "nosniff"}, {"Referrer-Policy", "no-referrer"}});
    http.set_exception_handler([](const httplib::Request&, httplib::Response& res, std::exception_ptr ep) {
      try {
        std::rethrow_exception(ep);
      } catch (const HttpError& e) {
        Error(res, e.status, e.what());
      } catch (const std::invalid_argument& e) {
        Error(res, 400, e.what());
      } catch (const std::exception& e) {
        Error(res, 500, e.what());
      } catch (...) {
        Error(res, 500, "unknown error");
      }
    });
    http.set_error_handler([](const httplib::Request& req, httplib::Response& res) {
      if (!res.body.empty()) return;
      if (res.status == 413) return Error(res, 413, "the request body is over 64 KB");
      if (res.status == 404) return Error(res, 404, "no such page: " + req.path);
      Error(res, res.status, "request refused (HTTP " + std::to_string(res.status) + ")");
    });
    http.set_pre_routing_handler([this, bound = threads + backlog](const httplib::Request& req, httplib::Response& res) {
      if (t_over_connection_bound) {
        res.set_header("Retry-After", "1");
        res.set_header("Connection", "close");  // (its thread is for refusals: the client should not keep it)
        Error(res, 503, "the server is busy (" + std::to_string(bound) + " connections open already); try again in a second");
        return httplib::Server::HandlerResponse::Handled;
      }
      return Authorize(req, res) ? httplib::Server::HandlerResponse::Unhandled : httplib::Server::HandlerResponse::Handled;
    });
    if (!o.results.empty()) {
      auto serve = [this](const httplib::Request& req, httplib::Response& res) { ServeFile(o.results, req.target, "/", res); };
      http.Get(".*", serve);
      auto read_only = [](const httplib::Request&, httplib::Response& res) { Error(res, 405, "a results folder is served read-only"); };
      http.Post(".*", read_only);
      http.Put(".*", read_only);
      http.Delete(".*", read_only);
      return;
    }
    http.Get("/", [](const httplib::Request&, httplib::Response& res) { ServePage(res, "index.html"); });
    http.Get("/sessions", [](const httplib::Request&, httplib::Response& res) { ServePage(res, "index.html"); });
    http.Get("/(app\\.js|style\\.css)", [](const httplib::Request& req, httplib::Response& res) { ServePage(res, req.matches[1]); });
    http.Get("/files/.*", [this](const httplib::Request& req, httplib::Response& res) {
      ServeFile(sessions_root, req.target, "/files/", res);
    });
    http.Get("/api/info", [this](const httplib::Request&, httplib::Response& res) { Reply(res, 200, Info()); });
    http.Get("/api/sessions", [this](const httplib::Request&, httplib::Response& res) { Reply(res, 200, ListSessions()); });
    http.Post("/api/sessions", [this](const httplib::Request& req, httplib::Response& res) { Start(req, res); });
    http.Get("/api/sessions/([A-Za-z0-9-]+)", [this](const httplib::Request& req, httplib::Response& res) {
      const auto s = Find(req.matches[1]);
      std::lock_guard<std::mutex> busy(s->busy);
      Reply(res, 200, StateJson(*s));
    });
    http.Post("/api/sessions/([A-Za-z0-9-]+)/instruction", [this](const httplib::Request& req, httplib::Response& res) {
      const json body = Body(req);
      const bool corpus = body.contains("corpus") && body["corpus"].is_boolean() && body["corpus"].get<bool>();
      if (body.contains("corpus") && !body["corpus"].is_boolean()) throw HttpError(400, "\"corpus\" is not true or false");
      const std::string text = TextField(body, "text", !corpus);
      CheckLength(text, agent::kMaxInstructionChars, "instruction");
      OnSession(req, res, [&](LiveSession& s, render::Renderer& r) {
        json e = s.study->Instruct(text, corpus);
        return CommitWithImages(s, e, {{"board", DrawPrediction(r, s, "prediction")}});
      });
    });
    http.Post("/api/sessions/([A-Za-z0-9-]+)/read", [this](const httplib::Request& req, httplib::Response& res) {
      const json body = Body(req);
      const std::string text = TextField(body, "text", true);
      CheckLength(text, agent::kMaxAdviceTextChars, "advice");
      const auto s = Find(req.matches[1]);
      std::unique_lock<std::mutex> busy(s->busy, std::try_to_lock);
      if (!busy.owns_lock()) throw HttpError(409, "the session is still working on the previous request");
      Reply(res, 200, agent::ToJson(s->study->Preview(text)));
    });
    http.Post("/api/sessions/([A-Za-z0-9-]+)/advice", [this](const httplib::Request& req, httplib::Response& res) {
      const std::string text = TextField(Body(req), "text", true);
      CheckLength(text, agent::kMaxAdviceTextChars, "advice");
      OnSession(req, res, [&](LiveSession& s, render::Renderer& r) {
        json e = s.study->Advise(text);
        json images = json::object();
        if (e["used"].get<bool>()) images["board"] = DrawPrediction(r, s, "advised");
        return CommitWithImages(s, e, images);
      });
    });
    http.Post("/api/sessions/([A-Za-z0-9-]+)/go", [this](const httplib::Request& req, httplib::Response& res) {
      OnSession(req, res, [&](LiveSession& s, render::Renderer& r) {
        agent::Session::Executed x;
        json e = s.study->Go(agent::Frames::kAnimate, &x);
        const sim::WorldModel& wm = s.study->session().simulator().model();
        const agent::SceneMarks marks = agent::MarksOf(x.record);
        const std::vector<std::string> caption = EpisodeCaption(x.record, "after");
        const std::string png = ImageName(s, ".png"), gif = ImageName(s, ".gif");
        render::WritePng(s.folder / png, Sheet(r, wm, x.after, marks, &x.plan, caption),
                         {{"Instruction", x.record.instruction}, {"Episode", agent::ToJson(x.record).dump()}});
        render::WriteGif(s.folder / gif, AnimateMove(r, wm, x.frames, x.record, &x.plan, "move " + std::to_string(x.record.index + 1), o.gif_size));
        return CommitWithImages(s, e, {{"board", png}, {"animation", gif}});
      });
    });
    http.Post("/api/sessions/([A-Za-z0-9-]+)/end", [this](const httplib::Request& req, httplib::Response& res) {
      const auto s = Find(req.matches[1]);
      std::lock_guard<std::mutex> busy(s->busy);
      EndSession(*s, "ended by the participant");
      Reply(res, 200, StateJson(*s));
    });
  }

  static void ServePage(httplib::Response& res, const std::string& name) {
    const PageFile* f = FindPageFile(name);
    if (f == nullptr) return Error(res, 404, "no such page");
    res.set_header("Cache-Control", "no-cache");
    res.set_content(reinterpret_cast<const char*>(f->data), f->size, ContentType(name));
  }

  static void ServeFile(const fs::path& root, const std::string& target, const std::string& prefix, httplib::Response& res) {
    std::string why;
    const auto file = ResolveServedPath(root, target, prefix, &why);
    if (!file) {
      const bool missing = why == "no such file" || why == "not a file";
      return Error(res, missing ? 404 : 400, (missing ? "not found: " : "refused: ") + why);
    }
    std::ifstream in(*file, std::ios::binary);
    std::ostringstream text;
    text << in.rdbuf();
    if (!in) return Error(res, 404, "not found: cannot read the file");
    res.set_header("Cache-Control", "no-cache");
    res.set_content(text.str(), ContentType(*file));
  }

  bool Authorize(const httplib::Request& req, httplib::Response& res) {
    if (o.token.empty()) return true;
    auto same = [&](const std::string& given) {  // constant time in the token's length
      if (given.size() != o.token.size()) return false;
      unsigned char diff = 0;
      for (size_t i = 0; i < given.size(); ++i) diff |= static_cast<unsigned char>(given[i] ^ o.token[i]);
      return diff == 0;
    };
    const std::string auth = req.get_header_value("Authorization");
    if (auth.rfind("Bearer ", 0) == 0 && same(auth.substr(7))) return true;
    const std::string cookies = req.get_header_value("Cookie");
    for (size_t at = cookies.find("blocks_token="); at != std::string::npos; at = cookies.find("blocks_token=", at + 1)) {
      if (at != 0 && cookies[at - 1] != ' ' && cookies[at - 1] != ';') continue;
      const size_t from = at + 13;
      if (same(cookies.substr(from, cookies.find(';', from) - from))) return true;
    }
    if (req.method == "GET" && req.has_param("token") && same(req.get_param_value("token"))) {
      // The link a participant is given: the token becomes a cookie, and the address loses it.
      res.set_header("Set-Cookie", "blocks_token=" + o.token + "; HttpOnly; SameSite=Strict; Path=/");
      res.set_redirect(req.path, 303);
      return false;
    }
    Error(res, 401, "this server needs its token: open the address you were given (…/?token=…) or send "
                    "\"Authorization: Bearer TOKEN\"");
    return false;
  }

  json Info() const {
    json splits_json = json::object();
    for (const auto& [name, s] : splits) splits_json[name] = s.examples.size();
    return {{"models", models->dir().string()},
            {"model_name", models->name()},
            {"takes_advice", models->TakesAdvice()},
            {"restrictive", models->restrictive() != nullptr},
            {"corrective", models->corrective() != nullptr},
            {"splits", splits_json},
            {"limits", {{"instruction_chars", agent::kMaxInstructionChars}, {"advice_chars", agent::kMaxAdviceTextChars},
                        {"sessions", o.max_sessions}, {"queue", o.queue}}},
            {"live_sessions", sessions.size()}};
  }

  void Start(const httplib::Request& req, httplib::Response& res) {
    const json body = Body(req);
    const std::string participant = TextField(body, "participant", true);
    if (!ValidParticipant(participant))
      throw HttpError(400, "participant \"" + participant.substr(0, 80) + "\": 1 to 64 letters, digits, '_' or '-'");
    const std::string split = body.contains("split") ? TextField(body, "split", false) : "test";
    const auto sp = splits.find(split);
    if (sp == splits.end()) throw HttpError(400, "split \"" + split.substr(0, 40) + "\": train, dev or test");
    const int n = static_cast<int>(sp->second.examples.size());
    int index = -1;
    if (body.contains("index") && !body["index"].is_null()) {
      if (!body["index"].is_number_integer()) throw HttpError(400, "\"index\" is not a whole number");
      const auto i = body["index"].get<int64_t>();
      if (i < 0 || i >= n) throw HttpError(400, "index " + std::to_string(i) + " outside the " + split + " split (0.." + std::to_string(n - 1) + ")");
      index = static_cast<int>(i);
    } else {
      const std::lock_guard<std::mutex> lock(rng_mu);
      index = std::uniform_int_distribution<int>(0, n - 1)(rng);
    }
    EndIdle();
    auto s = std::make_shared<LiveSession>();
    s->participant = participant;
    s->split = split;
    {
      const std::lock_guard<std::mutex> lock(rng_mu);
      s->id = NewSessionId(rng);
    }
    {
      std::unique_lock<std::shared_mutex> lock(sessions_mu);
      if (stopping) throw HttpError(503, "the server is stopping");
      if (static_cast<int>(sessions.size()) >= o.max_sessions) {
        res.set_header("Retry-After", "10");
        throw HttpError(503, std::to_string(o.max_sessions) + " sessions are live already (--max-sessions); end one or try later");
      }
      sessions[s->id] = s;  // reserved; filled below under its own lock
    }
    std::lock_guard<std::mutex> busy(s->busy);
    try {
      const fs::path dir = sessions_root / participant;
      fs::create_directories(dir / s->id);
      s->folder = dir / s->id;
      s->log = std::make_unique<LineLog>(dir / (s->id + ".jsonl"), o.sync);
      LineLog* log = s->log.get();
      agent::FollowSettings follow;
      follow.enabled = !o.no_follow;
      s->study = std::make_unique<agent::StudySession>(
          *models, sp->second, index, follow, json{{"participant", participant}, {"session", s->id}},
          [log](const json& line) { log->Append(line.dump()); });
    } catch (...) {
      std::unique_lock<std::shared_mutex> lock(sessions_mu);
      sessions.erase(s->id);
      throw;
    }
    json out = StateJson(*s);
    std::future<void> done;
    std::string board;
    if (pool->Submit([&](render::Renderer& r) { board = DrawPrediction(r, *s, "the board"); }, &done)) {
      done.get();
      s->last_board = board;
      out["images"] = {{"board", ImageUrl(*s, board)}};
    }
    Reply(res, 200, out);
  }

  // Writes the session's end line; it stays listed (sessions page) but takes no more requests.
  void EndSession(LiveSession& s, const std::string& reason) {
    if (s.ended || !s.study) return;
    s.study->Commit(s.study->End(reason));
    s.ended = true;
    std::unique_lock<std::shared_mutex> lock(sessions_mu);
    sessions.erase(s.id);
  }

  void EndIdle() {
    std::vector<std::shared_ptr<LiveSession>> idle;
    {
      std::shared_lock<std::shared_mutex> lock(sessions_mu);
      const auto now = std::chrono::steady_clock::now();
      for (const auto& [id, s] : sessions)
        if (std::chrono::duration<double>(now - s->last_used).count() > o.idle_minutes * 60) idle.push_back(s);
    }
    for (const auto& s : idle) {
      std::unique_lock<std::mutex> busy(s->busy, std::try_to_lock);
      if (busy.owns_lock()) EndSession(*s, "idle for " + std::to_string(static_cast<int>(o.idle_minutes)) + " minutes");
    }
  }

  // Every session log in the folder with its figures (agent::SummarizeStudyLog), newest first.
  json ListSessions() const {
    json rows = json::array();
    std::error_code ec;
    for (const auto& p : fs::directory_iterator(sessions_root, ec)) {
      if (!p.is_directory() || !ValidParticipant(p.path().filename().string())) continue;
      for (const auto& f : fs::directory_iterator(p.path(), ec)) {
        if (f.path().extension() != ".jsonl") continue;
        std::ifstream in(f.path());
        std::vector<json> lines;
        int torn = 0;
        std::string text;
        while (std::getline(in, text)) {
          try {
            lines.push_back(json::parse(text));
          } catch (const json::exception&) {
            ++torn;
          }
        }
        json row = agent::SummarizeStudyLog(lines);
        row["participant"] = p.path().filename().string();
        row["session"] = f.path().stem().string();
        row["log"] = "/files/" + p.path().filename().string() + "/" + f.path().filename().string();
        row["unreadable_lines"] = torn;
        row["live"] = sessions.count(f.path().stem().string()) > 0;
        rows.push_back(row);
      }
    }
    std::sort(rows.begin(), rows.end(), [](const json& a, const json& b) { return a.value("started", "") > b.value("started", ""); });
    return {{"sessions", rows}};
  }
};

Server::Server(ServeOptions options) : impl_(std::make_unique<Impl>(std::move(options))) {
  Impl& m = *impl_;
  const ServeOptions& o = m.o;
  if (!o.token.empty() && o.token.size() < 8) throw std::invalid_argument("--token: at least 8 characters");
  if (!o.token.empty() && o.token.find_first_of(" ;,\"\\\r\n\t") != std::string::npos)
    throw std::invalid_argument("--token: no spaces, quotes, ';', ',' or backslashes");
  if (o.token.empty() && !IsLoopback(o.bind))
    throw std::invalid_argument("--bind " + o.bind + " is not a loopback address: serving it to other machines needs --token");
  if (o.models.empty() == o.results.empty()) throw std::invalid_argument("give --models DIR (sessions) or --results DIR (a viewer)");
  if (!o.results.empty()) {
    if (!fs::is_directory(o.results)) throw std::runtime_error(o.results + ": not a folder");
    if (!fs::exists(fs::path(o.results) / "index.html"))
      throw std::runtime_error(o.results + ": no index.html (write the viewer first: blocks view " + o.results + ")");
  } else {
    agent::LoadOptions lo;
    lo.threads = 1;  // many sessions share the cores; a prediction takes a core's turn
    lo.corrective_file = o.corrective;
    lo.advisor_dir = o.advisor;
    lo.allow_unfinished = o.allow_unfinished;
    m.models.emplace(agent::ModelSet::Load(o.models, lo));
    const fs::path data = ResolveData(o.data);
    for (const char* s : {"train", "dev", "test"}) m.splits.emplace(s, learn::LoadSplit(data, s));
    MakeOutputDirectory(o.sessions);
    m.sessions_root = fs::canonical(o.sessions);
    m.pool = std::make_unique<WorkPool>(o.workers, o.queue);
  }
  m.Route();
}

Server::~Server() = default;

int Server::Bind() {
  Impl& m = *impl_;
  const int port = m.o.port == 0 ? m.http.bind_to_any_port(m.o.bind) : (m.http.bind_to_port(m.o.bind, m.o.port) ? m.o.port : -1);
  if (port < 0) throw std::runtime_error("cannot listen on " + m.o.bind + ":" + std::to_string(m.o.port) + " (in use, or not an address of this machine)");
  // httplib listens with a backlog of 5: 20 clients connecting at once overflowed it, and the
  // kernel then dropped or (rarely) reset connections. Listening again only enlarges the backlog.
  if (m.listen_fd < 0 || ::listen(m.listen_fd, kListenBacklog) != 0)
    throw std::runtime_error("cannot enlarge the listen backlog of " + m.o.bind + ":" + std::to_string(port) + " to " +
                             std::to_string(kListenBacklog));
  return port;
}

void Server::Run() {
  Impl& m = *impl_;
  m.http.listen_after_bind();
  // Stopped: the connections in flight are done (httplib joins its threads), so no step runs now.
  if (m.pool) m.pool->Shutdown();
  std::vector<std::shared_ptr<LiveSession>> live;
  {
    std::shared_lock<std::shared_mutex> lock(m.sessions_mu);
    for (const auto& [id, s] : m.sessions) live.push_back(s);
  }
  for (const auto& s : live) {
    std::lock_guard<std::mutex> busy(s->busy);
    m.EndSession(*s, "server stopped");
  }
}

void Server::Stop() {
  impl_->stopping = true;
  impl_->http.stop();
}

}  // namespace blocks::tools::serve
