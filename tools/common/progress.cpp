#include "common/progress.h"

#include <sys/ioctl.h>
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <cstdio>

namespace blocks::tools {

namespace fs = std::filesystem;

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

}  // namespace blocks::tools
