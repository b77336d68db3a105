// encoder --version and decoder --version print the project version CMake was given.
#include <regex>
#include <string>

#include <gtest/gtest.h>

#include "e2e/e2e_util.hpp"

namespace fapstream::e2e {
namespace {

// Runs `exe --version` and returns what it printed (exit status must be 0).
std::string version_of(const std::string& exe, const std::string& name) {
  const std::string log = fresh_dir() + "/" + name + ".log";
  Child c({exe, "--version"}, log);
  EXPECT_EQ(c.wait(30), 0) << read_file(log);
  return read_file(log);
}

TEST(Version, BothExecutablesPrintTheCmakeProjectVersion) {
  // FAPSTREAM_VERSION is CMake's PROJECT_VERSION (common/CMakeLists.txt).
  ASSERT_TRUE(std::regex_match(std::string(FAPSTREAM_VERSION), std::regex(R"(\d+\.\d+\.\d+)")));
  EXPECT_EQ(version_of(FAPSTREAM_ENCODER_EXE, "encoder"),
            std::string("encoder (fapstream) ") + FAPSTREAM_VERSION + "\n");
  EXPECT_EQ(version_of(FAPSTREAM_DECODER_EXE, "decoder"),
            std::string("decoder (fapstream) ") + FAPSTREAM_VERSION + "\n");
}

}  // namespace
}  // namespace fapstream::e2e
