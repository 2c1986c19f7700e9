// Where one HTTP/1.1 request ends in the bytes a client has sent so far, with limits on its
// header and body however the body is framed (Content-Length or chunked). The server's front reads
// whole requests with it before any thread serves them, so a client that sends slowly, sends too
// much or frames its body ambiguously holds no thread and is refused with a status and a reason.
#pragma once

#include <cstddef>
#include <string>
#include <string_view>

namespace blocks::tools::serve {

struct RequestLimits {
  size_t head_bytes = 16 * 1024;  // request line and headers
  size_t body_bytes = 64 * 1024;  // the body's content (chunked: the chunks' data)
};

// Header names and tokens compare without case (ASCII); values lose their optional whitespace
// (spaces and tabs) at both ends. The front and the server's checks read headers alike.
std::string LowerAscii(std::string_view text);
std::string_view TrimSpace(std::string_view s);

class RequestReader {
 public:
  enum class State { kNeedMore, kComplete, kRefused };

  explicit RequestReader(RequestLimits limits = {}) : limits_(limits) {}

  // Appends bytes received and examines them again.
  State Feed(const char* data, size_t n);
  State state() const { return state_; }
  bool empty() const { return buffer_.empty(); }
  // The head has arrived, a body is to follow and the client waits for "100 Continue" first.
  bool WantsContinue() const { return state_ == State::kNeedMore && head_end_ > 0 && expect_continue_; }

  // Complete: the first request's bytes, removed from the reader, which then examines what follows
  // it (a pipelined request).
  std::string Take();

  // Refused: the status to answer (400, 413, 414, 431, 501) and why, in words for the client.
  int status() const { return status_; }
  const std::string& reason() const { return reason_; }

 private:
  State Examine();
  State Refuse(int status, std::string reason);
  State ExamineHead();
  State ExamineChunks();

  RequestLimits limits_;
  std::string buffer_;
  State state_ = State::kNeedMore;
  size_t scanned_ = 0;    // bytes searched for the head's end so far
  size_t head_end_ = 0;   // one past the head's blank line; 0 until found
  size_t end_ = 0;        // complete: one past the request
  bool chunked_ = false, expect_continue_ = false;
  size_t content_length_ = 0;
  size_t chunk_at_ = 0;   // chunked: where the next chunk's size line starts
  size_t chunk_total_ = 0;
  int status_ = 0;
  std::string reason_;
};

}  // namespace blocks::tools::serve
