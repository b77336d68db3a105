// The 84 MPEG-4 Face Definition Points (feature points), ids like "2.1" (group.index).
#pragma once
#include <compare>
#include <cstdint>
#include <optional>
#include <span>
#include <string>
#include <string_view>

namespace fapstream {

inline constexpr int kNumFdps = 84;

struct FdpId {
  std::uint8_t group = 0;  // 2..11
  std::uint8_t index = 0;  // 1..n within the group
  auto operator<=>(const FdpId&) const = default;
  std::string str() const;  // "2.1"
  // Parses "G.I"; nullopt when the text is not one of the 84 standard points.
  static std::optional<FdpId> parse(std::string_view text);
};

struct FdpInfo {
  FdpId id;
  std::string_view description;
  char side;  // 'L' (face's left), 'R', 'C' (centre)
};

// The 84 points in standard order (2.1 .. 11.6).
std::span<const FdpInfo, kNumFdps> fdp_table();

// Position of `id` in fdp_table(), or -1 when it is not a standard point.
int fdp_slot(FdpId id);

}  // namespace fapstream
