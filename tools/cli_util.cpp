#include "cli_util.h"

#include <cstdarg>

#include <fcntl.h>
#include <signal.h>
#include <sys/file.h>
#include <sys/ioctl.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <stdexcept>
#include <cstdlib>

#include <algorithm>
#include <array>
#include <limits>
#include <atomic>
#include <mutex>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <thread>

#include "blocks/learn/data.h"
#include "blocks/learn/json_strict.h"

namespace blocks::tools {

namespace fs = std::filesystem;

fs::path ResolveData(const std::string& flag) {
  return learn::FindDataDir(flag.empty() ? std::nullopt : std::optional<fs::path>(flag));
}

void WarnIfUnfinished(const agent::ModelSet& models) {
  if (!models.unfinished().empty())
    std::fprintf(stderr, "blocks: warning: %s; using the models as they are (--allow-unfinished)\n", models.unfinished().c_str());
}

int InteractiveThreads() { return std::thread::hardware_concurrency() >= 2 ? 2 : 1; }

std::string StrPrintf(const char* format, ...) {
  va_list args;
  va_start(args, format);
  va_list again;
  va_copy(again, args);
  const int n = std::vsnprintf(nullptr, 0, format, args);
  va_end(args);
  std::string out(n > 0 ? static_cast<size_t>(n) : 0, '\0');
  if (n > 0) std::vsnprintf(out.data(), out.size() + 1, format, again);
  va_end(again);
  return out;
}

std::string FormatDuration(double seconds) {
  if (!std::isfinite(seconds) || seconds < 0) return "?";
  const long s = std::lround(seconds);
  char buf[32];
  if (s >= 3600)
    std::snprintf(buf, sizeof buf, "%ldh%02ldm", s / 3600, (s / 60) % 60);
  else if (s >= 60)
    std::snprintf(buf, sizeof buf, "%ldm%02lds", s / 60, s % 60);
  else
    std::snprintf(buf, sizeof buf, "%lds", s);
  return buf;
}

DirectoryLock::DirectoryLock(const fs::path& dir, const std::string& output) {
  MakeOutputDirectory(dir);
  const fs::path file = dir / (output + ".lock");
  const fs::path what = output.empty() ? dir : dir / output;
  fd_ = ::open(file.c_str(), O_RDWR | O_CREAT | O_CLOEXEC, 0644);
  if (fd_ < 0) throw std::runtime_error(file.string() + ": cannot open the lock file");
  if (::flock(fd_, LOCK_EX | LOCK_NB) != 0) {
    char buf[32] = {};
    const ssize_t n = ::pread(fd_, buf, sizeof buf - 1, 0);
    ::close(fd_);
    fd_ = -1;
    const std::string holder = n > 0 ? std::string(buf, static_cast<size_t>(n)) : std::string("?");
    throw std::runtime_error(what.string() + " is in use by another run (pid " + holder.substr(0, holder.find('\n')) +
                             "); wait for it or use another directory");
  }
  const std::string pid = std::to_string(::getpid()) + "\n";
  if (::ftruncate(fd_, 0) != 0 || ::pwrite(fd_, pid.data(), pid.size(), 0) != static_cast<ssize_t>(pid.size()))
    throw std::runtime_error(file.string() + ": cannot write the lock file");
}

DirectoryLock::~DirectoryLock() {
  if (fd_ >= 0) ::close(fd_);  // releases the lock
}

namespace {

bool ProcessAlive(long pid) { return pid > 0 && (::kill(static_cast<pid_t>(pid), 0) == 0 || errno == EPERM); }

// DIR.tmp.PID and DIR.old.PID of processes that are gone.
void RemoveStaleSiblings(const fs::path& dir) {
  const fs::path parent = dir.has_parent_path() ? dir.parent_path() : fs::path(".");
  const std::string name = dir.filename().string();
  std::error_code ec;
  if (!fs::is_directory(parent, ec)) return;
  for (const auto& e : fs::directory_iterator(parent, ec)) {
    const std::string f = e.path().filename().string();
    for (const char* kind : {".tmp.", ".old."}) {
      const std::string prefix = name + kind;
      if (f.rfind(prefix, 0) != 0) continue;
      char* end = nullptr;
      const long pid = std::strtol(f.c_str() + prefix.size(), &end, 10);
      if (end != nullptr && *end == '\0' && !ProcessAlive(pid)) fs::remove_all(e.path(), ec);
    }
  }
}

}  // namespace

void WriteFolderAtomically(const fs::path& dir, const std::string& marker, const std::function<void(const fs::path&)>& write) {
  RemoveStaleSiblings(dir);
  std::error_code ec;
  if (fs::exists(dir) && (!fs::is_directory(dir) || (!fs::is_empty(dir, ec) && !fs::exists(dir / marker))))
    throw std::runtime_error(dir.string() + " exists and is not an output folder of this command (no " + marker +
                             "); give a new or empty --out");
  const std::string pid = std::to_string(::getpid());
  const fs::path tmp = dir.string() + ".tmp." + pid, old = dir.string() + ".old." + pid;
  fs::remove_all(tmp, ec);
  MakeOutputDirectory(tmp);
  try {
    write(tmp);
  } catch (...) {
    fs::remove_all(tmp, ec);
    throw;
  }
  if (fs::exists(dir)) fs::rename(dir, old);
  fs::rename(tmp, dir);
  fs::remove_all(old, ec);
}

ProgressLine::ProgressLine(std::FILE* out, std::string unit, int total)
    : out_(out), unit_(std::move(unit)), total_(total), terminal_(::isatty(::fileno(out)) == 1),
      start_(std::chrono::steady_clock::now()), last_line_(start_) {}

void ProgressLine::Redraw(const std::string& line) {
  struct winsize ws {};
  const size_t width = ::ioctl(::fileno(out_), TIOCGWINSZ, &ws) == 0 && ws.ws_col > 10 ? ws.ws_col - 1 : 119;
  // Cut to the width: a wrapped line could not be redrawn in place. \033[K clears the rest.
  std::fprintf(out_, "\r%s\033[K", line.substr(0, width).c_str());
  std::fflush(out_);
  drawn_ = true;
}

bool ProgressLine::LogLineDue(double fraction, std::chrono::steady_clock::time_point now) const {
  if (last_fraction_ < 0) return true;
  if (fraction >= 1) return last_fraction_ < 1;
  return std::floor(20 * fraction + 1e-9) > std::floor(20 * last_fraction_ + 1e-9) ||
         std::chrono::duration<double>(now - last_line_).count() >= 30;
}

void ProgressLine::Update(int done) {
  const auto now = std::chrono::steady_clock::now();
  const double elapsed = std::chrono::duration<double>(now - start_).count();
  const std::string eta = done > 0 ? FormatDuration(elapsed / done * (total_ - done)) : "?";
  const double rate = elapsed > 0 ? done / elapsed : 0.0;
  if (terminal_) {
    const int width = 30, filled = total_ > 0 ? width * done / total_ : width;
    char buf[256];
    std::snprintf(buf, sizeof buf, "[%s%s] %d/%d  %.1f %s/s  ETA %s", std::string(static_cast<size_t>(filled), '#').c_str(),
                  std::string(static_cast<size_t>(width - filled), '.').c_str(), done, total_, rate, unit_.c_str(), eta.c_str());
    Redraw(buf);
    return;
  }
  // A whole line at each 5% of the work, or when 30 s have passed without one, and at the end.
  const bool step = total_ > 0 && 20 * done / total_ > 20 * last_done_ / total_;
  if (!step && done != total_ && std::chrono::duration<double>(now - last_line_).count() < 30) return;
  if (done == last_done_ && done != 0) return;
  std::fprintf(out_, "%d/%d %s (%d%%), %.1f %s/s, ETA %s\n", done, total_, unit_.c_str(), total_ > 0 ? 100 * done / total_ : 100,
               rate, unit_.c_str(), eta.c_str());
  std::fflush(out_);
  last_line_ = now;
  last_done_ = done;
}

void ProgressLine::Update(double fraction, double eta_seconds, const std::string& text) {
  fraction = std::clamp(std::isfinite(fraction) ? fraction : 0.0, 0.0, 1.0);
  const auto now = std::chrono::steady_clock::now();
  const std::string eta = eta_seconds < 0 ? "?" : FormatDuration(eta_seconds);
  char head[96];
  if (terminal_) {
    const int width = 20, filled = static_cast<int>(width * fraction);
    std::snprintf(head, sizeof head, "[%s%s] %3.0f%%  ETA %s  ", std::string(static_cast<size_t>(filled), '#').c_str(),
                  std::string(static_cast<size_t>(width - filled), '.').c_str(), 100 * fraction, eta.c_str());
    Redraw(head + text);
    return;
  }
  if (!LogLineDue(fraction, now)) return;
  std::snprintf(head, sizeof head, "%3.0f%% done, ETA %s", 100 * fraction, eta.c_str());
  std::fprintf(out_, "%s%s%s\n", head, text.empty() ? "" : ": ", text.c_str());
  std::fflush(out_);
  last_line_ = now;
  last_fraction_ = fraction;
}

void ProgressLine::Say(const std::string& line) {
  if (drawn_) std::fprintf(out_, "\r\033[K");
  drawn_ = false;
  std::fprintf(out_, "%s\n", line.c_str());
  std::fflush(out_);
}

void ProgressLine::Finish() {
  if (terminal_ && drawn_) std::fprintf(out_, "\n");
  drawn_ = false;
}

void PrintEpoch(const learn::ProgressEvent& ev) {
  std::printf("[%s] epoch %3d/%d  loss %.5f  dev mean %.3f median %.3f%s  %.1fs/epoch  ETA %s\n",
              learn::QuantityName(ev.predicts), ev.record.epoch, ev.epochs, ev.record.train_loss, ev.record.dev_mean,
              ev.record.dev_median, ev.improved ? " *" : "  ", ev.record.seconds, FormatDuration(ev.eta_seconds).c_str());
  std::fflush(stdout);
}

void PrintRegionEpoch(learn::Quantity q, const learn::RegionEpoch& e, int epochs, double eta) {
  std::printf("[%s] epoch %3d/%d  loss %.4f  dev top-1 %.3f top-2 %.3f  %.1fs/epoch  ETA %s\n", learn::QuantityName(q),
              e.epoch, epochs, e.train_loss, e.dev_accuracy, e.dev_top2, e.seconds, FormatDuration(eta).c_str());
  std::fflush(stdout);
}

void MakeOutputDirectory(const fs::path& dir) {
  std::error_code ec;
  fs::create_directories(dir, ec);
  if (!fs::is_directory(dir)) throw std::runtime_error(dir.string() + ": cannot create output directory");
}

const std::optional<PaperRow> FindPaperRow(const std::string& id) {
  static const std::array<PaperRow, 9> kRows = {{
      {"M1", "Bisk et al. (2016), published", 3.29, 3.47, 3.60, 3.70},
      {"M2", "paper's replication of Bisk et al.", 3.13, 3.42, 3.29, 3.50},
      {"M4", "restrictive advice w/o pre-trained model", 3.88, 3.83, 3.56, 3.43},
      {"M5", "4 regions restrictive advice", 2.23, 2.21, 2.18, 2.19},
      {"M6", "corrective advice", 2.76, 2.94, 2.72, 3.06},
      {"M7", "4 regions retry advice", 2.41, 3.02, 2.42, 3.14},
      {"M8", "2 regions self-generated advice", 3.01, 3.31, 3.08, 3.36},
      {"M9", "input-specific self-generated advice", 2.87, 3.12, 2.99, 3.26},
      // The row our no-person model is measured against: the best published model on the blank
      // corpus without advice (Tan & Bansal 2018, best non-ensemble; its source median is not quoted).
      {"auto", "Tan & Bansal (2018), no person", std::numeric_limits<double>::quiet_NaN(), 2.21, 2.78, 3.07,
       "Tan & Bansal 2018 (paper)"},
  }};
  for (const auto& r : kRows)
    if (id == r.id) return r;
  return std::nullopt;
}

std::string FormatPaperRow(const PaperRow& r, int width) {
  char buf[256];
  const std::string label = r.cited != nullptr ? r.cited : std::string(r.id) + " (paper)";
  std::snprintf(buf, sizeof buf, "%-*s", width, label.c_str());
  std::string out = buf;
  const double v[4] = {r.source_median, r.source_mean, r.target_median, r.target_mean};
  for (int i = 0; i < 4; ++i) {
    if (std::isnan(v[i]))
      std::snprintf(buf, sizeof buf, " %8s", "-");
    else
      std::snprintf(buf, sizeof buf, " %8.2f", v[i]);
    out += buf;
    if (i == 1) out += "  ";
  }
  return out;
}

nlohmann::json ReadJsonFile(const std::filesystem::path& file, const std::string& what) {
  try {
    return learn::ReadJsonFileStrict(file.string());
  } catch (const learn::JsonError& e) {
    throw std::runtime_error(file.string() + ":" + std::to_string(e.line()) + ": not " + what + ": " + e.reason());
  }
}

void RunParallel(size_t n, int threads, const std::function<void(size_t)>& job) {
  std::atomic<size_t> next{0};
  std::exception_ptr error;
  std::mutex mu;
  auto worker = [&] {
    for (size_t i = next++; i < n; i = next++) {
      try {
        job(i);
      } catch (...) {
        std::lock_guard<std::mutex> lock(mu);
        if (!error) error = std::current_exception();
      }
    }
  };
  std::vector<std::thread> pool;
  for (int t = 1; t < std::min<int>(threads, static_cast<int>(n)); ++t) pool.emplace_back(worker);
  worker();
  for (auto& t : pool) t.join();
  if (error) std::rethrow_exception(error);
}

LineLog::LineLog(const std::filesystem::path& file, bool sync) : file_(file), sync_(sync) {
  fd_ = ::open(file.c_str(), O_WRONLY | O_APPEND | O_CREAT | O_CLOEXEC, 0644);
  if (fd_ < 0) throw std::runtime_error(file.string() + ": cannot open for appending (" + std::strerror(errno) + ")");
}

LineLog::~LineLog() {
  if (fd_ >= 0) {
    ::fdatasync(fd_);
    ::close(fd_);
  }
}

void LineLog::Append(std::string line) {
  if (line.empty() || line.back() != '\n') line += '\n';
  if (line.find('\n') != line.size() - 1) throw std::invalid_argument(file_.string() + ": a log line holds a newline");
  const std::lock_guard<std::mutex> lock(mu_);
  // One write() per line: O_APPEND places it whole at the end.
  const ssize_t wrote = ::write(fd_, line.data(), line.size());
  if (wrote != static_cast<ssize_t>(line.size()))
    throw std::runtime_error(file_.string() + ": cannot append (" + (wrote < 0 ? std::string(std::strerror(errno)) : "short write") + ")");
  if (sync_ && ::fdatasync(fd_) != 0) throw std::runtime_error(file_.string() + ": cannot flush to disk (" + std::strerror(errno) + ")");
}

}  // namespace blocks::tools
