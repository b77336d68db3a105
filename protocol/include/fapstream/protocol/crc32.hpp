// CRC-32 (zlib's polynomial) of a byte span.
#pragma once
#include <cstdint>
#include <span>

namespace fapstream {

// CRC-32 of `bytes`, continuing from `crc` (start with 0).
std::uint32_t crc32_of(std::span<const std::uint8_t> bytes, std::uint32_t crc = 0);

}  // namespace fapstream
