#include "serve/http_front.h"

#include <arpa/inet.h>
#include <fcntl.h>
#include <netinet/in.h>
#include <netinet/tcp.h>
#include <poll.h>
#include <sys/eventfd.h>
#include <sys/socket.h>
#include <unistd.h>

#include <cerrno>
#include <chrono>
#include <cstring>
#include <stdexcept>

#include <nlohmann/json.hpp>

namespace blocks::tools::serve {

namespace {

using Clock = std::chrono::steady_clock;

Clock::time_point After(double seconds) {
  return Clock::now() + std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(seconds));
}

const char* ReasonPhrase(int status) {
  switch (status) {
    case 400: return "Bad Request";
    case 403: return "Forbidden";
    case 408: return "Request Timeout";
    case 413: return "Payload Too Large";
    case 414: return "URI Too Long";
    case 500: return "Internal Server Error";
    case 431: return "Request Header Fields Too Large";
    case 501: return "Not Implemented";
    case 503: return "Service Unavailable";
    default: return "Error";
  }
}

void AddressOf(const sockaddr_storage& a, std::string* ip, int* port) {
  char text[INET6_ADDRSTRLEN] = {};
  if (a.ss_family == AF_INET) {
    const auto* v4 = reinterpret_cast<const sockaddr_in*>(&a);
    ::inet_ntop(AF_INET, &v4->sin_addr, text, sizeof text);
    *port = ntohs(v4->sin_port);
  } else if (a.ss_family == AF_INET6) {
    const auto* v6 = reinterpret_cast<const sockaddr_in6*>(&a);
    ::inet_ntop(AF_INET6, &v6->sin6_addr, text, sizeof text);
    *port = ntohs(v6->sin6_port);
  }
  *ip = text;
}

}  // namespace

std::string RefusalResponse(int status, const std::string& message, const std::string& extra_headers) {
  const std::string body = nlohmann::json{{"error", message}}.dump(-1, ' ', false, nlohmann::json::error_handler_t::replace);
  return "HTTP/1.1 " + std::to_string(status) + " " + ReasonPhrase(status) +
         "\r\nContent-Type: application/json\r\nCache-Control: no-store\r\nX-Content-Type-Options: nosniff\r\n"
         "Connection: close\r\n" + extra_headers + "Content-Length: " + std::to_string(body.size()) + "\r\n\r\n" + body;
}

struct HttpFront::Connection {
  enum class Phase { kReading, kWorking, kWriting, kDraining };
  uint64_t id = 0;
  int fd = -1;
  Peer peer;
  RequestReader reader;
  Phase phase = Phase::kReading;
  Clock::time_point deadline;
  std::string out;
  size_t out_at = 0;
  bool close_after = false;
  bool continue_sent = false;
  int served = 0;
};

HttpFront::HttpFront(int listen_fd, FrontOptions options, FrontHandler handler)
    : listen_fd_(listen_fd), o_(std::move(options)), handler_(std::move(handler)) {
  // Accepting drains the backlog until it would block.
  const int flags = ::fcntl(listen_fd_, F_GETFL);
  if (flags < 0 || ::fcntl(listen_fd_, F_SETFL, flags | O_NONBLOCK) != 0)
    throw std::runtime_error(std::string("the listening socket: ") + std::strerror(errno));
  wake_fd_ = ::eventfd(0, EFD_NONBLOCK | EFD_CLOEXEC);
  if (wake_fd_ < 0) throw std::runtime_error(std::string("eventfd: ") + std::strerror(errno));
  for (int i = 0; i < o_.workers; ++i) workers_.emplace_back([this] { Work(); });
}

HttpFront::~HttpFront() {
  {
    const std::lock_guard<std::mutex> lock(mu_);
    workers_exit_ = true;
  }
  jobs_ready_.notify_all();
  for (auto& t : workers_)
    if (t.joinable()) t.join();
  if (wake_fd_ >= 0) ::close(wake_fd_);
}

void HttpFront::Wake() {
  const uint64_t one = 1;
  [[maybe_unused]] const ssize_t n = ::write(wake_fd_, &one, sizeof one);
}

void HttpFront::Stop() {
  stopping_ = true;
  Wake();
}

void HttpFront::Work() {
  for (;;) {
    Job job;
    {
      std::unique_lock<std::mutex> lock(mu_);
      jobs_ready_.wait(lock, [&] { return workers_exit_ || !jobs_.empty(); });
      if (jobs_.empty()) return;
      job = std::move(jobs_.front());
      jobs_.pop_front();
    }
    Done done{job.id, {}, true};
    try {
      done.response = handler_(job.request, job.peer, job.last, &done.close);
    } catch (const std::exception& e) {
      done.response = RefusalResponse(500, std::string("internal error: ") + e.what());
    }
    if (done.response.empty()) done.response = RefusalResponse(400, "the request line is malformed");
    {
      const std::lock_guard<std::mutex> lock(mu_);
      done_.push_back(std::move(done));
    }
    Wake();
  }
}

