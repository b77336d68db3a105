#include <gtest/gtest.h>

#include "fapstream/common/progress.hpp"

namespace fapstream {
namespace {

TEST(Progress, FormatsTheLine) {
  EXPECT_EQ(format_progress("encode", 450, 1000, 1.23), "\rencode 45% (450/1000) 1.2 s");
  EXPECT_EQ(format_progress("x", 999, 1000, 0), "\rx 99% (999/1000) 0.0 s");
  EXPECT_EQ(format_progress("x", 1000, 1000, 12.06), "\rx 100% (1000/1000) 12.1 s");
  EXPECT_EQ(format_progress("x", 0, 0, 0), "\rx 100% (0/0) 0.0 s");
}

TEST(Progress, SilentWhenStderrIsNotATerminal) {
  // GoogleTest's capture redirects fd 2 to a file, so isatty(2) is false inside.
  ::testing::internal::CaptureStderr();
  {
    Progress p("work", 10);
    for (std::size_t i = 0; i <= 10; ++i) p.update(i);
  }
  EXPECT_EQ(::testing::internal::GetCapturedStderr(), "");
}

}  // namespace
}  // namespace fapstream
