#include "fapstream/common/fdp.hpp"

#include <charconv>

namespace fapstream {
namespace {

constexpr FdpInfo kFdps[kNumFdps] = {
#include "fdp_table_data.inc"
};

}  // namespace

std::string FdpId::str() const { return std::to_string(group) + "." + std::to_string(index); }

std::optional<FdpId> FdpId::parse(std::string_view text) {
  const auto dot = text.find('.');
  if (dot == std::string_view::npos || dot == 0 || dot + 1 == text.size()) return std::nullopt;
  unsigned g = 0, i = 0;
  const char* end = text.data() + text.size();
  auto r1 = std::from_chars(text.data(), text.data() + dot, g);
  if (r1.ec != std::errc{} || r1.ptr != text.data() + dot) return std::nullopt;
  auto r2 = std::from_chars(text.data() + dot + 1, end, i);
  if (r2.ec != std::errc{} || r2.ptr != end || g > 255 || i > 255) return std::nullopt;
  FdpId id{static_cast<std::uint8_t>(g), static_cast<std::uint8_t>(i)};
  if (fdp_slot(id) < 0) return std::nullopt;
  return id;
}

std::span<const FdpInfo, kNumFdps> fdp_table() { return std::span<const FdpInfo, kNumFdps>(kFdps); }

int fdp_slot(FdpId id) {
  // 84 entries: a linear scan is as fast as anything cleverer and needs no table to keep in sync.
  for (int s = 0; s < kNumFdps; ++s)
    if (kFdps[s].id == id) return s;
  return -1;
}

}  // namespace fapstream
