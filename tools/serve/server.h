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
#include <vector>

#include "common/folder.h"

namespace blocks::tools::serve {

struct ServeOptions {
  std::string models;    // model directory (sessions); "" with `results`
  std::string results;   // a results folder to serve read-only (`blocks view DIR`'s); "" for sessions
  std::string bind = "127.0.0.1";
  int port = 8080;       // 0: any free port (printed)
  std::string sessions = "sessions";  // SESSIONS/<participant>/<session>.jsonl and its images
  std::string token;     // required by every request when set; needed to bind a non-loopback address
  // Host names (HOST or HOST:PORT) requests may address besides the loopback names of a loopback
  // bind: a reverse proxy's. A request whose Host or Origin is none of them is refused 403.
  std::vector<std::string> allow_hosts;
  std::string data;      // the corpus (--data), "" to find it
  std::string corrective, advisor;  // as `blocks interactive`
  bool no_follow = false;
  bool allow_unfinished = false;  // models whose training did not finish, with a warning (as every command)
  int workers = 2;         // threads that run moves and draw, each with its own renderer
  int queue = 64;          // jobs waiting for a worker at most; past that 503 with Retry-After
  int max_sessions = 64;   // live sessions at most; past that 503
  int http_threads = 48;   // requests served at once (each read whole first, by the front)
  int max_connections = 512;  // open at once; more are answered 503
  double request_seconds = 10;  // a request's bytes must all arrive within this, else 408
  int image_size = 384;    // px, each view of a board image
  int gif_size = 320;      // px, the animation
  bool sync = true;        // fdatasync every session line before answering
  double idle_minutes = 60;  // a live session idle this long is ended (its line "end", reason "idle")
  uint64_t seed = 1;       // random boards
};

// Whether `address` is a loopback address (127.0.0.0/8, ::1, localhost).
bool IsLoopback(const std::string& address);

// The path under the served folder that a request's raw target (the path as sent, still
// percent-encoded; any query is ignored) names after `prefix`, decoded, or nullopt with `why`:
// encoded slashes, backslashes or NUL, control characters, a "." or ".." segment or a hidden name,
// malformed percent-encoding.
std::optional<std::string> ServedRelativePath(const std::string& raw_target, const std::string& prefix, std::string* why);

// The bytes of the regular file a raw target names under `root` (ServedRelativePath, then
// Folder::ReadFile: opened from the folder's descriptor, never outside it whatever is swapped in
// meanwhile), or nullopt with `why`.
inline constexpr size_t kMaxServedFileBytes = 64u << 20;  // (a served file is held in memory while it is sent)
// `name`, when given, receives the served file's name (index.html for a folder).
std::optional<std::string> ReadServedFile(const Folder& root, const std::string& raw_target, const std::string& prefix,
                                          std::string* why, std::string* name = nullptr);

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
