#include "serve/server.h"

#include <arpa/inet.h>
#include <sys/random.h>
#include <sys/socket.h>
#include <sys/stat.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <condition_variable>
#include <cstdio>
#include <cstring>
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
#include <string_view>
#include <thread>
#include <vector>

#include <nlohmann/json.hpp>

#include "blocks/agent/convert.h"
#include "blocks/learn/json_strict.h"
#include "blocks/agent/scene.h"
#include "blocks/agent/study.h"
#include "blocks/learn/data.h"
#include "common/files.h"
#include "common/folder.h"
#include "common/util.h"
#include "media/episode_images.h"
#include "serve/http_front.h"
#include "serve/page.h"
#include "serve/request_reader.h"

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

}  // namespace

std::optional<std::string> ServedRelativePath(const std::string& raw_target, const std::string& prefix, std::string* why) {
  auto refuse = [&](const std::string& w) -> std::optional<std::string> {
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
  std::string rel;
  for (const std::string& seg : segments) {
    if (seg.empty()) continue;
    if (seg == "." || seg == "..") return refuse("a '.' or '..' segment");
    if (seg[0] == '.') return refuse("a hidden name");
    rel += (rel.empty() ? "" : "/") + seg;
  }
  return rel;
}

std::optional<std::string> ReadServedFile(const Folder& root, const std::string& raw_target, const std::string& prefix,
                                          std::string* why, std::string* name) {
  const std::optional<std::string> rel = ServedRelativePath(raw_target, prefix, why);
  if (!rel) return std::nullopt;
  return root.ReadFile(*rel, kMaxServedFileBytes, why, name);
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

constexpr int kListenBacklog = 1024;
// A board within this of the recorded one (every block, block lengths) is the board the corpus's
// instruction was written for (replay's own tolerance for a gold move at rest as recorded).
constexpr double kAsRecordedBlockLengths = 0.25;  // connections the kernel holds before accept (capped by net.core.somaxconn)

// The HTTP library's request processing without its sockets: the front (HttpFront) reads each
// request whole and hands it here.
class RequestProcessor : public httplib::Server {
 public:
  bool Process(httplib::Stream& stream, bool close_connection, bool* connection_closed) {
    return process_request(stream, close_connection, *connection_closed, nullptr);
  }
};

// A request already read, as the library's stream: reads come from its bytes, writes are kept for
// the front to deliver.
class BufferStream : public httplib::Stream {
 public:
  BufferStream(const std::string& request, const Peer& peer) : in_(request), peer_(peer) {}
  bool is_readable() const override { return at_ < in_.size(); }
  bool is_writable() const override { return true; }
  ssize_t read(char* ptr, size_t size) override {
    const size_t n = std::min(size, in_.size() - at_);
    std::memcpy(ptr, in_.data() + at_, n);
    at_ += n;
    return static_cast<ssize_t>(n);
  }
  ssize_t write(const char* ptr, size_t size) override {
    // The front has said "100 Continue" already, when the body was awaited.
    if (out_.empty() && std::string_view(ptr, size).rfind("HTTP/1.1 100 ", 0) == 0) return static_cast<ssize_t>(size);
    out_.append(ptr, size);
    return static_cast<ssize_t>(size);
  }
  void get_remote_ip_and_port(std::string& ip, int& port) const override {
    ip = peer_.remote_ip;
    port = peer_.remote_port;
  }
  void get_local_ip_and_port(std::string& ip, int& port) const override {
    ip = peer_.local_ip;
    port = peer_.local_port;
  }
  socket_t socket() const override { return peer_.fd; }
  std::string TakeOutput() { return std::move(out_); }

 private:
  const std::string& in_;
  const Peer& peer_;
  size_t at_ = 0;
  std::string out_;
};

// A session being run: its study session, its log, its images.
struct LiveSession {
  std::string id, participant, split;
  std::string key;  // the capability to act on the session: given to its creator only
  std::optional<Folder> folder;  // SESSIONS/<participant>/<id>/: the images
  std::unique_ptr<LineLog> log;
  std::unique_ptr<agent::StudySession> study;
  std::mutex busy;  // one request at a time
  std::chrono::steady_clock::time_point last_used = std::chrono::steady_clock::now();
  int images = 0;
  std::string last_board;  // the latest board image's name
  std::string last_goal;   // the recorded goal of the move now ("" past the task's end)
  bool ended = false;
  json last_event;
};

bool ValidParticipant(const std::string& p) {
  if (p.empty() || p.size() > 64) return false;
  return std::all_of(p.begin(), p.end(), [](char c) { return std::isalnum(static_cast<unsigned char>(c)) || c == '_' || c == '-'; });
}

// `bytes` from the OS's random source, as hex.
std::string RandomHex(size_t bytes) {
  std::vector<unsigned char> r(bytes);
  size_t got = 0;
  while (got < bytes) {
    const ssize_t n = ::getrandom(r.data() + got, bytes - got, 0);
    if (n < 0 && errno == EINTR) continue;
    if (n <= 0) throw std::runtime_error(std::string("getrandom: ") + std::strerror(errno));
    got += static_cast<size_t>(n);
  }
  std::string hex;
  char two[3];
  for (const unsigned char c : r) {
    std::snprintf(two, sizeof two, "%02x", c);
    hex += two;
  }
  return hex;
}

// "20261217-223129-" and 64 random bits: sortable by time, never the same in two servers.
std::string NewSessionId() {
  const std::string t = agent::UtcTimestamp();  // 2026-12-17T22:31:29.123Z
  std::string stamp;
  for (char c : t.substr(0, 19))
    if (std::isdigit(static_cast<unsigned char>(c))) stamp += c;
  return stamp.substr(0, 8) + "-" + stamp.substr(8) + "-" + RandomHex(8);
}

// Whether two secrets are equal, in time independent of where they differ.
bool SameSecret(const std::string& given, const std::string& secret);

// Where the token link sends the browser: its own path on this server, never "//other.host/".
std::string SafeRedirect(const std::string& path) {
  const size_t at = path.find_first_not_of('/');
  const std::string rest = at == std::string::npos ? "" : path.substr(at);
  for (const char c : rest)
    if (!std::isalnum(static_cast<unsigned char>(c)) && c != '/' && c != '.' && c != '_' && c != '-') return "/";
  return "/" + rest;
}

bool SameSecret(const std::string& given, const std::string& secret) {
  if (given.size() != secret.size() || secret.empty()) return false;
  unsigned char diff = 0;
  for (size_t i = 0; i < given.size(); ++i) diff |= static_cast<unsigned char>(given[i] ^ secret[i]);
  return diff == 0;
}

json PointJson(const Eigen::Vector3d& p) { return json::array({p.x(), p.y(), p.z()}); }

}  // namespace

struct Server::Impl {
  ServeOptions o;
  std::optional<Folder> sessions_root, results_root;
  std::optional<agent::ModelSet> models;
  std::map<std::string, learn::Split> splits;
  std::unique_ptr<WorkPool> pool;
  RequestProcessor http;
  int listen_fd = -1;  // the listening socket, as httplib's socket options see it
  int port = 0;
  std::unique_ptr<HttpFront> front;
  std::shared_mutex sessions_mu;
  std::map<std::string, std::shared_ptr<LiveSession>> sessions;
  std::mutex rng_mu;
  std::mt19937_64 rng;  // the random boards (seeded: a study can be repeated)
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
      marks.predicted = false;  // (nothing predicted yet: no marks at the board's centre)
      caption.push_back(label);
    }
    const auto& sim = session.simulator();
    const std::string name = ImageName(s, ".png");
    s.folder->WriteFile(name, render::EncodePng(Sheet(r, sim.model(), sim.State(), marks, plan, caption), {{"Instruction", session.instruction()}}));
    return name;
  }

  // The corpus's goal for the move now, as its instruction's writer saw it: the recorded board
  // after the move, top view, the moved block highlighted. "" past the task's last move.
  std::string DrawGoal(render::Renderer& r, LiveSession& s) {
    const auto rec = s.study->Recorded();
    if (!rec) return "";
    const auto& sim = s.study->session().simulator();
    sim::WorldState goal = sim.State();
    for (size_t k = 0; k < goal.blocks.size() && static_cast<int>(k) < rec->after.num_blocks; ++k) {
      goal.blocks[k].position = agent::ToSim(rec->after.xyz.col(static_cast<int>(k)));
      goal.blocks[k].orientation = sim::Quat{};
    }
    agent::SceneMarks marks;
    marks.predicted = false;
    marks.highlighted = rec->moved_block;
    marks.highlight_label = "the block this move moves";
    render::Scene scene = agent::EpisodeScene(sim.model(), goal, marks, nullptr,
                                              {"the goal: the recorded board after move " + std::to_string(s.study->task_move() + 1)});
    const std::string name = ImageName(s, ".png");
    s.folder->WriteFile(name, render::EncodePng(r.Render(scene, ViewOptions(render::View::kTop))));
    s.last_goal = name;
    return name;
  }

  // A step's event has changed the session already: it is committed whatever happens to its
  // images. `draw` writes them and returns their names; when it fails (a full disk) the line says
  // so ("images_error") and the answer too. When the line itself cannot be written, the session
  // ends there (a state no line records must not be acted on) and the answer is 500 saying so.
  json CommitStep(LiveSession& s, json event, const std::function<json()>& draw) {
    json images = json::object(), urls = json::object();
    try {
      images = draw();
    } catch (const std::exception& e) {
      event["images_error"] = e.what();
    }
    if (images.contains("board")) s.last_board = images["board"];
    for (const auto& [k, v] : images.items()) {
      event["images"][k] = s.participant + "/" + s.id + "/" + v.get<std::string>();
      urls[k] = ImageUrl(s, v.get<std::string>());
    }
    try {
      s.study->Commit(event);
    } catch (const std::exception& e) {
      s.ended = true;
      {
        std::unique_lock<std::shared_mutex> lock(sessions_mu);
        sessions.erase(s.id);
      }
      throw HttpError(500, std::string("the session's log cannot be written (") + e.what() +
                               "): the session has ended here; start a new one");
    }
    s.last_event = event;
    json out = StateJson(s);
    out["event"] = event;
    out["images"] = urls;
    if (event.contains("images_error")) out["images_error"] = event["images_error"];
    return out;
  }

  json StateJson(const LiveSession& s) const {
    const agent::StudySession& st = *s.study;
    const learn::Example& ex = st.board_example();
    json corpus = nullptr, blocks = json::array();
    const learn::World w = agent::WorldFromState(st.session().simulator().State());
    for (int k = 0; k < w.num_blocks; ++k) blocks.push_back(PointJson(w.xyz.col(k)));
    if (const auto move = st.CorpusMove()) {
      corpus = {{"instruction", move->instruction}, {"task_move", move->move}};
      if (const auto rec = st.Recorded())
        corpus["board"] = {{"drift_block_lengths", rec->drift_block_lengths},
                           {"drifted_block", rec->drifted_block},
                           {"as_recorded", rec->drift_block_lengths <= kAsRecordedBlockLengths}};
    }
    json images = json::object();
    if (!s.last_board.empty()) images["board"] = ImageUrl(s, s.last_board);
    if (!s.last_goal.empty()) images["goal"] = ImageUrl(s, s.last_goal);
    return {{"session", s.id},
            {"participant", s.participant},
            {"board", {{"split", s.split}, {"index", st.index()}, {"task", ex.task}, {"move", st.task_move()}}},
            {"moves", st.session().moves()},
            {"corpus", corpus},
            {"instruction", st.session().has_instruction() ? json(st.session().instruction()) : json(nullptr)},
            {"prediction", st.PredictionJson()},
            {"ended", s.ended},
            {"blocks", blocks},
            {"images", images},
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

  // The live session a request names, if the request holds its key (X-Session-Key: only its
  // creator was given it, so knowing a session's id from the list is not enough to act on it).
  std::shared_ptr<LiveSession> Find(const httplib::Request& req) {
    const std::string id = req.matches[1];
    std::shared_ptr<LiveSession> s;
    {
      std::shared_lock<std::shared_mutex> lock(sessions_mu);
      const auto it = sessions.find(id);
      if (it == sessions.end()) throw HttpError(404, "no live session \"" + id.substr(0, 80) + "\" (ended, or never started)");
      s = it->second;
    }
    if (!req.has_header("X-Session-Key"))
      throw HttpError(403, "session \"" + id + "\": the request has no X-Session-Key (the key its start gave)");
    if (!SameSecret(req.get_header_value("X-Session-Key"), s->key))
      throw HttpError(403, "session \"" + id + "\": the X-Session-Key is not this session's");
    return s;
  }

  // Runs `step` for session `id` on a worker: one request per session at a time (409 when busy),
  // 503 when the work queue is full.
  void OnSession(const httplib::Request& req, httplib::Response& res,
                 const std::function<json(LiveSession&, render::Renderer&)>& step) {
    const std::shared_ptr<LiveSession> s = Find(req);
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
    http.set_payload_max_length(64 * 1024);  // (the front refuses larger bodies before they are read)
    // What the answers' Keep-Alive header says; the front keeps to it.
    http.set_keep_alive_max_count(static_cast<size_t>(FrontOptions().keep_alive_requests));
    http.set_keep_alive_timeout(static_cast<time_t>(FrontOptions().idle_seconds));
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
    http.set_pre_routing_handler([this](const httplib::Request& req, httplib::Response& res) {
      return Admit(req, res) && Authorize(req, res) ? httplib::Server::HandlerResponse::Unhandled
                                                     : httplib::Server::HandlerResponse::Handled;
    });
    if (!o.results.empty()) {
      auto serve = [this](const httplib::Request& req, httplib::Response& res) { ServeFile(*results_root, req.target, "/", res); };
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
      ServeFile(*sessions_root, req.target, "/files/", res);
    });
    http.Get("/api/info", [this](const httplib::Request&, httplib::Response& res) { Reply(res, 200, Info()); });
    http.Get("/api/sessions", [this](const httplib::Request&, httplib::Response& res) { Reply(res, 200, ListSessions()); });
    http.Post("/api/sessions", [this](const httplib::Request& req, httplib::Response& res) { Start(req, res); });
    http.Get("/api/sessions/([A-Za-z0-9-]+)", [this](const httplib::Request& req, httplib::Response& res) {
      const auto s = Find(req);
      std::unique_lock<std::mutex> busy(s->busy, std::try_to_lock);
      if (!busy.owns_lock()) throw HttpError(409, "the session is still working on the previous request");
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
        return CommitStep(s, e, [&] { return json{{"board", DrawPrediction(r, s, "prediction")}}; });
      });
    });
    http.Post("/api/sessions/([A-Za-z0-9-]+)/read", [this](const httplib::Request& req, httplib::Response& res) {
      const json body = Body(req);
      const std::string text = TextField(body, "text", true);
      CheckLength(text, agent::kMaxAdviceTextChars, "advice");
      const auto s = Find(req);
      std::unique_lock<std::mutex> busy(s->busy, std::try_to_lock);
      if (!busy.owns_lock()) throw HttpError(409, "the session is still working on the previous request");
      Reply(res, 200, agent::ToJson(s->study->Preview(text)));
    });
    http.Post("/api/sessions/([A-Za-z0-9-]+)/advice", [this](const httplib::Request& req, httplib::Response& res) {
      const std::string text = TextField(Body(req), "text", true);
      CheckLength(text, agent::kMaxAdviceTextChars, "advice");
      OnSession(req, res, [&](LiveSession& s, render::Renderer& r) {
        json e = s.study->Advise(text);
        const bool used = e["used"].get<bool>();
        return CommitStep(s, e, [&] {
          json images = json::object();  // (a conditional of two braced lists outlived its array under ASan)
          if (used) images["board"] = DrawPrediction(r, s, "advised");
          return images;
        });
      });
    });
    http.Post("/api/sessions/([A-Za-z0-9-]+)/go", [this](const httplib::Request& req, httplib::Response& res) {
      OnSession(req, res, [&](LiveSession& s, render::Renderer& r) {
        agent::Session::Executed x;
        json e = s.study->Go(agent::Frames::kAnimate, &x);
        return CommitStep(s, e, [&] {
          const sim::WorldModel& wm = s.study->session().simulator().model();
          const agent::SceneMarks marks = agent::MarksOf(x.record);
          const std::vector<std::string> caption = EpisodeCaption(x.record, "after");
          const std::string png = ImageName(s, ".png"), gif = ImageName(s, ".gif");
          s.folder->WriteFile(png, render::EncodePng(Sheet(r, wm, x.after, marks, &x.plan, caption),
                                                     {{"Instruction", x.record.instruction}, {"Episode", agent::ToJson(x.record).dump()}}));
          s.folder->WriteFile(gif, render::EncodeGif(AnimateMove(r, wm, x.frames, x.record, &x.plan,
                                                                 "move " + std::to_string(x.record.index + 1), o.gif_size)));
          s.last_goal.clear();
          const std::string goal = DrawGoal(r, s);
          json images{{"board", png}, {"animation", gif}};
          if (!goal.empty()) images["goal"] = goal;
          return images;
        });
      });
    });
    http.Post("/api/sessions/([A-Za-z0-9-]+)/end", [this](const httplib::Request& req, httplib::Response& res) {
      const auto s = Find(req);
      std::unique_lock<std::mutex> busy(s->busy, std::try_to_lock);
      if (!busy.owns_lock()) throw HttpError(409, "the session is still working on the previous request; end it when that is answered");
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

  static void ServeFile(const Folder& root, const std::string& target, const std::string& prefix, httplib::Response& res) {
    std::string why;
    std::string name;
    const auto bytes = ReadServedFile(root, target, prefix, &why, &name);
    if (!bytes) {
      const bool missing = why == "no such file" || why == "not a file";
      return Error(res, missing ? 404 : 400, (missing ? "not found: " : "refused: ") + why);
    }
    res.set_header("Cache-Control", "no-cache");
    res.set_content(*bytes, ContentType(fs::path(name)));
  }

  // Whether a request may be served at all, before its token: its Host names this server (so a
  // page that rebinds its own name to this address gets nothing), a browser's Origin and
  // Sec-Fetch-Site say it comes from this server's own page, and a body is JSON (a cross-site form
  // can send text/plain without asking first). Refused 403 or 415, naming the check.
  bool Admit(const httplib::Request& req, httplib::Response& res) const {
    const std::string host = LowerAscii(req.get_header_value("Host"));
    if (!HostAllowed(host)) {
      Error(res, 403, "refused: the Host \"" + host.substr(0, 100) + "\" is not an address of this server (" + AllowedHostsText() +
                          "); a reverse proxy's name can be allowed with --allow-host");
      return false;
    }
    if (req.has_header("Origin")) {
      const std::string origin = LowerAscii(req.get_header_value("Origin"));
      const size_t scheme = origin.find("://");
      const std::string authority = scheme == std::string::npos ? "" : origin.substr(scheme + 3);
      if (authority.empty() || (authority != host && !ListedHost(authority))) {
        Error(res, 403, "refused: a cross-site request (Origin \"" + origin.substr(0, 100) + "\", not this server's page at " + host.substr(0, 100) +
                            "); a reverse proxy's name can be allowed with --allow-host");
        return false;
      }
    }
    // One byte range at most: many ranges of one file would make an answer many times its size.
    if (req.get_header_value("Range").find(',') != std::string::npos) {
      Error(res, 416, "one byte range at most");
      return false;
    }
    if (LowerAscii(req.get_header_value("Sec-Fetch-Site")) == "cross-site" && LowerAscii(req.get_header_value("Sec-Fetch-Mode")) != "navigate") {
      Error(res, 403, "refused: a cross-site request (Sec-Fetch-Site: cross-site); only this server's own page may call it");
      return false;
    }
    // (Before routing the body is not read yet: whether there is one is in the headers.)
    const std::string length = req.get_header_value("Content-Length");
    const bool has_body = (!length.empty() && length.find_first_not_of('0') != std::string::npos) || req.has_header("Transfer-Encoding");
    const std::string type = LowerAscii(req.get_header_value("Content-Type"));
    const std::string_view media = TrimSpace(std::string_view(type).substr(0, type.find(';')));
    if (o.results.empty() && req.method == "POST" && has_body && media != "application/json") {
      Error(res, 415, "the request body must be sent as Content-Type: application/json (it was \"" +
                          req.get_header_value("Content-Type").substr(0, 60) + "\")");
      return false;
    }
    return true;
  }

  // HOST:PORT as a request names this server. With --allow-host only those; else, on a loopback
  // bind, the loopback names with this port; on another address any (the token guards it).
  bool HostAllowed(const std::string& host) const {
    if (!o.allow_hosts.empty()) return ListedHost(host);
    if (!IsLoopback(o.bind)) return true;
    const std::string suffix = ":" + std::to_string(port);
    for (const std::string& name : {std::string("localhost"), std::string("127.0.0.1"), std::string("[::1]"), BindHost()})
      if (host == name + suffix || (port == 80 && host == name)) return true;
    return false;
  }
  bool ListedHost(const std::string& host) const {
    for (const std::string& allowed : o.allow_hosts) {
      const std::string a = LowerAscii(allowed);
      if (host == a) return true;
      // An entry without a port allows the name at any port.
      const bool has_port = a.rfind(':') != std::string::npos && a.back() != ']';
      if (!has_port && host.rfind(a + ":", 0) == 0) return true;
    }
    return false;
  }
  std::string BindHost() const { return o.bind.find(':') != std::string::npos && o.bind[0] != '[' ? "[" + o.bind + "]" : o.bind; }
  std::string AllowedHostsText() const {
    if (!o.allow_hosts.empty()) {
      std::string t;
      for (const std::string& h : o.allow_hosts) t += (t.empty() ? "" : ", ") + h;
      return t;
    }
    return "localhost:" + std::to_string(port) + ", 127.0.0.1:" + std::to_string(port) + ", [::1]:" + std::to_string(port);
  }

  bool Authorize(const httplib::Request& req, httplib::Response& res) {
    if (o.token.empty()) return true;
    auto same = [&](const std::string& given) { return SameSecret(given, o.token); };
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
      res.set_redirect(SafeRedirect(req.path), 303);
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
      if (body["index"].is_number_unsigned() && body["index"].get<uint64_t>() > static_cast<uint64_t>(n))
        throw HttpError(400, "index " + body["index"].dump() + " outside the " + split + " split (0.." + std::to_string(n - 1) + ")");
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
    s->id = NewSessionId();
    s->key = RandomHex(16);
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
      // Each folder and the log opened from the one before, never through a symlink, and the
      // session's own created afresh: a name planted or taken already is refused, not shared.
      const Folder dir = sessions_root->Sub(participant, true);
      const int log_fd = dir.OpenAppend(s->id + ".jsonl", true);
      s->log = std::make_unique<LineLog>(log_fd, dir.path() / (s->id + ".jsonl"), o.sync);
      s->folder.emplace(dir.Sub(s->id, true, true));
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
    std::future<void> done;
    std::string board, images_error;
    if (pool->Submit([&](render::Renderer& r) {
          board = DrawPrediction(r, *s, "the board");
          DrawGoal(r, *s);
        }, &done)) {
      try {
        done.get();
        s->last_board = board;
      } catch (const std::exception& e) {
        images_error = e.what();  // (the session has started; only its picture is missing)
      }
    }
    json out = StateJson(*s);
    out["key"] = s->key;  // (only here: the page sends it back as X-Session-Key)
    if (!images_error.empty()) out["images_error"] = images_error;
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
    for (const auto& p : fs::directory_iterator(sessions_root->path(), ec)) {
      if (p.is_symlink() || !p.is_directory() || !ValidParticipant(p.path().filename().string())) continue;
      for (const auto& f : fs::directory_iterator(p.path(), ec)) {
        if (f.is_symlink() || !f.is_regular_file() || f.path().extension() != ".jsonl") continue;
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
  if (!o.token.empty() && !std::all_of(o.token.begin(), o.token.end(), [](char c) {
        return std::isalnum(static_cast<unsigned char>(c)) || c == '-' || c == '_' || c == '.' || c == '~';
      }))
    throw std::invalid_argument("--token: only letters, digits, '-', '_', '.' and '~' (it goes into a link as it is)");
  for (const std::string& h : o.allow_hosts)
    if (h.empty() || h.size() > 253 || !std::all_of(h.begin(), h.end(), [](char c) {
          return std::isalnum(static_cast<unsigned char>(c)) || c == '-' || c == '.' || c == ':' || c == '[' || c == ']';
        }))
      throw std::invalid_argument("--allow-host \"" + h.substr(0, 80) + "\": a host name or address, optionally with :PORT");
  if (o.token.empty() && !IsLoopback(o.bind))
    throw std::invalid_argument("--bind " + o.bind + " is not a loopback address: serving it to other machines needs --token");
  if (o.models.empty() == o.results.empty()) throw std::invalid_argument("give --models DIR (sessions) or --results DIR (a viewer)");
  if (!o.results.empty()) {
    if (!fs::is_directory(o.results)) throw std::runtime_error(o.results + ": not a folder");
    if (!fs::exists(fs::path(o.results) / "index.html"))
      throw std::runtime_error(o.results + ": no index.html (write the viewer first: blocks view " + o.results + ")");
    m.results_root.emplace(Folder::Open(o.results));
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
    m.sessions_root.emplace(Folder::Open(fs::canonical(o.sessions)));
    m.pool = std::make_unique<WorkPool>(o.workers, o.queue);
  }
  m.Route();
}

Server::~Server() = default;

int Server::Bind() {
  Impl& m = *impl_;
  // SO_REUSEADDR only: the library's default adds SO_REUSEPORT, with which a second server on the
  // same port starts without a word and takes half of the first one's connections.
  m.http.set_socket_options([&m](socket_t sock) {
    const int yes = 1;
    ::setsockopt(sock, SOL_SOCKET, SO_REUSEADDR, &yes, sizeof yes);
    m.listen_fd = sock;
  });
  const int port = m.o.port == 0 ? m.http.bind_to_any_port(m.o.bind) : (m.http.bind_to_port(m.o.bind, m.o.port) ? m.o.port : -1);
  if (port < 0) throw std::runtime_error("cannot listen on " + m.o.bind + ":" + std::to_string(m.o.port) + " (in use, or not an address of this machine)");
  // httplib listens with a backlog of 5: 20 clients connecting at once overflowed it, and the
  // kernel then dropped or (rarely) reset connections. Listening again only enlarges the backlog.
  if (m.listen_fd < 0 || ::listen(m.listen_fd, kListenBacklog) != 0)
    throw std::runtime_error("cannot enlarge the listen backlog of " + m.o.bind + ":" + std::to_string(port) + " to " +
                             std::to_string(kListenBacklog));
  m.port = port;
  FrontOptions fo;
  fo.workers = m.o.http_threads;
  fo.queue = m.o.http_threads * 4;
  fo.max_connections = m.o.max_connections;
  fo.request_seconds = m.o.request_seconds;
  m.front = std::make_unique<HttpFront>(m.listen_fd, fo, [&m](const std::string& request, const Peer& peer, bool last, bool* close) {
    BufferStream stream(request, peer);
    bool closed = false;
    const bool ok = m.http.Process(stream, last, &closed);
    std::string out = stream.TakeOutput();
    // A request the library could not parse is never followed on the same connection: what comes
    // after it may be a second request smuggled in its body.
    *close = closed || last || !ok || out.rfind("HTTP/1.1 400 ", 0) == 0;
    return out;
  });
  return port;
}

void Server::Run() {
  Impl& m = *impl_;
  if (!m.front) throw std::logic_error("Server::Run before Bind");
  if (!m.stopping) m.front->Run();
  // Stopped: every answer in progress is done, so no step runs now.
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
  ::close(m.listen_fd);
  m.listen_fd = -1;
}

void Server::Stop() {
  impl_->stopping = true;
  if (impl_->front) impl_->front->Stop();
}

}  // namespace blocks::tools::serve
