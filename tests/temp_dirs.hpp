// Test folders under ::testing::TempDir() (ctest points TMPDIR into the build folder; a test
// binary run by hand writes to /tmp): a folder a test makes is removed when that test passes
// and kept when it fails, for a look at what it wrote.
#pragma once
#include <gtest/gtest.h>

#include <filesystem>
#include <string>
#include <system_error>
#include <utility>
#include <vector>

namespace fapstream::test_temp {

class RemoveWhenPassed : public ::testing::EmptyTestEventListener {
 public:
  void add(std::string dir) { dirs_.push_back(std::move(dir)); }
  void OnTestEnd(const ::testing::TestInfo& info) override {
    if (info.result() != nullptr && info.result()->Passed())
      for (const std::string& d : dirs_) {
        std::error_code ec;  // best effort: a folder that will not go is not a test failure
        std::filesystem::remove_all(d, ec);
      }
    dirs_.clear();
  }

 private:
  std::vector<std::string> dirs_;
};

// Registers `dir` (made by the running test) for removal when the test passes; outside a test
// (a suite's set-up) nothing is registered.
inline void remove_when_passed(const std::string& dir) {
  if (::testing::UnitTest::GetInstance()->current_test_info() == nullptr) return;
  static RemoveWhenPassed* const listener = [] {
    auto* l = new RemoveWhenPassed;  // owned by GoogleTest from here
    ::testing::UnitTest::GetInstance()->listeners().Append(l);
    return l;
  }();
  listener->add(dir);
}

}  // namespace fapstream::test_temp
