// Live Link Face UDP packet parser and writer (livelink_packet.hpp). Plain C++: the bytes come
// from anyone on the network, so every length is checked before it is used and nothing here
// allocates while parsing.
#include "fapstream/encoder/livelink_packet.hpp"

#include <algorithm>
#include <bit>
#include <cmath>
#include <cstring>
#include <string>

#include "fapstream/common/error.hpp"

namespace fapstream {
namespace {

constexpr std::array<std::string_view, kLiveLinkValues> kNames = {"EyeBlinkLeft",
                                                                  "EyeLookDownLeft",
                                                                  "EyeLookInLeft",
                                                                  "EyeLookOutLeft",
                                                                  "EyeLookUpLeft",
                                                                  "EyeSquintLeft",
                                                                  "EyeWideLeft",
                                                                  "EyeBlinkRight",
                                                                  "EyeLookDownRight",
                                                                  "EyeLookInRight",
                                                                  "EyeLookOutRight",
                                                                  "EyeLookUpRight",
                                                                  "EyeSquintRight",
                                                                  "EyeWideRight",
                                                                  "JawForward",
                                                                  "JawLeft",
                                                                  "JawRight",
                                                                  "JawOpen",
                                                                  "MouthClose",
                                                                  "MouthFunnel",
                                                                  "MouthPucker",
                                                                  "MouthLeft",
                                                                  "MouthRight",
                                                                  "MouthSmileLeft",
                                                                  "MouthSmileRight",
                                                                  "MouthFrownLeft",
                                                                  "MouthFrownRight",
                                                                  "MouthDimpleLeft",
                                                                  "MouthDimpleRight",
                                                                  "MouthStretchLeft",
                                                                  "MouthStretchRight",
                                                                  "MouthRollLower",
                                                                  "MouthRollUpper",
                                                                  "MouthShrugLower",
                                                                  "MouthShrugUpper",
                                                                  "MouthPressLeft",
                                                                  "MouthPressRight",
                                                                  "MouthLowerDownLeft",
                                                                  "MouthLowerDownRight",
                                                                  "MouthUpperUpLeft",
                                                                  "MouthUpperUpRight",
                                                                  "BrowDownLeft",
                                                                  "BrowDownRight",
                                                                  "BrowInnerUp",
                                                                  "BrowOuterUpLeft",
                                                                  "BrowOuterUpRight",
                                                                  "CheekPuff",
                                                                  "CheekSquintLeft",
                                                                  "CheekSquintRight",
                                                                  "NoseSneerLeft",
                                                                  "NoseSneerRight",
                                                                  "TongueOut",
                                                                  "HeadYaw",
                                                                  "HeadPitch",
                                                                  "HeadRoll",
                                                                  "LeftEyeYaw",
                                                                  "LeftEyePitch",
                                                                  "LeftEyeRoll",
                                                                  "RightEyeYaw",
                                                                  "RightEyePitch",
                                                                  "RightEyeRoll"};

std::uint32_t be32(const std::uint8_t* p) {
  return (std::uint32_t{p[0]} << 24) | (std::uint32_t{p[1]} << 16) | (std::uint32_t{p[2]} << 8) |
         std::uint32_t{p[3]};
}
void put32(std::vector<std::uint8_t>& b, std::uint32_t v) {
  for (int s = 24; s >= 0; s -= 8) b.push_back(static_cast<std::uint8_t>(v >> s));
}

}  // namespace

std::span<const std::string_view> livelink_packet_value_names() { return kNames; }

double LiveLinkPacket::seconds() const {
  return (static_cast<double>(frame) + subframe) * fps_den / fps_num;
}

const char* livelink_parse_name(LiveLinkParse r) {
  switch (r) {
    case LiveLinkParse::kOk:
      return "ok";
    case LiveLinkParse::kNoFace:
      return "no_face";
    case LiveLinkParse::kTruncated:
      return "truncated";
    case LiveLinkParse::kOversized:
      return "oversized";
    case LiveLinkParse::kBadVersion:
      return "bad_version";
    case LiveLinkParse::kBadLength:
      return "bad_length";
    case LiveLinkParse::kBadCount:
      return "bad_count";
    case LiveLinkParse::kBadRate:
      return "bad_rate";
    case LiveLinkParse::kNonFinite:
      return "non_finite";
    case LiveLinkParse::kOutOfRange:
      return "out_of_range";
  }
  return "?";
}

LiveLinkParse parse_livelink_packet(std::span<const std::uint8_t> b, LiveLinkPacket& out) {
  const std::size_t n = b.size();
  if (n > kLiveLinkMaxPacket) return LiveLinkParse::kOversized;
  if (n < 1) return LiveLinkParse::kTruncated;
  if (b[0] != kLiveLinkVersion) return LiveLinkParse::kBadVersion;
  std::size_t at = 1;
  // Each string: a signed 32-bit length, bounded before it is added to the offset.
  for (std::string_view* s : {&out.device_id, &out.subject}) {
    if (n < at + 4) return LiveLinkParse::kTruncated;
    const auto len = static_cast<std::int32_t>(be32(&b[at]));
    at += 4;
    if (len < 0 || static_cast<std::size_t>(len) > kLiveLinkMaxName)
      return LiveLinkParse::kBadLength;
    if (n < at + static_cast<std::size_t>(len)) return LiveLinkParse::kTruncated;
    *s = std::string_view(reinterpret_cast<const char*>(&b[at]), static_cast<std::size_t>(len));
    at += static_cast<std::size_t>(len);
  }
  if (n < at + 16) return LiveLinkParse::kTruncated;
  out.frame = static_cast<std::int32_t>(be32(&b[at]));
  out.subframe = std::bit_cast<float>(be32(&b[at + 4]));
  out.fps_num = static_cast<std::int32_t>(be32(&b[at + 8]));
  out.fps_den = static_cast<std::int32_t>(be32(&b[at + 12]));
  at += 16;
  if (out.fps_num <= 0 || out.fps_den <= 0 || out.frame < 0 ||
      static_cast<double>(out.fps_num) > 1000.0 * out.fps_den ||
      !(out.subframe >= 0.f && out.subframe < 1.f))
    return LiveLinkParse::kBadRate;
  if (n == at) {
    out.has_face = false;
    return LiveLinkParse::kNoFace;
  }
  const std::uint8_t count = b[at++];
  if (count != kLiveLinkValues) return LiveLinkParse::kBadCount;
  if (n < at + 4 * kLiveLinkValues) return LiveLinkParse::kTruncated;
  if (n > at + 4 * kLiveLinkValues) return LiveLinkParse::kOversized;
  bool range_ok = true;
  for (std::size_t i = 0; i < kLiveLinkValues; ++i) {
    const float v = std::bit_cast<float>(be32(&b[at + 4 * i]));
    if (!std::isfinite(v)) return LiveLinkParse::kNonFinite;
    // The CSV reader's limits: captures reach weights of ~1.08, angles stay within a turn.
    range_ok = range_ok && (i < kArkitShapes ? (v >= -1.f && v <= 2.f) : std::abs(v) <= 6.2831853f);
    out.values[i] = v;
  }
  if (!range_ok) return LiveLinkParse::kOutOfRange;
  out.has_face = true;
  return LiveLinkParse::kOk;
}

std::vector<std::uint8_t> encode_livelink_packet(const LiveLinkPacket& p) {
  std::vector<std::uint8_t> b;
  b.reserve(kLiveLinkMaxPacket);
  b.push_back(kLiveLinkVersion);
  for (std::string_view s : {p.device_id, p.subject}) {
    s = s.substr(0, std::min(s.size(), kLiveLinkMaxName));
    put32(b, static_cast<std::uint32_t>(s.size()));
    b.insert(b.end(), s.begin(), s.end());
  }
  put32(b, static_cast<std::uint32_t>(p.frame));
  put32(b, std::bit_cast<std::uint32_t>(p.subframe));
  put32(b, static_cast<std::uint32_t>(p.fps_num));
  put32(b, static_cast<std::uint32_t>(p.fps_den));
  if (p.has_face) {
    b.push_back(static_cast<std::uint8_t>(kLiveLinkValues));
    for (float v : p.values) put32(b, std::bit_cast<std::uint32_t>(v));
  }
  return b;
}

LiveLinkSample sample_from_packet(const LiveLinkPacket& p) {
  LiveLinkSample s;
  std::copy_n(p.values.begin(), kArkitShapes, s.weights.begin());
  const float* a = p.values.data() + kArkitShapes;
  s.head = {a[0], a[1], a[2]};
  s.left_eye = {a[3], a[4], a[5]};
  s.right_eye = {a[6], a[7], a[8]};
  return s;
}

LiveLinkSample sample_from_capture(const LiveLinkCapture& cap, std::size_t row) {
  if (cap.shapes.size() != kArkitShapes || row >= cap.rows())
    throw Error("Live Link capture: expected 52 shapes and row < " + std::to_string(cap.rows()));
  LiveLinkSample s;
  for (std::size_t i = 0; i < kArkitShapes; ++i) {
    const auto it = std::find(cap.shapes.begin(), cap.shapes.end(), kNames[i]);
    if (it == cap.shapes.end())
      throw Error("Live Link capture: no column " + std::string(kNames[i]));
    s.weights[i] =
        cap.weights[row * kArkitShapes + static_cast<std::size_t>(it - cap.shapes.begin())];
  }
  s.head = cap.head[row];
  s.left_eye = cap.left_eye[row];
  s.right_eye = cap.right_eye[row];
  return s;
}

LiveLinkPacket packet_from_sample(const LiveLinkSample& s) {
  LiveLinkPacket p;
  p.has_face = true;
  std::copy(s.weights.begin(), s.weights.end(), p.values.begin());
  float* a = p.values.data() + kArkitShapes;
  for (int k = 0; k < 3; ++k) {
    a[k] = s.head[k];
    a[3 + k] = s.left_eye[k];
    a[6 + k] = s.right_eye[k];
  }
  return p;
}

}  // namespace fapstream
