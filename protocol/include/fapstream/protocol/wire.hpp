// Every fact of the fapstream wire protocol in one place: magic, version, message type numbers,
// error codes, flags and per-type size limits. Byte-by-byte layouts: docs/protocol.md.
//
// A frame on the TCP stream is: u8 type, u32 payload length, u32 CRC-32 (zlib) of the payload,
// then the payload. All integers little-endian, floats IEEE-754 little-endian.
#pragma once
#include <array>
#include <cstddef>
#include <cstdint>
#include <string_view>

namespace fapstream {

// "FAPS", first 4 bytes of the Hello payload.
inline constexpr std::array<std::uint8_t, 4> kProtocolMagic = {'F', 'A', 'P', 'S'};
// Bumped on any incompatible change. Hello's magic + version stay at payload offsets 0..5 in
// every version, so a peer can always answer a mismatch with Error(kVersionMismatch).
inline constexpr std::uint16_t kProtocolVersion = 9;

// u8 type + u32 length + u32 CRC-32.
inline constexpr std::size_t kFrameHeaderSize = 9;

// Message type numbers are fixed forever; unknown numbers are rejected by the frame parser.
enum class MsgType : std::uint8_t {
  kHello = 1,        // decoder -> encoder
  kSessionInfo = 2,  // encoder -> decoder, answer to Hello
  kError = 3,        // encoder -> decoder (answer to Hello, or any time before closing)
  kModel = 4,     // encoder -> decoder, higher mode preamble: mesh (range-coded grid, preamble.hpp)
  kFdps = 5,      // higher mode preamble: FdpMap
  kFat = 6,       // higher mode preamble: FAT (range-coded grid, preamble.hpp)
  kFapFrame = 7,  // one coded frame
  kEndOfStream = 8,  // last message of a finite stream
};
inline constexpr std::uint8_t kMinMsgType = 1;
inline constexpr std::uint8_t kMaxMsgType = 8;

// Which side may send a type. The frame parser of each side accepts only the other side's types.
enum class Direction : std::uint8_t {
  kToEncoder,  // bytes the encoder receives: Hello only
  kToDecoder,  // bytes the decoder receives: everything else
};

// Hello.mode.
enum class ClientMode : std::uint8_t {
  kLower = 0,   // FAP frames only (the decoder has its own face)
  kHigher = 1,  // wants Model + Fdps + Fat before the frames
};

// Error.code.
enum class ErrorCode : std::uint16_t {
  kVersionMismatch = 1,  // Hello.version != kProtocolVersion
  kBadToken = 2,         // token does not match the server's
  kTooManyClients = 3,
  kBadMessage = 4,       // malformed or unexpected message (text says why)
  kShuttingDown = 5,     // server is stopping
  kUnsupportedMode = 6,  // e.g. higher mode requested but the server has no model
  kInternal = 7,
};

// SessionInfo.codec: which FAP codec fills FapFrame payloads.
enum class CodecId : std::uint8_t {
  kMpeg4 = 1,      // ISO 14496-2 predictive mode (anchor), docs/codec.md
  kFapstream = 2,  // default: adaptive binary arithmetic coder, docs/codec.md
};

// FapFrame.flags bits.
inline constexpr std::uint8_t kFrameFlagIntra = 0x01;
inline constexpr std::uint8_t kFrameFlagHeadTranslation = 0x02;
inline constexpr std::uint8_t kFrameFlagsKnown = 0x03;  // any other bit set => rejected

// ---- Limits (checked before anything is allocated) ----
inline constexpr std::size_t kMaxTokenBytes = 256;
inline constexpr std::size_t kMaxErrorTextBytes = 4096;
inline constexpr std::size_t kMaxSubMeshNameBytes = 256;
inline constexpr std::uint32_t kMaxSubMeshes = 4096;
inline constexpr std::uint32_t kMaxVertices = 16u << 20;     // 16 Mi vertices
inline constexpr std::uint32_t kMaxTriangles = 32u << 20;    // 32 Mi triangles
inline constexpr std::uint32_t kMaxModelBytes = 256u << 20;  // Model: compressed and inflated
inline constexpr std::uint32_t kMaxFatBytes = 256u << 20;    // Fat: compressed and inflated
inline constexpr std::uint32_t kMaxFapFramePayload = 4096;   // whole FapFrame message payload
// Codec payload inside a FapFrame (the rest is index, time, flags, length, head translation).
inline constexpr std::uint32_t kMaxFapCodecPayload = kMaxFapFramePayload - 32;
inline constexpr std::uint32_t kMaxFdpsPayload = 2 + 84 * 6;
inline constexpr std::uint32_t kMaxHelloPayload = 4 + 2 + 1 + 2 + kMaxTokenBytes;
inline constexpr std::uint32_t kMaxErrorPayload = 2 + 2 + kMaxErrorTextBytes;
// SessionInfo: the fixed 74 bytes, 66 range overrides (3 B), 66 predictors (7 B), a transform
// of 66 FAPs (5 B each, then the range-coded basis: 2.5-3.2 KB for 50 FAPs) and the trained
// priors (range-coded, under 1 KB for all 510).
inline constexpr std::uint32_t kMaxSessionInfoPayload = 24 * 1024;
inline constexpr std::uint32_t kMaxEndOfStreamPayload = 4;
// Intra period and quantiser bounds (SessionInfo).
inline constexpr int kMaxFapQuant = 31;
inline constexpr int kMaxIntraPeriod = 65535;

// Largest payload allowed for `type` (0 for an unknown type).
constexpr std::uint32_t max_payload(MsgType type) {
  switch (type) {
    case MsgType::kHello:
      return kMaxHelloPayload;
    case MsgType::kSessionInfo:
      return kMaxSessionInfoPayload;
    case MsgType::kError:
      return kMaxErrorPayload;
    case MsgType::kModel:
      return kMaxModelBytes;
    case MsgType::kFdps:
      return kMaxFdpsPayload;
    case MsgType::kFat:
      return kMaxFatBytes;
    case MsgType::kFapFrame:
      return kMaxFapFramePayload;
    case MsgType::kEndOfStream:
      return kMaxEndOfStreamPayload;
  }
  return 0;
}

constexpr bool is_known_msg_type(std::uint8_t t) { return t >= kMinMsgType && t <= kMaxMsgType; }

// True when `type` may be sent towards `dir`.
constexpr bool allowed_direction(MsgType type, Direction dir) {
  return (type == MsgType::kHello) == (dir == Direction::kToEncoder);
}

// "Hello", "SessionInfo", ... ("unknown" otherwise).
std::string_view msg_type_name(MsgType type);
// "version mismatch", "bad token", ...
std::string_view error_code_name(ErrorCode code);
// "mpeg4" / "fapstream" ("unknown" otherwise).
std::string_view codec_name(CodecId codec);

}  // namespace fapstream
