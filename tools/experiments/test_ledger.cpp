#include "experiments/test_ledger.h"

#include <fcntl.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <ctime>
#include <fstream>
#include <set>
#include <stdexcept>

#include "blocks/learn/json_strict.h"

namespace blocks::tools {

namespace fs = std::filesystem;
using nlohmann::json;

namespace {

std::string& StoredCommandLine() {
  static std::string line;
  return line;
}

// An argument as a POSIX shell would read it back.
std::string Quote(const std::string& a) {
  if (!a.empty() && a.find_first_not_of("abcdefghijklmnopqrstuvwxyzABCDEFGHIJKLMNOPQRSTUVWXYZ0123456789_-+=.,/:@%") ==
                        std::string::npos)
    return a;
  std::string q = "'";
  for (char c : a) q += c == '\'' ? std::string("'\\''") : std::string(1, c);
  return q + "'";
}

std::string UtcNow() {
  const std::time_t t = std::time(nullptr);
  std::tm tm{};
  gmtime_r(&t, &tm);
  char buf[32];
  std::strftime(buf, sizeof buf, "%Y-%m-%dT%H:%M:%SZ", &tm);
  return buf;
}

fs::path Normal(const fs::path& dir) {
  fs::path p = fs::absolute(dir).lexically_normal();
  if (p.filename().empty()) p = p.parent_path();  // "runs/m2/" names m2
  return p;
}

}  // namespace

void SetCommandLine(int argc, const char* const* argv) {
  std::string line;
  for (int i = 0; i < argc; ++i) line += (i > 0 ? " " : "") + Quote(argv[i]);
  StoredCommandLine() = line;
}

const std::string& CommandLine() { return StoredCommandLine(); }

fs::path TestLedgerFile(const fs::path& model_dir) { return Normal(model_dir).parent_path() / kTestLedgerName; }

json LedgerRow(const std::string& name, const learn::ErrorSummary& source, const learn::ErrorSummary& target) {
  return {{"name", name},
          {"source", {{"median", source.median}, {"mean", source.mean}}},
          {"target", {{"median", target.median}, {"mean", target.mean}}}};
}

void AppendTestLedger(const std::vector<LedgerModel>& models, const json& rows) {
  json list = json::array();
  std::set<fs::path> ledgers;
  for (const LedgerModel& m : models) {
    list.push_back({{"dir", Normal(m.dir).string()}, {"fingerprint", m.fingerprint}});
    ledgers.insert(TestLedgerFile(m.dir));
  }
  const json line = {{"time", UtcNow()}, {"command", CommandLine()}, {"models", list}, {"rows", rows}};
  const std::string text = line.dump(-1, ' ', false, nlohmann::json::error_handler_t::replace) + "\n";
  for (const fs::path& ledger : ledgers) {
    const int fd = ::open(ledger.c_str(), O_WRONLY | O_APPEND | O_CREAT | O_CLOEXEC, 0644);
    if (fd < 0)
      throw std::runtime_error(ledger.string() + ": cannot open the test ledger for appending (" + std::strerror(errno) +
                               "); this test read is not recorded");
    // One write() per line: O_APPEND places it whole at the end, whatever other runs append.
    const ssize_t wrote = ::write(fd, text.data(), text.size());
    const int err = errno;
    ::close(fd);
    if (wrote != static_cast<ssize_t>(text.size()))
      throw std::runtime_error(ledger.string() + ": cannot append to the test ledger (" +
                               (wrote < 0 ? std::string(std::strerror(err)) : "short write") + ")");
  }
}

int CountTestReads(const fs::path& ledger, const std::vector<std::string>& fingerprints) {
  if (!fs::exists(ledger)) return 0;
  std::ifstream in(ledger);
  if (!in) throw std::runtime_error(ledger.string() + ": cannot read the test ledger");
  const std::set<std::string> want(fingerprints.begin(), fingerprints.end());
  int reads = 0, number = 0;
  std::string text;
  while (std::getline(in, text)) {
    ++number;
    json line;
    try {
      line = learn::ParseJsonStrict(text);
    } catch (const learn::JsonError& e) {
      throw std::runtime_error(ledger.string() + ":" + std::to_string(number) + ": not a test-ledger line: " + e.what());
    }
    if (!line.is_object() || !line.contains("models") || !line["models"].is_array())
      throw std::runtime_error(ledger.string() + ":" + std::to_string(number) + ": not a test-ledger line (no \"models\" array)");
    for (const json& m : line["models"])
      if (m.is_object() && m.contains("fingerprint") && m["fingerprint"].is_string() && want.count(m["fingerprint"].get<std::string>())) {
        ++reads;
        break;
      }
  }
  return reads;
}

}  // namespace blocks::tools
