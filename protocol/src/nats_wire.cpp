#include "fapstream/protocol/nats_wire.hpp"

#include <algorithm>
#include <charconv>

#include "fapstream/common/error.hpp"
#include "fapstream/protocol/byte_io.hpp"
#include "fapstream/protocol/crc32.hpp"
#include "fapstream/protocol/messages.hpp"

namespace fapstream {

namespace {

bool subject_char(char c) {
  return (c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') || (c >= '0' && c <= '9') || c == '_' ||
         c == '-';
}

std::uint32_t read_u32(std::span<const std::uint8_t> b, std::size_t at) {
  return static_cast<std::uint32_t>(b[at]) | static_cast<std::uint32_t>(b[at + 1]) << 8 |
         static_cast<std::uint32_t>(b[at + 2]) << 16 | static_cast<std::uint32_t>(b[at + 3]) << 24;
}

// One whole framed message in `b`, checked the way FrameParser checks a frame (type, size
// limit, CRC) but without copying: these checks run on every message a subscriber receives.
bool check_one_frame(std::span<const std::uint8_t> b, MsgType& type, std::string& why) {
  if (b.size() < kFrameHeaderSize) {
    why = "shorter than a frame header";
    return false;
  }
  if (!is_known_msg_type(b[0])) {
    why = "unknown message type " + std::to_string(b[0]);
    return false;
  }
  type = static_cast<MsgType>(b[0]);
  const std::uint32_t len = read_u32(b, 1);
  if (len > max_payload(type) || len != b.size() - kFrameHeaderSize) {
    why = std::string(msg_type_name(type)) + " length " + std::to_string(len) + " does not match " +
          std::to_string(b.size() - kFrameHeaderSize) + " payload bytes";
    return false;
  }
  if (crc32_of(b.subspan(kFrameHeaderSize)) != read_u32(b, 5)) {
    why = std::string(msg_type_name(type)) + " CRC mismatch";
    return false;
  }
  return true;
}

}  // namespace

void check_nats_subject(std::string_view subject, std::string_view flag) {
  const std::string f(flag);
  if (subject.empty()) throw Error(f + ": the NATS subject is empty");
  if (subject.size() > kMaxNatsSubjectBytes)
    throw Error(f + ": the NATS subject is longer than " + std::to_string(kMaxNatsSubjectBytes) +
                " bytes");
  std::size_t start = 0;
  std::string_view last;
  for (;;) {
    const std::size_t dot = subject.find('.', start);
    const std::string_view token =
        subject.substr(start, dot == std::string_view::npos ? std::string_view::npos : dot - start);
    if (token.empty())
      throw Error(f + ": '" + std::string(subject) + "' has an empty token (leading, trailing or " +
                  "double '.')");
    for (char c : token)
      if (!subject_char(c))
        throw Error(f + ": '" + std::string(subject) + "' is not a literal NATS subject: '" +
                    std::string(1, c) + "' (use letters, digits, '_', '-' and '.' between tokens)");
    last = token;
    if (dot == std::string_view::npos) break;
    start = dot + 1;
  }
  if (last == "session" || last == "preamble")
    throw Error(f + ": '" + std::string(subject) + "' ends in '" + std::string(last) +
                "', which fapstream uses for its own sub-subjects");
}

std::vector<std::string> parse_nats_urls(std::string_view text, std::string_view flag) {
  const std::string f(flag);
  std::vector<std::string> urls;
  std::size_t start = 0;
  for (;;) {
    const std::size_t comma = text.find(',', start);
    const std::string_view url = text.substr(
        start, comma == std::string_view::npos ? std::string_view::npos : comma - start);
    constexpr std::string_view kScheme = "nats://";
    if (url.substr(0, kScheme.size()) != kScheme)
      throw Error(f + ": expected nats://HOST:PORT, got '" + std::string(url) + "'");
    const std::string_view hostport = url.substr(kScheme.size());
    const std::size_t colon = hostport.rfind(':');
    if (colon == std::string_view::npos || colon == 0)
      throw Error(f + ": expected nats://HOST:PORT, got '" + std::string(url) + "'");
    const std::string_view port = hostport.substr(colon + 1);
    unsigned value = 0;
    const auto [ptr, ec] = std::from_chars(port.data(), port.data() + port.size(), value);
    if (port.empty() || ec != std::errc() || ptr != port.data() + port.size() || value == 0 ||
        value > 65535)
      throw Error(f + ": bad port '" + std::string(port) + "' in '" + std::string(url) +
                  "' (expected 1..65535)");
    urls.emplace_back(url);
    if (comma == std::string_view::npos) break;
    start = comma + 1;
  }
  return urls;
}

std::string nats_session_subject(std::string_view subject) {
  return std::string(subject) + ".session";
}
std::string nats_preamble_subject(std::string_view subject, std::uint32_t chunk) {
  return std::string(subject) + ".preamble." + std::to_string(chunk);
}
std::string nats_preamble_wildcard(std::string_view subject) {
  return std::string(subject) + ".preamble.*";
}
std::string nats_stream_name(std::string_view subject) {
  std::string name = "FAPSTREAM_";
  for (char c : subject) name += c == '.' ? '_' : c;
  return name;
}

std::vector<std::uint8_t> encode_nats_frame(const NatsFrameEnvelope& env,
                                            std::span<const std::uint8_t> framed) {
  std::vector<std::uint8_t> out;
  out.reserve(kNatsFrameEnvelopeBytes + framed.size());
  ByteWriter w(out);
  w.u8(kNatsFrameMagic);
  w.u8(env.intra ? kNatsFlagIntra : 0);
  w.u32(env.session);
  w.u32(env.seq);
  w.bytes(framed);
  return out;
}

bool decode_nats_frame(std::span<const std::uint8_t> data, NatsFrameEnvelope& env,
                       std::span<const std::uint8_t>& framed, std::string& why) {
  if (data.size() < kNatsFrameEnvelopeBytes) {
    why = "shorter than the frame envelope";
    return false;
  }
  if (data[0] != kNatsFrameMagic) {
    why = "not a fapstream frame (first byte " + std::to_string(data[0]) + ")";
    return false;
  }
  if ((data[1] & ~kNatsFlagIntra) != 0) {
    why = "unknown envelope flags " + std::to_string(data[1]);
    return false;
  }
  env.intra = (data[1] & kNatsFlagIntra) != 0;
  env.session = read_u32(data, 2);
  env.seq = read_u32(data, 6);
  framed = data.subspan(kNatsFrameEnvelopeBytes);
  MsgType type{};
  if (!check_one_frame(framed, type, why)) return false;
  if (type != MsgType::kFapFrame && type != MsgType::kEndOfStream && type != MsgType::kError) {
    why = std::string(msg_type_name(type)) + " is not sent on the frame subject";
    return false;
  }
  // FapFrame payload: u32 index, u64 send time, u8 flags (docs/protocol.md).
  const bool frame_intra = type == MsgType::kFapFrame && framed.size() > kFrameHeaderSize + 12 &&
                           (framed[kFrameHeaderSize + 12] & kFrameFlagIntra) != 0;
  if (type == MsgType::kFapFrame && framed.size() < kFrameHeaderSize + 15) {
    why = "FapFrame shorter than its fixed fields";
    return false;
  }
  if (frame_intra != env.intra) {
    why = "envelope intra flag disagrees with the FapFrame's";
    return false;
  }
  // The frame type is outside the CRC: a payload must also parse as the type it claims.
  try {
    const auto payload = framed.subspan(kFrameHeaderSize);
    if (type == MsgType::kFapFrame)
      decode_fap_frame(payload);
    else if (type == MsgType::kEndOfStream)
      decode_end_of_stream(payload);
    else
      decode_error(payload);
  } catch (const Error& e) {
    why = e.what();
    return false;
  }
  return true;
}

std::vector<std::uint8_t> encode_nats_manifest(const NatsManifest& m) {
  std::vector<std::uint8_t> out;
  ByteWriter w(out);
  w.u8(kNatsManifestMagic);
  w.u32(m.session);
  w.u32(m.chunk_bytes);
  w.u32(m.chunks);
  w.u64(m.preamble_bytes);
  w.u32(m.preamble_crc);
  w.bytes(m.session_info);
  return out;
}

std::optional<NatsManifest> decode_nats_manifest(std::span<const std::uint8_t> data,
                                                 std::string& why) {
  try {
    ByteReader r(data, "manifest");
    if (r.u8() != kNatsManifestMagic) r.fail("not a fapstream manifest");
    NatsManifest m;
    m.session = r.u32();
    m.chunk_bytes = r.u32();
    m.chunks = r.u32();
    m.preamble_bytes = r.u64();
    m.preamble_crc = r.u32();
    if (m.preamble_bytes > kMaxNatsPreambleBytes)
      r.fail("preamble of " + std::to_string(m.preamble_bytes) + " bytes exceeds the limit");
    if (m.preamble_bytes > 0 &&
        (m.chunk_bytes < kMinNatsChunkBytes || m.chunk_bytes > kMaxNatsChunkBytes))
      r.fail("chunk size " + std::to_string(m.chunk_bytes) + " outside " +
             std::to_string(kMinNatsChunkBytes) + ".." + std::to_string(kMaxNatsChunkBytes));
    const std::uint64_t want =
        m.preamble_bytes == 0 ? 0 : (m.preamble_bytes + m.chunk_bytes - 1) / m.chunk_bytes;
    if (m.chunks != want)
      r.fail(std::to_string(m.chunks) + " chunks for " + std::to_string(m.preamble_bytes) +
             " bytes (expected " + std::to_string(want) + ")");
    const auto rest = r.bytes(r.remaining());
    MsgType type{};
    if (!check_one_frame(rest, type, why)) r.fail("SessionInfo: " + why);
    if (type != MsgType::kSessionInfo) r.fail("carries no SessionInfo");
    m.session_info.assign(rest.begin(), rest.end());
    return m;
  } catch (const Error& e) {
    why = e.what();
    return std::nullopt;
  }
}

std::vector<std::uint8_t> encode_nats_chunk(std::uint32_t session, std::uint32_t index,
                                            std::span<const std::uint8_t> bytes) {
  std::vector<std::uint8_t> out;
  out.reserve(9 + bytes.size());
  ByteWriter w(out);
  w.u8(kNatsChunkMagic);
  w.u32(session);
  w.u32(index);
  w.bytes(bytes);
  return out;
}

std::optional<std::span<const std::uint8_t>> decode_nats_chunk(std::span<const std::uint8_t> data,
                                                               const NatsManifest& m,
                                                               std::uint32_t index,
                                                               std::string& why) {
  if (data.size() < 9 || data[0] != kNatsChunkMagic) {
    why = "not a fapstream preamble chunk";
    return std::nullopt;
  }
  if (read_u32(data, 1) != m.session) {
    why = "chunk of another session";
    return std::nullopt;
  }
  if (read_u32(data, 5) != index) {
    why = "chunk " + std::to_string(read_u32(data, 5)) + " where " + std::to_string(index) +
          " was expected";
    return std::nullopt;
  }
  const std::uint64_t begin = std::uint64_t{index} * m.chunk_bytes;
  const std::uint64_t want =
      index + 1 < m.chunks ? m.chunk_bytes : m.preamble_bytes - std::min(begin, m.preamble_bytes);
  if (index >= m.chunks || data.size() - 9 != want) {
    why = "chunk " + std::to_string(index) + " has " + std::to_string(data.size() - 9) +
          " bytes (expected " + std::to_string(want) + ")";
    return std::nullopt;
  }
  return data.subspan(9);
}

}  // namespace fapstream
