// The server front's request framing on its own: where a request ends, its limits, and that the
// verdict never depends on how the bytes were cut into packets.
#include <gtest/gtest.h>

#include <string>
#include <vector>

#include "serve/request_reader.h"

namespace blocks::tools::serve {
namespace test_request_reader {

struct Verdict {
  std::vector<std::string> requests;
  int status = 0;
  std::string reason;
};

Verdict Read(const std::string& bytes, size_t piece, RequestLimits limits = {}) {
  RequestReader r(limits);
  Verdict v;
  for (size_t at = 0; at < bytes.size() && v.status == 0; at += piece) {
    r.Feed(bytes.data() + at, std::min(piece, bytes.size() - at));
    while (r.state() == RequestReader::State::kComplete) v.requests.push_back(r.Take());
    if (r.state() == RequestReader::State::kRefused) {
      v.status = r.status();
      v.reason = r.reason();
    }
  }
  return v;
}

// Every case, given whole and a byte at a time.
void Expect(const std::string& bytes, int status, size_t requests, const std::string& reason_part = "") {
  for (const size_t piece : {bytes.size() + 1, size_t{1}, size_t{7}}) {
    const Verdict v = Read(bytes, piece);
    EXPECT_EQ(v.status, status) << bytes.substr(0, 80) << " (pieces of " << piece << "): " << v.reason;
    EXPECT_EQ(v.requests.size(), requests) << bytes.substr(0, 80);
    if (!reason_part.empty()) {
      EXPECT_NE(v.reason.find(reason_part), std::string::npos) << v.reason;
    }
  }
}

TEST(RequestReader, FramesRequestsByLengthByChunksAndInSequence) {
  Expect("GET / HTTP/1.1\r\nHost: a\r\n\r\n", 0, 1);
  Expect("POST / HTTP/1.1\r\nContent-Length: 5\r\n\r\nhello", 0, 1);
  Expect("POST / HTTP/1.1\r\ncontent-length:  5 \r\n\r\nhel", 0, 0);  // (waits for the rest)
  Expect("POST / HTTP/1.1\r\nTransfer-Encoding: Chunked\r\n\r\n5;x=y\r\nhello\r\n0\r\n\r\n", 0, 1);
  Expect("GET /a HTTP/1.1\r\n\r\nPOST /b HTTP/1.1\r\nContent-Length: 2\r\n\r\nokGET /c HTTP/1.1\r\n\r\n", 0, 3);
  const Verdict v = Read("POST / HTTP/1.1\r\nContent-Length: 2\r\n\r\nokGET /c HTTP/1.1\r\n\r\n", 1);
  ASSERT_EQ(v.requests.size(), 2u);
  EXPECT_EQ(v.requests[0], "POST / HTTP/1.1\r\nContent-Length: 2\r\n\r\nok");
  EXPECT_EQ(v.requests[1], "GET /c HTTP/1.1\r\n\r\n");
}

TEST(RequestReader, RefusesWhatIsTooLargeAsSoonAsTheHeadSaysSo) {
  Expect("POST / HTTP/1.1\r\nContent-Length: 65537\r\n\r\n", 413, 0, "at most 64 KB");
  Expect("POST / HTTP/1.1\r\nContent-Length: 99999999999999999999\r\n\r\n", 400, 0, "whole number");
  Expect("POST / HTTP/1.1\r\nTransfer-Encoding: chunked\r\n\r\n10001\r\n", 413, 0, "64 KB");
  std::string many = "POST / HTTP/1.1\r\nTransfer-Encoding: chunked\r\n\r\n";
  for (int i = 0; i < 65; ++i) many += "400\r\n" + std::string(1024, 'x') + "\r\n";
  Expect(many, 413, 0, "chunked");
  Expect("GET / HTTP/1.1\r\nX: " + std::string(17000, 'a') + "\r\n\r\n", 431, 0, "16 KB");
  Expect("GET / HTTP/1.1\r\nX: " + std::string(17000, 'a'), 431, 0);  // (no blank line ever)
  Expect("POST / HTTP/1.1\r\nTransfer-Encoding: chunked\r\n\r\n" + std::string(2000, '0'), 400, 0, "size line");
}

TEST(RequestReader, RefusesAmbiguousOrMalformedFraming) {
  Expect("POST / HTTP/1.1\r\nContent-Length: 3\r\nTransfer-Encoding: chunked\r\n\r\nabc", 400, 0, "ambiguous");
  Expect("POST / HTTP/1.1\r\nContent-Length: 3\r\nContent-Length: 4\r\n\r\nabcd", 400, 0, "two different");
  Expect("POST / HTTP/1.1\r\nContent-Length: 3\r\nContent-Length: 3\r\n\r\nabc", 0, 1);  // the same twice: one length
  Expect("POST / HTTP/1.1\r\nTransfer-Encoding: chunked, identity\r\n\r\n", 501, 0, "not supported");
  Expect("POST / HTTP/1.1\r\nTransfer-Encoding: chunked\r\nTransfer-Encoding: chunked\r\n\r\n", 400, 0, "two Transfer-Encoding");
  Expect("POST / HTTP/1.1\r\nContent-Length : 3\r\n\r\nabc", 400, 0, "NAME: VALUE");
  Expect("GET / HTTP/1.1\r\nX-A: b\r\n c\r\n\r\n", 400, 0, "folded");
  Expect("GET / HTTP/1.1\nHost: a\n\n", 400, 0, "bare LF");
  // A bare LF ending the request line hides the Content-Length after it: refused, not read past.
  Expect("POST /api/sessions HTTP/1.1\nContent-Length: 37\r\nHost: a\r\n\r\nGET /api/info HTTP/1.1\r\nHost: a\r\n\r\n", 400, 0, "bare LF");
  Expect("GET / HTTP/1.1\r\nHost: a\r\nHost: evil.example\r\n\r\n", 400, 0, "two Host");
  Expect("GET / HTTP/1.1\r\nX: " + std::string(9000, 'a') + "\r\n\r\n", 431, 0, "over 8 KB");
  Expect("GET /" + std::string(9000, 'a') + " HTTP/1.1\r\n\r\n", 414, 0, "request line");
  Expect("POST / HTTP/1.1\r\nTransfer-Encoding: chunked\r\n\r\nzz\r\n", 400, 0, "hexadecimal");
  Expect("POST / HTTP/1.1\r\nTransfer-Encoding: chunked\r\n\r\n3\r\nabcXY", 400, 0, "CRLF");
  Expect("POST / HTTP/1.1\r\nTransfer-Encoding: chunked\r\n\r\n0\r\nX-Trailer: 1\r\n\r\n", 400, 0, "trailer");
}

TEST(RequestReader, AsksForContinueOnlyWhenABodyIsAwaited) {
  RequestReader r;
  r.Feed("POST / HTTP/1.1\r\nExpect: 100-continue\r\nContent-Length: 2\r\n\r\n", 60);
  EXPECT_TRUE(r.WantsContinue());
  r.Feed("ok", 2);
  EXPECT_EQ(r.state(), RequestReader::State::kComplete);
  RequestReader none;
  const std::string get = "GET / HTTP/1.1\r\nExpect: 100-continue\r\n\r\n";
  none.Feed(get.data(), get.size());
  EXPECT_FALSE(none.WantsContinue());
  EXPECT_EQ(none.state(), RequestReader::State::kComplete);
}

}  // namespace test_request_reader
}  // namespace blocks::tools::serve
