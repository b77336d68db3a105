// A one-line progress display on stderr, shown only when stderr is a terminal.
#pragma once
#include <chrono>
#include <cstddef>
#include <string>

namespace fapstream {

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
