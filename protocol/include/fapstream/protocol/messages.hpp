// Message structs and their payload encode/decode. Layouts byte by byte: docs/protocol.md.
// encode_*() returns the payload only (framing.hpp adds type, length and CRC).
// decode_*() checks every length and count against the bytes left and the limits in wire.hpp
// before allocating, and throws Error("<source>: offset N: <reason>") on anything malformed,
// including trailing bytes.
#pragma once
#include <bitset>
#include <cstdint>
#include <optional>
#include <span>
#include <string>
#include <string_view>
#include <vector>

#include <glm/vec3.hpp>

#include "fapstream/common/fapu.hpp"
#include "fapstream/common/fat.hpp"
#include "fapstream/common/fdp_map.hpp"
#include "fapstream/common/mesh.hpp"
#include "fapstream/protocol/fap_codec.hpp"
#include "fapstream/protocol/wire.hpp"

namespace fapstream {

using Bytes = std::vector<std::uint8_t>;

// Decoder -> encoder, first message.
// Payload: "FAPS", u16 version, u8 mode, u16 token length (<= 256), token bytes.
struct Hello {
  std::uint16_t version = kProtocolVersion;
  ClientMode mode = ClientMode::kLower;
  std::string token;  // shared secret, may be empty
  bool operator==(const Hello&) const = default;
};
Bytes encode_hello(const Hello& m);
// Checks the magic. When the version differs from kProtocolVersion, returns a Hello with only
// `version` filled (the rest of a foreign version's payload is not parsed), so the encoder can
// answer Error(kVersionMismatch).
Hello decode_hello(std::span<const std::uint8_t> payload, std::string_view source = "Hello");

// Encoder -> decoder, answer to Hello.
struct SessionInfo {
  double fps = 25.0;                  // > 0, finite
  std::uint32_t frame_count = 0;      // 0 = live (unknown length)
  CodecParams codec;                  // codec id, fap_quant, intra period, FAP mask (68 bits)
  FapuValues fapu;                    // ES0 IRISD0 ENS0 MNS0 MW0 in model units
  bool has_head_translation = false;  // frames may carry a head translation
  std::uint32_t vertex_count = 0;     // of the face model (0 in lower mode / no model)
  bool operator==(const SessionInfo& o) const;
};
Bytes encode_session_info(const SessionInfo& m);
// Also runs check_codec_params (so a decoder can be built from it).
SessionInfo decode_session_info(std::span<const std::uint8_t> payload,
                                std::string_view source = "SessionInfo");

// Encoder -> decoder: refusal or fatal condition. Text is UTF-8 (not validated), <= 4096 bytes.
struct ErrorMessage {
  ErrorCode code = ErrorCode::kInternal;
  std::string text;
  bool operator==(const ErrorMessage&) const = default;
};
Bytes encode_error(const ErrorMessage& m);
// Unknown codes are accepted (newer peers may add codes); text is cut at 4096 bytes.
ErrorMessage decode_error(std::span<const std::uint8_t> payload, std::string_view source = "Error");

// Higher-mode preamble: the neutral mesh (Model) and the FAT (Fat) are in preamble.hpp.

// Higher-mode preamble: FDP map. Payload: u16 count (<= 84), count x (u8 group, u8 index,
// u32 vertex). Points must be standard and unique.
Bytes encode_fdps(const FdpMap& map);
// When vertex_count > 0, every vertex index must be < vertex_count.
FdpMap decode_fdps(std::span<const std::uint8_t> payload, std::uint32_t vertex_count,
                   std::string_view source = "Fdps");

// One coded frame. Payload: u32 index, u64 send_time_us, u8 flags, u16 codec payload length,
// codec payload, [3 x f32 head translation when flags has kFrameFlagHeadTranslation].
struct FapFrameMessage {
  std::uint32_t index = 0;         // 0-based frame number in the stream
  std::uint64_t send_time_us = 0;  // encoder steady clock, microseconds
  bool intra = false;
  std::vector<std::uint8_t> payload;          // codec payload (<= kMaxFapCodecPayload)
  std::optional<glm::vec3> head_translation;  // model units
  bool operator==(const FapFrameMessage&) const = default;
};
Bytes encode_fap_frame(const FapFrameMessage& m);
// Rejects unknown flag bits and non-finite head translations.
FapFrameMessage decode_fap_frame(std::span<const std::uint8_t> payload,
                                 std::string_view source = "FapFrame");

// Last message of a finite stream. Payload: u32 frames sent.
struct EndOfStream {
  std::uint32_t frames_sent = 0;
  bool operator==(const EndOfStream&) const = default;
};
Bytes encode_end_of_stream(const EndOfStream& m);
EndOfStream decode_end_of_stream(std::span<const std::uint8_t> payload,
                                 std::string_view source = "EndOfStream");

}  // namespace fapstream
