// How a fapstream stream is laid out on NATS (encoder --publish, decoder --subscribe), without
// NATS itself: subjects, the stream name, and the three small envelopes. Byte layouts and the
// reasons behind them: docs/protocol.md §5. Only the nats rooms (encoder serve/nats, decoder
// client/nats) link libnats; this file is socket-free and fuzzable like the rest of protocol/.
//
// For a face published on subject NAME:
//   NAME                 core NATS, one message per fapstream message after the preamble
//                        (FapFrame, EndOfStream, Error): frame envelope + the framed message
//   NAME.session         JetStream, last message kept: manifest (session id, preamble chunk
//                        count and CRC) + the framed SessionInfo
//   NAME.preamble.K      JetStream, last message kept: chunk K of the framed Model+Fdps+Fat
#pragma once
#include <cstddef>
#include <cstdint>
#include <optional>
#include <span>
#include <string>
#include <string_view>
#include <vector>

#include "fapstream/protocol/wire.hpp"

namespace fapstream {

// Longest subject we accept (NATS has no hard limit; the server's control line does).
inline constexpr std::size_t kMaxNatsSubjectBytes = 200;
// Preamble bytes a manifest may announce: a Model and a Fat at their limits plus Fdps, framed.
inline constexpr std::uint64_t kMaxNatsPreambleBytes =
    2 * (std::uint64_t{kMaxModelBytes} + kFrameHeaderSize) + 1024;
// Smallest and largest chunk a manifest may announce (bytes of preamble per chunk message).
inline constexpr std::uint32_t kMinNatsChunkBytes = 1024;
inline constexpr std::uint32_t kMaxNatsChunkBytes = 64u << 20;
// Bytes our chunk and manifest envelopes add, plus room for NATS's own message headers; the
// encoder's chunk size is the server's max_payload minus this.
inline constexpr std::uint32_t kNatsChunkOverhead = 256;

// Throws Error("<flag>: ...") unless `subject` is a literal NATS subject we can publish on:
// 1..kMaxNatsSubjectBytes bytes, dot-separated non-empty tokens of [A-Za-z0-9_-], no
// wildcards, and not ending in one of our own sub-subjects ("session", "preamble").
void check_nats_subject(std::string_view subject, std::string_view flag);

// "nats://HOST:PORT[,nats://HOST:PORT...]" -> the URLs (a cluster's seed list). Throws
// Error("<flag>: ...") for another scheme, an empty host, or a port outside 1..65535.
std::vector<std::string> parse_nats_urls(std::string_view text, std::string_view flag);

// The subjects and the JetStream stream of a face (see the table above). The stream name is
// "FAPSTREAM_" + the subject with '.' as '_' (stream names may not contain dots).
std::string nats_session_subject(std::string_view subject);
std::string nats_preamble_subject(std::string_view subject, std::uint32_t chunk);
std::string nats_preamble_wildcard(std::string_view subject);  // NAME.preamble.*
std::string nats_stream_name(std::string_view subject);

// ---- Frame envelope (messages on NAME): 10 bytes before the framed fapstream message ----
inline constexpr std::uint8_t kNatsFrameMagic = 0xF5;
inline constexpr std::uint8_t kNatsFlagIntra = 0x01;  // the message is an intra FapFrame
inline constexpr std::size_t kNatsFrameEnvelopeBytes = 10;
struct NatsFrameEnvelope {
  std::uint32_t session = 0;  // the publishing session (random per encoder link)
  std::uint32_t seq = 0;      // messages published in this session before this one
  bool intra = false;
};
// Envelope + `framed` (one whole framed message).
std::vector<std::uint8_t> encode_nats_frame(const NatsFrameEnvelope& env,
                                            std::span<const std::uint8_t> framed);
// Splits a message from NAME. Returns false (with `why`) unless it is magic, known flags, and
// exactly one complete, CRC-valid framed message of type FapFrame, EndOfStream or Error whose
// intra flag matches the envelope's. `framed` then views that message inside `data`.
bool decode_nats_frame(std::span<const std::uint8_t> data, NatsFrameEnvelope& env,
                       std::span<const std::uint8_t>& framed, std::string& why);

// ---- Manifest (NAME.session) ----
inline constexpr std::uint8_t kNatsManifestMagic = 0xF6;
struct NatsManifest {
  std::uint32_t session = 0;
  std::uint32_t chunk_bytes = 0;           // preamble bytes per chunk (the last may be shorter)
  std::uint32_t chunks = 0;                // ceil(preamble_bytes / chunk_bytes); 0 = no preamble
  std::uint64_t preamble_bytes = 0;        // framed Model + Fdps + Fat, as on a TCP stream
  std::uint32_t preamble_crc = 0;          // crc32_of the whole preamble
  std::vector<std::uint8_t> session_info;  // the framed SessionInfo message
};
std::vector<std::uint8_t> encode_nats_manifest(const NatsManifest& m);
// Checks the limits above (before anything is allocated), chunks == ceil(bytes / chunk_bytes)
// and that session_info is one CRC-valid framed SessionInfo. nullopt (with `why`) otherwise.
std::optional<NatsManifest> decode_nats_manifest(std::span<const std::uint8_t> data,
                                                 std::string& why);

// ---- Preamble chunk (NAME.preamble.K): u8 magic, u32 session, u32 K, bytes ----
inline constexpr std::uint8_t kNatsChunkMagic = 0xF7;
std::vector<std::uint8_t> encode_nats_chunk(std::uint32_t session, std::uint32_t index,
                                            std::span<const std::uint8_t> bytes);
// The chunk's bytes when it belongs to `m` (session and index match, size is chunk_bytes or
// the remainder for the last); nullopt with `why` otherwise.
std::optional<std::span<const std::uint8_t>> decode_nats_chunk(std::span<const std::uint8_t> data,
                                                               const NatsManifest& m,
                                                               std::uint32_t index,
                                                               std::string& why);

}  // namespace fapstream
