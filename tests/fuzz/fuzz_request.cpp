// Fuzz target: the server front's request framing (serve::RequestReader). The input is sent in
// pieces whose sizes the input's first byte chooses; however it is cut, the reader must frame the
// same requests and refuse at the same point as when it is given all at once, never read past what
// it was given, and refuse only with a status and a reason.
#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <string>
#include <vector>

#include "serve/request_reader.h"

namespace {

using blocks::tools::serve::RequestLimits;
using blocks::tools::serve::RequestReader;

struct Outcome {
  std::vector<std::string> requests;
  int refused = 0;
  std::string reason;
};

Outcome Run(const std::string& bytes, size_t piece) {
  RequestLimits limits;
  limits.head_bytes = 512;  // (small limits, so the fuzzer reaches them)
  limits.body_bytes = 256;
  RequestReader reader(limits);
  Outcome out;
  size_t taken = 0;
  for (size_t at = 0; at < bytes.size() && !out.refused; at += piece) {
    reader.Feed(bytes.data() + at, std::min(piece, bytes.size() - at));
    while (reader.state() == RequestReader::State::kComplete) {
      std::string r = reader.Take();
      if (r.empty() || bytes.compare(taken, r.size(), r) != 0) std::abort();  // a request is the next bytes as sent
      taken += r.size();
      out.requests.push_back(std::move(r));
    }
    if (reader.state() == RequestReader::State::kRefused) {
      out.refused = reader.status();
      out.reason = reader.reason();
      if (out.reason.empty() || (out.refused != 400 && out.refused != 413 && out.refused != 414 && out.refused != 431 && out.refused != 501)) std::abort();
    }
  }
  if (taken > bytes.size()) std::abort();
  return out;
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  if (size == 0) return 0;
  const size_t piece = 1 + data[0] % 17;
  const std::string bytes(reinterpret_cast<const char*>(data) + 1, size - 1);
  const Outcome whole = Run(bytes, bytes.size() + 1), cut = Run(bytes, piece);
  // The same requests framed, and a refusal at the same request with the same status. (Cut finer,
  // a refusal may come before a later request would have completed; then the requests before it
  // still agree.)
  const size_t n = std::min(whole.requests.size(), cut.requests.size());
  for (size_t i = 0; i < n; ++i)
    if (whole.requests[i] != cut.requests[i]) std::abort();
  if (!whole.refused && !cut.refused && whole.requests.size() != cut.requests.size()) std::abort();
  if (whole.refused && cut.refused && whole.requests.size() == cut.requests.size() && whole.refused != cut.refused) std::abort();
  return 0;
}
