// Regression tests for inflate_payload's output buffer (hardening, docs/reliability.md): it
// grows with what the zlib stream produces, so a tiny Model/Fat message that states 256 MiB
// no longer makes the decoder allocate and zero 256 MiB before the stream is looked at.
#include <fcntl.h>
#include <unistd.h>

#include <cstdint>
#include <cstdlib>
#include <fstream>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "fapstream/common/error.hpp"
#include "fapstream/protocol/messages.hpp"
#include "fapstream/protocol/wire.hpp"

namespace fapstream {
namespace {

long status_kib(const char* key) {
  std::ifstream in("/proc/self/status");
  std::string line;
  const std::string k = std::string(key) + ":";
  while (std::getline(in, line))
    if (line.rfind(k, 0) == 0) return std::strtol(line.c_str() + k.size(), nullptr, 10);
  return -1;
}

// Resets the peak RSS (VmHWM) to the current RSS (Linux clear_refs, value 5).
bool reset_peak_rss() {
  const int fd = ::open("/proc/self/clear_refs", O_WRONLY);
  if (fd < 0) return false;
  const bool ok = ::write(fd, "5", 1) == 1;
  ::close(fd);
  return ok;
}

TEST(InflateGrowth, LargeStreamsAcrossManyGrowthStepsInflateExactly) {
  // 3 MiB + 7 bytes: the buffer doubles from 64 KiB several times and ends off a power of two.
  std::vector<std::uint8_t> raw((3u << 20) + 7);
  std::uint32_t x = 1;
  for (auto& b : raw) b = static_cast<std::uint8_t>((x = x * 1103515245u + 12345u) >> 27);
  const Bytes p = compress_payload(raw, 6);
  EXPECT_EQ(inflate_payload(p, kMaxModelBytes, "Model"), raw);
  // Stated one byte less / more than the stream holds: refused with the documented reasons.
  Bytes less = p, more = p;
  const auto n = static_cast<std::uint32_t>(raw.size());
  for (int i = 0; i < 4; ++i) less[i] = static_cast<std::uint8_t>((n - 1) >> (8 * i));
  for (int i = 0; i < 4; ++i) more[i] = static_cast<std::uint8_t>((n + 1) >> (8 * i));
  try {
    inflate_payload(less, kMaxModelBytes, "Model");
    ADD_FAILURE() << "no error";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("inflates to more than the stated"), std::string::npos)
        << e.what();
  }
  try {
    inflate_payload(more, kMaxModelBytes, "Model");
    ADD_FAILURE() << "no error";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("stated " + std::to_string(n + 1)), std::string::npos)
        << e.what();
  }
}

TEST(InflateGrowth, TinyMessageStating256MiBDoesNotAllocateIt) {
  const std::vector<std::uint8_t> small(100, 7);
  Bytes p = compress_payload(small, 6);
  for (int i = 0; i < 4; ++i) p[i] = static_cast<std::uint8_t>(kMaxModelBytes >> (8 * i));
  if (!reset_peak_rss()) GTEST_SKIP() << "/proc/self/clear_refs not writable";
  const long before = status_kib("VmRSS");
  EXPECT_THROW(decode_model(p), Error);  // inflates to 100 bytes, stated 256 MiB
  const long peak = status_kib("VmHWM");
  ASSERT_GT(before, 0);
  EXPECT_LT(peak - before, 32 * 1024) << "peak RSS grew by " << (peak - before) << " KiB";
}

}  // namespace
}  // namespace fapstream
