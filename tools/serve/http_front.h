// The server's front: one thread that accepts connections and reads each request whole (with
// RequestReader's limits, within a deadline) before a worker serves it, and writes the answers
// back without blocking. So a client that sends or reads slowly, or sends too much, holds a
// connection and its bytes but no thread, and Stop() ends the server at once whatever its clients
// do. The workers hand complete requests to a handler (the HTTP library's request processing) and
// get back the response's bytes.
#pragma once

#include <atomic>
#include <condition_variable>
#include <cstdint>
#include <deque>
#include <functional>
#include <map>
#include <memory>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include "serve/request_reader.h"

namespace blocks::tools::serve {

struct FrontOptions {
  int workers = 48;            // requests served at once
  int queue = 192;             // complete requests waiting for a worker at most; more: 503
  int max_connections = 512;   // open at once; more are answered 503 and closed
  double request_seconds = 10;  // from a request's first byte to its last
  double idle_seconds = 5;      // a kept-alive connection waiting for its next request
  double write_seconds = 30;    // to deliver one answer
  double stop_seconds = 1;      // at Stop(), answers in progress get this long to be delivered
  int keep_alive_requests = 1000;
  RequestLimits limits;
};

struct Peer {
  std::string remote_ip, local_ip;
  int remote_port = 0, local_port = 0;
  int fd = -1;
};

// The response bytes to a complete request; sets `*close` when the connection must end after it
// (`last` says it must: the connection's last request). An empty answer closes the connection
// after a 400.
using FrontHandler = std::function<std::string(const std::string& request, const Peer& peer, bool last, bool* close)>;

// A refusal the front writes itself: status, reason phrase, a JSON body {"error": message}, and
// "Connection: close".
std::string RefusalResponse(int status, const std::string& message, const std::string& extra_headers = "");

class HttpFront {
 public:
  // `listen_fd`: a bound, listening socket (the caller owns it). Starts the workers.
  HttpFront(int listen_fd, FrontOptions options, FrontHandler handler);
  ~HttpFront();
  HttpFront(const HttpFront&) = delete;
  HttpFront& operator=(const HttpFront&) = delete;

  // Serves until Stop(): then stops accepting, closes every connection not being answered,
  // delivers the answers in progress (stop_seconds at most) and joins the workers.
  void Run();
  // From any thread (not a signal handler).
  void Stop();

 private:
  struct Connection;
  struct Job {
    uint64_t id;
    std::string request;
    Peer peer;
    bool last;
  };
  struct Done {
    uint64_t id;
    std::string response;
    bool close;
  };
  void Work();
  void Wake();

  int listen_fd_;
  FrontOptions o_;
  FrontHandler handler_;
  int wake_fd_ = -1;
  std::atomic<bool> stopping_{false};
  std::mutex mu_;
  std::condition_variable jobs_ready_;
  std::deque<Job> jobs_;
  std::deque<Done> done_;
  bool workers_exit_ = false;
  std::vector<std::thread> workers_;
};

}  // namespace blocks::tools::serve
