// `blocks serve`: live advice sessions in the browser over HTTP (cpp-httplib), or a results
// folder's viewer. A surface only: the sessions are agent::StudySession (the agent layer plans,
// reads advice, executes and records); this folder holds the HTTP routes, the JSON the page reads,
// the safe file lookup, and the page (index.html, app.js, style.css, compiled into the program).
#pragma once

#include <cstdint>
#include <filesystem>
#include <memory>
#include <optional>
#include <string>

namespace blocks::tools::serve {

struct ServeOptions {
  std::string models;    // model directory (sessions); "" with `results`
  std::string results;   // a results folder to serve read-only (`blocks view DIR`'s); "" for sessions
  std::string bind = "127.0.0.1";
  int port = 8080;       // 0: any free port (printed)
  std::string sessions = "sessions";  // SESSIONS/<participant>/<session>.jsonl and its images
  std::string token;     // required by every request when set; needed to bind a non-loopback address
  std::string data;      // the corpus (--data), "" to find it
  std::string corrective, advisor;  // as `blocks interactive`
  bool no_follow = false;
  bool allow_unfinished = false;  // models whose training did not finish, with a warning (as every command)
  int workers = 2;         // threads that run moves and draw, each with its own renderer
  int queue = 64;          // jobs waiting for a worker at most; past that 503 with Retry-After
  int max_sessions = 64;   // live sessions at most; past that 503
  int http_threads = 48;   // connections served at once (more wait in the kernel's backlog)
  int image_size = 384;    // px, each view of a board image
  int gif_size = 320;      // px, the animation
  bool sync = true;        // fdatasync every session line before answering
  double idle_minutes = 60;  // a live session idle this long is ended (its line "end", reason "idle")
  uint64_t seed = 1;       // random boards
};

// Whether `address` is a loopback address (127.0.0.0/8, ::1, localhost).
bool IsLoopback(const std::string& address);

// The file under `root` that a request's raw target (the path as sent, still percent-encoded;
// any query is ignored) names after `prefix`, or nullopt with `why`: encoded slashes, backslashes
// or NUL, a "." or ".." segment or a hidden name, malformed percent-encoding, no such regular
// file, or a file whose real path (symlinks resolved) lies outside `root`.
std::optional<std::filesystem::path> ResolveServedPath(const std::filesystem::path& root, const std::string& raw_target,
                                                       const std::string& prefix, std::string* why);

class Server {
 public:
  // Loads the models (or checks the results folder), creates the sessions folder. Throws
  // std::invalid_argument for a non-loopback bind without a token, bad limits; std::runtime_error
  // for unusable models or folders (naming them).
  explicit Server(ServeOptions options);
  ~Server();
  Server(const Server&) = delete;
  Server& operator=(const Server&) = delete;

  // Binds the address; returns the port (the chosen one for port 0). Throws naming the address.
  int Bind();
  // Serves until Stop(); then ends every live session (its "end" line written and on disk).
  void Run();
  // From any thread (not from a signal handler).
  void Stop();

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace blocks::tools::serve
