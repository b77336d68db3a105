#include "fapstream/common/progress.hpp"

#include <unistd.h>

#include <cstdio>

namespace fapstream {

std::string format_progress(std::string_view label, std::size_t done, std::size_t total,
                            double seconds) {
  const std::size_t pct = total ? (done >= total ? 100 : done * 100 / total) : 100;
  char buf[96];
  std::snprintf(buf, sizeof buf, " %zu%% (%zu/%zu) %.1f s", pct, done, total, seconds);
  // Appends, not "\r" + std::string(label): GCC 12 -O3 reports a false -Wrestrict on that.
  std::string out = "\r";
  out.append(label).append(buf);
  return out;
}

Progress::Progress(std::string label, std::size_t total)
    : label_(std::move(label)),
      total_(total),
      // Pipes and log files get no carriage-return noise.
      enabled_(::isatty(2) == 1),
      start_(std::chrono::steady_clock::now()),
      last_() {}

Progress::~Progress() {
  if (!enabled_ || last_ == std::chrono::steady_clock::time_point{}) return;
  std::fputc('\n', stderr);
}

void Progress::update(std::size_t done) {
  if (!enabled_) return;
  const auto now = std::chrono::steady_clock::now();
  const bool first = last_ == std::chrono::steady_clock::time_point{};
  if (!first && done < total_ && now - last_ < std::chrono::milliseconds(100)) return;
  last_ = now;
  const double s = std::chrono::duration<double>(now - start_).count();
  const std::string line = format_progress(label_, done, total_, s);
  std::fputs(line.c_str(), stderr);
  std::fflush(stderr);
}

}  // namespace fapstream
