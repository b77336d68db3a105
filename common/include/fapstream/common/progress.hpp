// A one-line progress display on stderr, shown only when stderr is a terminal.
#pragma once
#include <chrono>
#include <cstddef>
#include <string>
#include <string_view>

namespace fapstream {

// The text one redraw prints: "\r<label> 45% (450/1000) 1.2 s" (percent rounded down,
// 100% when done >= total or total == 0; seconds with one decimal).
std::string format_progress(std::string_view label, std::size_t done, std::size_t total,
                            double seconds);

class Progress {
 public:
  Progress(std::string label, std::size_t total);
  ~Progress();  // finishes the line
  Progress(const Progress&) = delete;
  Progress& operator=(const Progress&) = delete;
  // Reports `done` of `total`; redraws at most ~10 times a second.
  void update(std::size_t done);

 private:
  std::string label_;
  std::size_t total_;
  bool enabled_;
  std::chrono::steady_clock::time_point start_, last_;
};

}  // namespace fapstream
