// Live Link Face UDP packets (ARKit mode, version 6: what Unreal's LiveLinkFace plugin reads),
// parsed strictly and without Asio, so the parser can be fuzzed (tests/fuzz/livelink_packet.cpp)
// and used by the UDP input (encoder/src/live/udp.cpp), the tests and the benches.
//
// Layout (big-endian, no padding, strings not terminated; docs/livelink.md):
//   u8 version (6) | i32 Ld | Ld bytes device id | i32 Ls | Ls bytes subject name |
//   i32 frame number | f32 sub-frame [0, 1) | i32 fps numerator | i32 fps denominator |
//   u8 value count (61) | 61 x f32 values (52 ARKit weights in ARKit's enumeration order, then
//   HeadYaw, HeadPitch, HeadRoll, LeftEyeYaw/Pitch/Roll, RightEyeYaw/Pitch/Roll in radians).
// A header-only packet (25 + Ld + Ls bytes: no count, no values) means "no face tracked".
#pragma once
#include <array>
#include <cstddef>
#include <cstdint>
#include <span>
#include <string_view>
#include <vector>

#include <glm/vec3.hpp>

#include "fapstream/encoder/livelink.hpp"

namespace fapstream {

inline constexpr std::uint8_t kLiveLinkVersion = 6;
inline constexpr std::size_t kLiveLinkValues = 61;  // 52 weights + 9 angles
// Longest device id / subject name accepted, bytes (the app sends a 36-byte UUID and the
// phone's name); longer ones are a malformed packet, not a reason to allocate.
inline constexpr std::size_t kLiveLinkMaxName = 256;
// Bytes of a header-only packet without its two strings, and of a full one.
inline constexpr std::size_t kLiveLinkHeaderBytes = 25;
inline constexpr std::size_t kLiveLinkFullBytes = kLiveLinkHeaderBytes + 1 + 4 * kLiveLinkValues;
// Largest valid datagram, bytes (a receive buffer of this size + 1 detects oversized ones).
inline constexpr std::size_t kLiveLinkMaxPacket = kLiveLinkFullBytes + 2 * kLiveLinkMaxName;

// The 61 value names in packet order (52 ARKit names as in the CSV header, then the 9 angles).
std::span<const std::string_view> livelink_packet_value_names();

// One parsed packet. The strings point into the parsed bytes (no allocation): copy them to
// keep them longer than the datagram buffer.
struct LiveLinkPacket {
  std::string_view device_id;
  std::string_view subject;
  std::int32_t frame = 0;     // timecode in frames at fps_num / fps_den since 00:00:00:00
  float subframe = 0;         // 0 <= x < 1
  std::int32_t fps_num = 60;  // > 0
  std::int32_t fps_den = 1;   // > 0
  bool has_face = false;      // false: header-only packet (face lost), values unset
  std::array<float, kLiveLinkValues> values{};  // packet order (livelink_packet_value_names)
  // Seconds of the timecode: (frame + subframe) * fps_den / fps_num.
  double seconds() const;
  double fps() const { return static_cast<double>(fps_num) / fps_den; }
};

enum class LiveLinkParse : std::uint8_t {
  kOk,          // a full packet (has_face true)
  kNoFace,      // a valid header-only packet (has_face false)
  kTruncated,   // shorter than its own lengths say
  kOversized,   // bytes after the end of a full packet, or longer than kLiveLinkMaxPacket
  kBadVersion,  // version byte other than 6
  kBadLength,   // a string length < 0 or > kLiveLinkMaxName
  kBadCount,    // value count other than 61
  kBadRate,     // fps numerator or denominator <= 0, rate above 1000, frame < 0, bad sub-frame
  kNonFinite,   // a value that is NaN or infinite
  kOutOfRange,  // a weight outside [-1, 2] or an angle beyond 2 pi (as the CSV reader)
};
inline constexpr std::size_t kLiveLinkParseResults = 10;
const char* livelink_parse_name(LiveLinkParse r);  // "ok", "no_face", "truncated", ...

// Parses one datagram. Never reads outside `bytes`, never allocates, never throws. On kOk /
// kNoFace `out` holds the packet; on any other result `out` is unspecified.
LiveLinkParse parse_livelink_packet(std::span<const std::uint8_t> bytes, LiveLinkPacket& out);

// The datagram of `p` (values only when p.has_face). For the tests, the seeds and
// scripts/livelink-replay's equivalent; strings longer than kLiveLinkMaxName are cut.
std::vector<std::uint8_t> encode_livelink_packet(const LiveLinkPacket& p);

// One face sample, whatever it came from: 52 weights in packet (ARKit enumeration) order and
// the head / eye angles, radians, (yaw, pitch, roll) as the app sends them.
struct LiveLinkSample {
  std::array<float, kArkitShapes> weights{};
  glm::vec3 head{0.f}, left_eye{0.f}, right_eye{0.f};  // left = the performer's left
};
LiveLinkSample sample_from_packet(const LiveLinkPacket& p);  // p.has_face must be true
// Row `row` of a CSV capture, its columns mapped to packet order by name (the CSV's column
// order differs). Throws Error for a capture whose shape names are not the 52 ARKit names.
LiveLinkSample sample_from_capture(const LiveLinkCapture& cap, std::size_t row);
// The packet a phone would send for `s` (the replay's and the tests' sender).
LiveLinkPacket packet_from_sample(const LiveLinkSample& s);

}  // namespace fapstream
