#include "serve/request_reader.h"

#include <algorithm>
#include <cctype>
#include <string_view>

namespace blocks::tools::serve {

namespace {

constexpr size_t kMaxChunkLine = 1024;
constexpr size_t kMaxHeadLine = 8192;  // the HTTP library's own limit on one line

// A header name's characters (RFC 9110's token).
bool TokenChar(char c) {
  return std::isalnum(static_cast<unsigned char>(c)) || std::string_view("!#$%&'*+-.^_`|~").find(c) != std::string_view::npos;
}

std::string Quote(std::string_view s) {
  std::string out;
  for (char c : s.substr(0, 60)) out += std::isprint(static_cast<unsigned char>(c)) ? c : '?';
  return "\"" + out + (s.size() > 60 ? "…" : "") + "\"";
}

}  // namespace

std::string LowerAscii(std::string_view text) {
  std::string out(text);
  for (char& c : out) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return out;
}

std::string_view TrimSpace(std::string_view s) {
  while (!s.empty() && (s.front() == ' ' || s.front() == '\t')) s.remove_prefix(1);
  while (!s.empty() && (s.back() == ' ' || s.back() == '\t')) s.remove_suffix(1);
  return s;
}

RequestReader::State RequestReader::Feed(const char* data, size_t n) {
  if (state_ == State::kRefused) return state_;
  buffer_.append(data, n);
  return state_ = Examine();
}

std::string RequestReader::Take() {
  if (state_ != State::kComplete) return {};
  std::string request = buffer_.substr(0, end_);
  buffer_.erase(0, end_);
  scanned_ = head_end_ = end_ = content_length_ = chunk_at_ = chunk_total_ = 0;
  chunked_ = expect_continue_ = false;
  state_ = Examine();
  return request;
}

RequestReader::State RequestReader::Refuse(int status, std::string reason) {
  status_ = status;
  reason_ = std::move(reason);
  return State::kRefused;
}

RequestReader::State RequestReader::Examine() {
  if (head_end_ == 0) {
    const State head = ExamineHead();
    if (head != State::kComplete) return head;
  }
  if (chunked_) return ExamineChunks();
  if (buffer_.size() - head_end_ < content_length_) return State::kNeedMore;
  end_ = head_end_ + content_length_;
  return State::kComplete;
}

// kComplete here means the head is read and understood (the body is examined next).
RequestReader::State RequestReader::ExamineHead() {
  const size_t from = scanned_ >= 3 ? scanned_ - 3 : 0;
  const size_t blank = buffer_.find("\r\n\r\n", from);
  // Each byte looked at once, up to the blank line or the limit, whichever comes first, so that
  // how the bytes were cut into packets never changes the verdict.
  const size_t end = std::min(blank == std::string::npos ? buffer_.size() : blank + 4, limits_.head_bytes + 1);
  for (size_t i = scanned_; i < end; ++i)
    if (buffer_[i] == '\n' && (i == 0 || buffer_[i - 1] != '\r')) return Refuse(400, "the request's lines end in a bare LF; HTTP needs CR LF");
  scanned_ = std::max(scanned_, end);
  if (blank == std::string::npos || blank + 4 > limits_.head_bytes) {
    if (buffer_.size() > limits_.head_bytes || blank != std::string::npos)
      return Refuse(431, "the request's header is over " + std::to_string(limits_.head_bytes / 1024) + " KB");
    return State::kNeedMore;
  }
  head_end_ = blank + 4;
  const std::string_view head(buffer_.data(), blank);
  bool has_length = false, has_coding = false, has_host = false;
  size_t line_start = head.find("\r\n");
  const std::string_view request_line = head.substr(0, line_start);
  if (request_line.size() > kMaxHeadLine) return Refuse(414, "the request line is over 8 KB");
  if (request_line.find('\0') != std::string_view::npos || request_line.find('\r') != std::string_view::npos)
    return Refuse(400, "the request line holds a NUL or a CR");
  if (line_start == std::string_view::npos) return State::kComplete;  // a request line alone
  for (int number = 2; line_start < head.size(); ++number) {
    const size_t begin = line_start + 2;
    size_t stop = head.find("\r\n", begin);
    if (stop == std::string_view::npos) stop = head.size();
    const std::string_view line = head.substr(begin, stop - begin);
    line_start = stop;
    if (line.empty()) continue;
    if (line.size() > kMaxHeadLine) return Refuse(431, "header line " + std::to_string(number) + " is over 8 KB");
    if (line.front() == ' ' || line.front() == '\t')
      return Refuse(400, "header line " + std::to_string(number) + " is folded onto the one before (obsolete, refused)");
    const size_t colon = line.find(':');
    if (colon == 0 || colon == std::string_view::npos ||
        !std::all_of(line.begin(), line.begin() + static_cast<std::ptrdiff_t>(colon), TokenChar))
      return Refuse(400, "header line " + std::to_string(number) + " " + Quote(line) + " is not NAME: VALUE");
    if (line.find('\0') != std::string_view::npos || line.find('\r') != std::string_view::npos ||
        line.find('\n') != std::string_view::npos)
      return Refuse(400, "header line " + std::to_string(number) + " holds a NUL, CR or LF");
    const std::string name = LowerAscii(line.substr(0, colon));
    const std::string_view value = TrimSpace(line.substr(colon + 1));
    if (name == "content-length") {
      if (value.empty() || value.size() > 18 || !std::all_of(value.begin(), value.end(), [](char c) { return c >= '0' && c <= '9'; }))
        return Refuse(400, "Content-Length " + Quote(value) + " is not a whole number of bytes");
      const size_t n = std::stoull(std::string(value));
      if (has_length && n != content_length_) return Refuse(400, "two different Content-Length headers");
      if (n > limits_.body_bytes)
        return Refuse(413, "the request body is " + std::to_string(n) + " bytes; at most " +
                               std::to_string(limits_.body_bytes / 1024) + " KB are taken");
      content_length_ = n;
      has_length = true;
    } else if (name == "transfer-encoding") {
      if (has_coding) return Refuse(400, "two Transfer-Encoding headers");
      if (LowerAscii(value) != "chunked") return Refuse(501, "the transfer coding " + Quote(value) + " is not supported (only chunked)");
      has_coding = chunked_ = true;
    } else if (name == "host") {
      if (has_host) return Refuse(400, "two Host headers");
      has_host = true;
    } else if (name == "expect") {
      expect_continue_ = LowerAscii(value) == "100-continue";
    }
  }
  if (has_length && has_coding) return Refuse(400, "both Content-Length and Transfer-Encoding: the body's length is ambiguous");
  if (!chunked_ && content_length_ == 0) expect_continue_ = false;
  chunk_at_ = head_end_;
  return State::kComplete;
}

RequestReader::State RequestReader::ExamineChunks() {
  for (;;) {
    const size_t eol = buffer_.find("\r\n", chunk_at_);
    if (eol == std::string::npos) {
      if (buffer_.size() - chunk_at_ > kMaxChunkLine) return Refuse(400, "a chunk's size line is over 1 KB");
      return State::kNeedMore;
    }
    if (eol - chunk_at_ > kMaxChunkLine) return Refuse(400, "a chunk's size line is over 1 KB");
    std::string_view line(buffer_.data() + chunk_at_, eol - chunk_at_);
    const std::string_view digits = TrimSpace(line.substr(0, line.find(';')));
    if (digits.empty() || digits.size() > 8 || !std::all_of(digits.begin(), digits.end(), [](char c) { return std::isxdigit(static_cast<unsigned char>(c)); }))
      return Refuse(400, "the chunk size " + Quote(digits) + " is not a hexadecimal number of bytes");
    const size_t size = std::stoul(std::string(digits), nullptr, 16);
    if (size == 0) {
      if (buffer_.size() < eol + 4) return State::kNeedMore;
      if (buffer_.compare(eol + 2, 2, "\r\n") != 0) return Refuse(400, "trailer fields after a chunked body are not accepted");
      end_ = eol + 4;
      return State::kComplete;
    }
    if (chunk_total_ + size > limits_.body_bytes)
      return Refuse(413, "the chunked request body is over " + std::to_string(limits_.body_bytes / 1024) + " KB");
    const size_t data_end = eol + 2 + size;
    if (buffer_.size() < data_end + 2) return State::kNeedMore;
    if (buffer_.compare(data_end, 2, "\r\n") != 0) return Refuse(400, "a chunk's data is not followed by CRLF");
    chunk_total_ += size;
    chunk_at_ = data_end + 2;
  }
}

}  // namespace blocks::tools::serve
