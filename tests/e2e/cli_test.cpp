// Command-line behaviour of the executables: bad flag values are refused with a message naming
// the flag and the value; output flags do what they say.
#include <cmath>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "e2e/e2e_util.hpp"
#include "fapstream/common/fap_file.hpp"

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

// anim.fap keeps the analysis's fractions; --fap-integers writes the same FAPs in whole units.
TEST(Cli, ExtractWritesFractionsOrWithFapIntegersWholeUnits) {
  const std::string dir = fresh_dir();
  auto run = [&](const std::string& out, bool integers) {
    std::vector<std::string> args = {
        FAPSTREAM_ENCODER_EXE, "--vertices",   "2000", "--seconds", "1", "--quiet",
        "--extract",           dir + "/" + out};
    if (integers) args.push_back("--fap-integers");
    Child c(args, dir + "/" + out + ".log");
    ASSERT_EQ(c.wait(60), 0) << read_file(dir + "/" + out + ".log");
  };
  run("frac", false);
  run("int", true);
  const FapSequence f = read_fap_file(dir + "/frac/anim.fap");
  const FapSequence w = read_fap_file(dir + "/int/anim.fap");
  ASSERT_EQ(f.frames.size(), w.frames.size());
  ASSERT_GT(f.frames.size(), 10u);
  std::size_t fractional = 0;
  for (std::size_t k = 0; k < f.frames.size(); ++k)
    for (int fap = 3; fap <= kNumFaps; ++fap) {
      if (!f.frames[k].has(fap)) continue;
      const float v = f.frames[k].get(fap);
      fractional += v != std::nearbyint(v);
      ASSERT_EQ(w.frames[k].get(fap), std::nearbyint(v)) << k << " " << fap;
    }
  EXPECT_GT(fractional, 0u);
}

}  // namespace
}  // namespace fapstream::e2e