void HttpFront::Run() {
  std::map<uint64_t, Connection> conns;
  uint64_t next_id = 1;
  Clock::time_point accept_pause{};
  bool stop_seen = false;
  Clock::time_point stop_deadline{};

  auto respond = [&](Connection& c, std::string bytes, bool close) {
    c.out = std::move(bytes);
    c.out_at = 0;
    c.close_after = close || stopping_;
    c.phase = Connection::Phase::kWriting;
    c.deadline = After(o_.write_seconds);
  };
  auto refuse = [&](Connection& c, int status, const std::string& why, const std::string& headers = "") {
    respond(c, RefusalResponse(status, why, headers), true);
  };
  // After bytes arrive, or an answer is delivered: what the connection does next.
  auto advance = [&](Connection& c) {
    if (c.phase != Connection::Phase::kReading) return;
    switch (c.reader.state()) {
      case RequestReader::State::kRefused:
        refuse(c, c.reader.status(), c.reader.reason());
        return;
      case RequestReader::State::kComplete: {
        const std::lock_guard<std::mutex> lock(mu_);
        if (jobs_.size() >= static_cast<size_t>(o_.queue)) {
          refuse(c, 503, "the server is busy (" + std::to_string(o_.queue) + " requests wait already); try again in a second",
                 "Retry-After: 1\r\n");
          return;
        }
        const bool last = c.served + 1 >= o_.keep_alive_requests;
        jobs_.push_back(Job{c.id, c.reader.Take(), c.peer, last});
        c.phase = Connection::Phase::kWorking;
        jobs_ready_.notify_one();
        return;
      }
      case RequestReader::State::kNeedMore:
        if (c.reader.WantsContinue() && !c.continue_sent) {
          c.continue_sent = true;
          c.out = "HTTP/1.1 100 Continue\r\n\r\n";
          c.out_at = 0;
        }
        return;
    }
  };

  std::vector<pollfd> fds;
  std::vector<uint64_t> ids;
  char buf[16384];
  for (;;) {
    const Clock::time_point now = Clock::now();
    if (stopping_ && !stop_seen) {
      stop_seen = true;
      stop_deadline = After(o_.stop_seconds);
      std::deque<Job> dropped;
      {
        const std::lock_guard<std::mutex> lock(mu_);
        dropped.swap(jobs_);  // not begun: answered 503 below
      }
      for (Job& j : dropped) {
        auto it = conns.find(j.id);
        if (it != conns.end()) refuse(it->second, 503, "the server is stopping");
      }
    }
    // Finished answers.
    {
      std::deque<Done> done;
      {
        const std::lock_guard<std::mutex> lock(mu_);
        done.swap(done_);
      }
      for (Done& d : done) {
        auto it = conns.find(d.id);
        if (it != conns.end()) respond(it->second, std::move(d.response), d.close);
      }
    }
    // Deadlines, and at a stop every connection not being answered.
    for (auto it = conns.begin(); it != conns.end();) {
      Connection& c = it->second;
      bool close = false;
      if (stop_seen && c.phase == Connection::Phase::kReading) close = true;
      if (stop_seen && c.phase == Connection::Phase::kDraining) close = true;
      if (stop_seen && c.phase == Connection::Phase::kWriting && now > stop_deadline) close = true;
      if (!close && c.phase != Connection::Phase::kWorking && now > c.deadline) {
        if (c.phase == Connection::Phase::kReading && !c.reader.empty())
          refuse(c, 408, "the request took more than " + std::to_string(static_cast<int>(o_.request_seconds)) + " s to arrive");
        else
          close = true;
      }
      if (close) {
        ::close(c.fd);
        it = conns.erase(it);
      } else {
        ++it;
      }
    }
    if (stop_seen) {
      bool busy = false;
      for (const auto& [id, c] : conns) busy = busy || c.phase == Connection::Phase::kWorking || c.phase == Connection::Phase::kWriting;
      if (!busy) break;
    }

    fds.clear();
    ids.clear();
    fds.push_back({wake_fd_, POLLIN, 0});
    ids.push_back(0);
    const bool accepting = !stop_seen && now >= accept_pause;
    if (accepting) {
      fds.push_back({listen_fd_, POLLIN, 0});
      ids.push_back(0);
    }
    Clock::time_point soonest = now + std::chrono::seconds(1);
    for (const auto& [id, c] : conns) {
      short events = 0;
      if (c.phase == Connection::Phase::kReading || c.phase == Connection::Phase::kDraining) events |= POLLIN;
      if (c.out_at < c.out.size()) events |= POLLOUT;
      if (events == 0) continue;
      fds.push_back({c.fd, events, 0});
      ids.push_back(id);
      if (c.deadline < soonest) soonest = c.deadline;
    }
    if (stop_seen && stop_deadline < soonest) soonest = stop_deadline;
    if (!accepting && !stop_seen && accept_pause < soonest) soonest = accept_pause;
    const auto wait_ms = std::chrono::duration_cast<std::chrono::milliseconds>(soonest - Clock::now()).count() + 1;
    const int ready = ::poll(fds.data(), fds.size(), static_cast<int>(std::max<int64_t>(0, wait_ms)));
    if (ready < 0 && errno != EINTR) throw std::runtime_error(std::string("poll: ") + std::strerror(errno));
    if (ready <= 0) continue;

    size_t k = 0;
    if (fds[k++].revents & POLLIN) {
      uint64_t n;
      [[maybe_unused]] const ssize_t r = ::read(wake_fd_, &n, sizeof n);
    }
    if (accepting && (fds[k++].revents & POLLIN)) {
      for (;;) {
        sockaddr_storage remote{};
        socklen_t len = sizeof remote;
        const int fd = ::accept4(listen_fd_, reinterpret_cast<sockaddr*>(&remote), &len, SOCK_NONBLOCK | SOCK_CLOEXEC);
        if (fd < 0) {
          if (errno == EMFILE || errno == ENFILE || errno == ENOBUFS || errno == ENOMEM)
            accept_pause = After(0.1);  // out of descriptors: the kernel's backlog holds the rest
          break;
        }
        if (conns.size() >= static_cast<size_t>(o_.max_connections)) {
          const std::string no = RefusalResponse(503, "the server is busy (" + std::to_string(o_.max_connections) +
                                                          " connections open already); try again in a second",
                                                 "Retry-After: 1\r\n");
          [[maybe_unused]] const ssize_t n = ::send(fd, no.data(), no.size(), MSG_DONTWAIT | MSG_NOSIGNAL);
          ::close(fd);
          continue;
        }
        const int one = 1;
        ::setsockopt(fd, IPPROTO_TCP, TCP_NODELAY, &one, sizeof one);
        Connection& c = conns[next_id];
        c.id = next_id++;
        c.fd = fd;
        c.reader = RequestReader(o_.limits);
        c.deadline = After(o_.idle_seconds);
        AddressOf(remote, &c.peer.remote_ip, &c.peer.remote_port);
        sockaddr_storage local{};
        len = sizeof local;
        if (::getsockname(fd, reinterpret_cast<sockaddr*>(&local), &len) == 0) AddressOf(local, &c.peer.local_ip, &c.peer.local_port);
        c.peer.fd = fd;
      }
    }
    for (; k < fds.size(); ++k) {
      if (fds[k].revents == 0) continue;
      auto it = conns.find(ids[k]);
      if (it == conns.end()) continue;
      Connection& c = it->second;
      bool close = false;
      if ((fds[k].revents & POLLOUT) && c.out_at < c.out.size()) {
        const ssize_t n = ::send(c.fd, c.out.data() + c.out_at, c.out.size() - c.out_at, MSG_NOSIGNAL);
        if (n > 0) c.out_at += static_cast<size_t>(n);
        else if (n < 0 && errno != EAGAIN && errno != EINTR) close = true;
        if (!close && c.out_at == c.out.size() && c.phase == Connection::Phase::kWriting) {
          c.out.clear();
          c.out_at = 0;
          ++c.served;
          if (c.close_after) {
            // The client may still be sending (a refused body): read what comes for a moment so
            // that it gets the answer rather than a reset.
            ::shutdown(c.fd, SHUT_WR);
            c.phase = Connection::Phase::kDraining;
            c.deadline = After(2);
          } else {
            c.phase = Connection::Phase::kReading;
            c.continue_sent = false;
            c.deadline = After(c.reader.empty() ? o_.idle_seconds : o_.request_seconds);
            advance(c);  // a pipelined request read already
          }
        }
      }
      if (!close && (fds[k].revents & (POLLIN | POLLHUP | POLLERR)) &&
          (c.phase == Connection::Phase::kReading || c.phase == Connection::Phase::kDraining)) {
        const ssize_t n = ::recv(c.fd, buf, sizeof buf, 0);
        if (n == 0 || (n < 0 && errno != EAGAIN && errno != EINTR)) {
          close = true;
        } else if (n > 0 && c.phase == Connection::Phase::kReading) {
          if (c.reader.empty()) c.deadline = After(o_.request_seconds);
          c.reader.Feed(buf, static_cast<size_t>(n));
          advance(c);
        }
      }
      if (close) {
        ::close(c.fd);
        conns.erase(it);
      }
    }
  }
  for (auto& [id, c] : conns) ::close(c.fd);
}

}  // namespace blocks::tools::serve
