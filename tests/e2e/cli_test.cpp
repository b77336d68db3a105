// Bad flag values are refused by the executables with a message naming the flag and the value.
#include <string>

#include <gtest/gtest.h>

#include "e2e/e2e_util.hpp"

namespace fapstream::e2e {
namespace {

TEST(Cli, EncoderRefusesARidgeOutsideZeroToOne) {
  for (const std::string v : {"-1", "0", "2", "1e-3x"}) {
    const std::string log = fresh_dir() + "/ridge.log";
    Child c({FAPSTREAM_ENCODER_EXE, "--fat-ridge", v, "--extract", fresh_dir() + "/out"}, log);
    EXPECT_NE(c.wait(30), 0) << v;
    EXPECT_NE(read_file(log).find("--fat-ridge: '" + v + "' is not a ridge in (0, 1]"),
              std::string::npos)
        << read_file(log);
  }
}

}  // namespace
}  // namespace fapstream::e2e
