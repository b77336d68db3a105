#include "fapstream/protocol/messages.hpp"

#include <algorithm>
#include <bit>
#include <cmath>
#include <cstring>
#include <string>

#include "fapstream/common/error.hpp"
#include "fapstream/protocol/byte_io.hpp"
#include "range_coder.hpp"

namespace fapstream {
namespace {

[[noreturn]] void fail(std::string_view source, std::size_t offset, const std::string& why) {
  fail_at_offset(source, offset, why);
}

bool finite3(const glm::vec3& v) {
  return std::isfinite(v.x) && std::isfinite(v.y) && std::isfinite(v.z);
}

}  // namespace

// ---------------- Hello ----------------

Bytes encode_hello(const Hello& m) {
  Bytes out;
  ByteWriter w(out);
  w.bytes(kProtocolMagic);
  w.u16(m.version);
  w.u8(static_cast<std::uint8_t>(m.mode));
  w.str16(m.token, kMaxTokenBytes);
  return out;
}

Hello decode_hello(std::span<const std::uint8_t> payload, std::string_view source) {
  ByteReader r(payload, source);
  auto magic = r.bytes(4);
  if (std::memcmp(magic.data(), kProtocolMagic.data(), 4) != 0) {
    fail(source, 0, "bad magic (not a fapstream Hello)");
  }
  Hello h;
  h.version = r.u16();
  if (h.version != kProtocolVersion) return h;  // rest of a foreign version is not ours to parse
  const std::size_t at = r.offset();
  const std::uint8_t mode = r.u8();
  if (mode > 1) fail(source, at, "unknown mode " + std::to_string(mode));
  h.mode = static_cast<ClientMode>(mode);
  h.token = r.str16(kMaxTokenBytes, "token");
  r.expect_end();
  return h;
}

// ---------------- SessionInfo ----------------
// f64 fps, u32 frame_count, u8 codec, u8 fap_quant, u16 intra_period, 9 bytes mask (FAP n at
// bit (n-1)%8 of byte (n-1)/8), 5 x f64 FAPU, u8 flags (bit0 head translation), u32 vertices,
// u8 N range overrides, N x (u8 FAP, u8 intra range / 60, u8 inter range / 60), FAPs ascending;
// u8 P predictors, P x (u8 FAP, u8 ref0, i16 gain0, u8 ref1, i16 gain1), FAPs ascending;
// u8 T transformed FAPs (0: none), T x (u8 FAP ascending, u16 intra range, u16 inter range:
// the coefficient's, in levels; these FAPs are not in the override list), u8 flags (bit 0:
// trained context priors, protocol 9), then through one range coder to the end of the
// payload: the T x T basis column by column (T > 0) and the 510 priors (flag set).

bool SessionInfo::operator==(const SessionInfo& o) const {
  return fps == o.fps && frame_count == o.frame_count && codec == o.codec &&
         fapu.ES0 == o.fapu.ES0 && fapu.IRISD0 == o.fapu.IRISD0 && fapu.ENS0 == o.fapu.ENS0 &&
         fapu.MNS0 == o.fapu.MNS0 && fapu.MW0 == o.fapu.MW0 &&
         has_head_translation == o.has_head_translation && vertex_count == o.vertex_count &&
         codec.intra_max == o.codec.intra_max && codec.inter_max == o.codec.inter_max;
}

Bytes encode_session_info(const SessionInfo& m) {
  check_codec_params(m.codec);
  Bytes out;
  ByteWriter w(out);
  w.f64(m.fps);
  w.u32(m.frame_count);
  w.u8(static_cast<std::uint8_t>(m.codec.codec));
  w.u8(static_cast<std::uint8_t>(m.codec.fap_quant));
  w.u16(static_cast<std::uint16_t>(m.codec.intra_period));
  for (int b = 0; b < 9; ++b) {
    std::uint8_t byte = 0;
    for (int i = 0; i < 8; ++i) {
      const int n = b * 8 + i;
      if (n < kNumFaps && m.codec.mask.test(static_cast<std::size_t>(n))) byte |= 1u << i;
    }
    w.u8(byte);
  }
  w.f64(m.fapu.ES0);
  w.f64(m.fapu.IRISD0);
  w.f64(m.fapu.ENS0);
  w.f64(m.fapu.MNS0);
  w.f64(m.fapu.MW0);
  w.u8(m.has_head_translation ? 1 : 0);
  w.u32(m.vertex_count);
  std::uint8_t n = 0;
  for (int fap = 3; fap <= kNumFaps; ++fap) {
    const auto i = static_cast<std::size_t>(fap - 1);
    if ((m.codec.intra_max[i] || m.codec.inter_max[i]) && !is_transformed(m.codec, fap)) ++n;
  }
  w.u8(n);
  for (int fap = 3; fap <= kNumFaps; ++fap) {
    const auto i = static_cast<std::size_t>(fap - 1);
    if ((!m.codec.intra_max[i] && !m.codec.inter_max[i]) || is_transformed(m.codec, fap)) continue;
    w.u8(static_cast<std::uint8_t>(fap));
    w.u8(static_cast<std::uint8_t>(m.codec.intra_max[i] / kRangeDelta));
    w.u8(static_cast<std::uint8_t>(m.codec.inter_max[i] / kRangeDelta));
  }
  std::uint8_t np = 0;
  for (const FapPredictor& pr : m.codec.predict) np += pr.ref[0] != 0 ? 1 : 0;
  w.u8(np);
  for (int fap = 3; fap <= kNumFaps; ++fap) {
    const FapPredictor& pr = m.codec.predict[static_cast<std::size_t>(fap - 1)];
    if (pr.ref[0] == 0) continue;
    w.u8(static_cast<std::uint8_t>(fap));
    for (int k = 0; k < 2; ++k) {
      w.u8(pr.ref[static_cast<std::size_t>(k)]);
      w.u16(static_cast<std::uint16_t>(pr.gain[static_cast<std::size_t>(k)]));
    }
  }
  const FapTransform& t = m.codec.transform;
  w.u8(static_cast<std::uint8_t>(t.faps.size()));
  for (const std::uint8_t fap : t.faps) {
    w.u8(fap);
    w.u16(m.codec.intra_max[static_cast<std::size_t>(fap - 1)]);
    w.u16(m.codec.inter_max[static_cast<std::size_t>(fap - 1)]);
  }
  const std::vector<std::uint8_t>& pri = m.codec.priors;
  w.u8(pri.empty() ? 0 : 1);
  if (!t.faps.empty() || !pri.empty()) {
    Bytes coded;
    rc::Encoder e(coded);
    // The basis, column by column (coefficient k): the column's common power of two, then its
    // entries over it, through the preamble's adaptive range coder. The encoder rounds each
    // column as coarsely as its coefficient's moment allows (fit_transform), so the shifts
    // carry what protocol 7's varints spelt out (Face Cap q1-q16: 4.3-5.4 KB -> 2.5-3.2 KB).
    const std::size_t n = t.faps.size();
    rc::UInt shift_ctx;
    rc::SInt entry_ctx;
    for (std::size_t k = 0; k < n; ++k) {
      int shift = kMaxBasisShift;
      for (std::size_t j = 0; j < n; ++j) {
        const std::int32_t b = t.basis[j * n + k];
        if (b != 0) shift = std::min(shift, std::countr_zero(static_cast<std::uint32_t>(b)));
      }
      shift_ctx.put(e, static_cast<std::uint32_t>(shift));
      for (std::size_t j = 0; j < n; ++j) entry_ctx.put(e, t.basis[j * n + k] / (1 << shift));
    }
    // The priors: per context a "trained" flag (one context per family: most contexts are
    // never used and cost ~0.05 bit), then the index's distance from the default's.
    if (!pri.empty()) {
      rc::Bit used[kPriorFamilies];
      rc::SInt delta_ctx;
      for (std::size_t i = 0; i < kTrainedContexts; ++i) {
        e.bit(used[prior_family(i)], pri[i] != 0);
        if (pri[i]) delta_ctx.put(e, int{pri[i]} - default_prior_index(i));
      }
    }
    e.finish();
    w.bytes(coded);
  }
  return out;
}

SessionInfo decode_session_info(std::span<const std::uint8_t> payload, std::string_view source) {
  ByteReader r(payload, source);
  SessionInfo m;
  m.fps = r.f64();
  if (!std::isfinite(m.fps) || m.fps <= 0 || m.fps > 1000) {
    fail(source, 0, "fps " + std::to_string(m.fps) + " outside (0, 1000]");
  }
  m.frame_count = r.u32();
  std::size_t at = r.offset();
  const std::uint8_t codec = r.u8();
  if (codec != static_cast<std::uint8_t>(CodecId::kMpeg4) &&
      codec != static_cast<std::uint8_t>(CodecId::kFapstream)) {
    fail(source, at, "unknown codec id " + std::to_string(codec));
  }
  m.codec.codec = static_cast<CodecId>(codec);
  at = r.offset();
  m.codec.fap_quant = r.u8();
  if (m.codec.fap_quant < 1 || m.codec.fap_quant > kMaxFapQuant) {
    fail(source, at, "fap_quant " + std::to_string(m.codec.fap_quant) + " outside 1..31");
  }
  at = r.offset();
  m.codec.intra_period = r.u16();
  if (m.codec.intra_period < 1) fail(source, at, "intra period 0");
  at = r.offset();
  for (int b = 0; b < 9; ++b) {
    const std::uint8_t byte = r.u8();
    for (int i = 0; i < 8; ++i) {
      const int n = b * 8 + i;
      if (!(byte & (1u << i))) continue;
      if (n >= kNumFaps) fail(source, at + b, "FAP mask bit beyond FAP 68 set");
      m.codec.mask.set(static_cast<std::size_t>(n));
    }
  }
  if (m.codec.mask.none()) fail(source, at, "empty FAP mask");
  at = r.offset();
  double* f[] = {&m.fapu.ES0, &m.fapu.IRISD0, &m.fapu.ENS0, &m.fapu.MNS0, &m.fapu.MW0};
  for (double* v : f) {
    *v = r.f64();
    if (!std::isfinite(*v) || *v < 0) fail(source, at, "FAPU value not finite and >= 0");
  }
  at = r.offset();
  const std::uint8_t flags = r.u8();
  if (flags > 1) fail(source, at, "unknown SessionInfo flags " + std::to_string(flags));
  m.has_head_translation = flags & 1;
  at = r.offset();
  m.vertex_count = r.u32();
  if (m.vertex_count > kMaxVertices) {
    fail(source, at, "vertex count " + std::to_string(m.vertex_count) + " exceeds the limit");
  }
  // Both per-FAP lists: a count, then entries whose first byte is a FAP, ascending, once each.
  int last = 2;
  auto count = [&](const char* what) {
    at = r.offset();
    const std::uint8_t n = r.u8();
    if (n > kNumFaps - 2) fail(source, at, std::to_string(n) + " " + what + " (at most 66)");
    last = 2;
    return n;
  };
  auto next_fap = [&](const char* what) {
    at = r.offset();
    const int fap = r.u8();
    if (fap <= last || fap > kNumFaps)
      fail(source, at,
           std::string(what) + " for FAP " + std::to_string(fap) +
               " (FAPs 3..68, ascending, once each)");
    last = fap;
    return fap;
  };
  const std::uint8_t n = count("range overrides");
  for (std::uint8_t k = 0; k < n; ++k) {
    const int fap = next_fap("range override");
    if (!m.codec.mask.test(static_cast<std::size_t>(fap - 1)))
      fail(source, at, "range override for FAP " + std::to_string(fap) + ", not in the mask");
    for (auto* range : {&m.codec.intra_max, &m.codec.inter_max}) {
      const std::uint8_t units = r.u8();
      if (units > kMaxRange / kRangeDelta)
        fail(source, r.offset() - 1,
             "range " + std::to_string(units) + " x 60 for FAP " + std::to_string(fap) +
                 " exceeds " + std::to_string(kMaxRange));
      (*range)[static_cast<std::size_t>(fap - 1)] = static_cast<std::uint16_t>(units * kRangeDelta);
    }
  }
  const std::uint8_t np = count("predictors");
  for (std::uint8_t k = 0; k < np; ++k) {
    const int fap = next_fap("predictor");
    FapPredictor& pr = m.codec.predict[static_cast<std::size_t>(fap - 1)];
    for (std::size_t j = 0; j < 2; ++j) {
      pr.ref[j] = r.u8();
      pr.gain[j] = static_cast<std::int16_t>(r.u16());
    }
    // The encoder's rules (an earlier FAP in the mask, gains within +-4), named at this entry.
    try {
      check_predictor(m.codec, fap);
    } catch (const Error& e) {
      fail(source, at, e.what());
    }
  }
  const std::uint8_t nt = count("transformed FAPs");
  FapTransform& t = m.codec.transform;
  for (std::uint8_t k = 0; k < nt; ++k) {
    const int fap = next_fap("transform");
    if (!m.codec.mask.test(static_cast<std::size_t>(fap - 1)))
      fail(source, at, "transformed FAP " + std::to_string(fap) + ", not in the mask");
    t.faps.push_back(static_cast<std::uint8_t>(fap));
    for (auto* range : {&m.codec.intra_max, &m.codec.inter_max}) {
      at = r.offset();
      const std::uint16_t levels = r.u16();
      if (levels == 0 || levels > kMaxCoefRange)
        fail(source, at,
             "coefficient range " + std::to_string(levels) + " of transformed FAP " +
                 std::to_string(fap) + " outside 1.." + std::to_string(kMaxCoefRange));
      (*range)[static_cast<std::size_t>(fap - 1)] = levels;
    }
  }
  at = r.offset();
  const std::uint8_t tables = r.u8();
  if (tables > 1) fail(source, at, "unknown SessionInfo table flags " + std::to_string(tables));
  if (nt > 0 || tables) {
    // At most 66 x 66 entries and 510 priors, each a bounded number of decisions: the work is
    // bounded by nt, the allocation by nt^2, whatever the bytes say.
    const std::size_t n = nt;
    const std::size_t base = r.offset();
    const std::span<const std::uint8_t> coded = r.bytes(r.remaining());
    rc::Decoder d(coded);
    rc::UInt shift_ctx;
    rc::SInt entry_ctx;
    t.basis.assign(n * n, 0);
    for (std::size_t k = 0; k < n; ++k) {
      std::uint32_t shift = 0;
      if (!shift_ctx.get(d, shift, 5) || shift > kMaxBasisShift)
        fail(source, base + std::min(d.position(), d.size()),
             "transform basis column " + std::to_string(k) + ": shift beyond " +
                 std::to_string(kMaxBasisShift));
      for (std::size_t j = 0; j < n; ++j) {
        std::int32_t q = 0;
        const std::int64_t v = entry_ctx.get(d, q) ? std::int64_t{q} * (std::int64_t{1} << shift)
                                                   : std::int64_t{1} << 40;
        if (v < -kMaxTransformEntry || v > kMaxTransformEntry)
          fail(source, base + std::min(d.position(), d.size()),
               "transform entry (" + std::to_string(j) + ", " + std::to_string(k) + ") beyond +-" +
                   std::to_string(kMaxTransformEntry));
        t.basis[j * n + k] = static_cast<std::int32_t>(v);
      }
      if (d.overrun())
        fail(source, base + coded.size(),
             "transform basis ends inside column " + std::to_string(k) + " (truncated?)");
    }
    if (tables & 1) {
      rc::Bit used[kPriorFamilies];
      rc::SInt delta_ctx;
      m.codec.priors.assign(kTrainedContexts, 0);
      for (std::size_t i = 0; i < kTrainedContexts; ++i) {
        if (!d.bit(used[prior_family(i)])) continue;
        std::int32_t q = 0;
        const bool ok = delta_ctx.get(d, q);
        const std::int64_t s = std::int64_t{default_prior_index(i)} + q;
        if (!ok || s < 1 || s > kMaxPriorIndex)
          fail(source, base + std::min(d.position(), d.size()),
               "context prior " + std::to_string(i) + ": index outside 1.." +
                   std::to_string(kMaxPriorIndex));
        m.codec.priors[i] = static_cast<std::uint8_t>(s);
      }
      if (d.overrun()) fail(source, base + coded.size(), "context priors end early (truncated?)");
    }
    if (d.position() != d.size())
      fail(source, base + std::min(d.position(), d.size()),
           d.position() > d.size() ? std::string("session tables truncated")
                                   : std::to_string(d.size() - d.position()) +
                                         " trailing bytes after the session tables");
  }
  at = r.offset();
  try {
    check_codec_params(m.codec);  // the transform's rules (ranges set, no predictors on it)
  } catch (const Error& e) {
    fail(source, at, e.what());
  }
  r.expect_end();
  return m;
}

// ---------------- Error ----------------

Bytes encode_error(const ErrorMessage& m) {
  Bytes out;
  ByteWriter w(out);
  w.u16(static_cast<std::uint16_t>(m.code));
  // Long texts are cut (at a byte boundary) rather than making the error itself fail.
  std::string_view text = m.text;
  if (text.size() > kMaxErrorTextBytes) text = text.substr(0, kMaxErrorTextBytes);
  w.str16(text, kMaxErrorTextBytes);
  return out;
}

ErrorMessage decode_error(std::span<const std::uint8_t> payload, std::string_view source) {
  ByteReader r(payload, source);
  ErrorMessage m;
  m.code = static_cast<ErrorCode>(r.u16());
  m.text = r.str16(kMaxErrorTextBytes, "error text");
  r.expect_end();
  return m;
}

// ---------------- Fdps ----------------

Bytes encode_fdps(const FdpMap& map) {
  if (map.points.size() > static_cast<std::size_t>(kNumFdps)) {
    throw Error("Fdps: more than 84 points");
  }
  Bytes out;
  ByteWriter w(out);
  w.u16(static_cast<std::uint16_t>(map.points.size()));
  for (const auto& [id, v] : map.points) {
    w.u8(id.group);
    w.u8(id.index);
    w.u32(v);
  }
  return out;
}

FdpMap decode_fdps(std::span<const std::uint8_t> payload, std::uint32_t vertex_count,
                   std::string_view source) {
  ByteReader r(payload, source);
  const std::uint16_t n = r.u16();
  if (n > kNumFdps) fail(source, 0, "FDP count " + std::to_string(n) + " exceeds 84");
  r.need(n, 6, "FDP");
  FdpMap map;
  map.points.reserve(n);
  std::array<bool, kNumFdps> seen{};
  for (std::uint16_t i = 0; i < n; ++i) {
    const std::size_t at = r.offset();
    FdpId id;
    id.group = r.u8();
    id.index = r.u8();
    const std::uint32_t v = r.u32();
    const int slot = fdp_slot(id);
    if (slot < 0) {
      fail(source, at, "unknown FDP " + std::to_string(id.group) + "." + std::to_string(id.index));
    }
    if (seen[static_cast<std::size_t>(slot)]) fail(source, at, "duplicate FDP " + id.str());
    seen[static_cast<std::size_t>(slot)] = true;
    if (vertex_count > 0 && v >= vertex_count) {
      fail(source, at + 2,
           "FDP " + id.str() + " vertex " + std::to_string(v) + " >= vertex count " +
               std::to_string(vertex_count));
    }
    map.points.emplace_back(id, v);
  }
  r.expect_end();
  return map;
}

// ---------------- FapFrame ----------------

Bytes encode_fap_frame(const FapFrameMessage& m) {
  if (m.payload.size() > kMaxFapCodecPayload) {
    throw Error("FapFrame: codec payload of " + std::to_string(m.payload.size()) +
                " bytes exceeds the limit of " + std::to_string(kMaxFapCodecPayload));
  }
  Bytes out;
  out.reserve(19 + m.payload.size() + 12);
  ByteWriter w(out);
  w.u32(m.index);
  w.u64(m.send_time_us);
  std::uint8_t flags = m.intra ? kFrameFlagIntra : 0;
  if (m.head_translation) flags |= kFrameFlagHeadTranslation;
  w.u8(flags);
  w.u16(static_cast<std::uint16_t>(m.payload.size()));
  w.bytes(m.payload);
  if (m.head_translation) {
    w.f32(m.head_translation->x);
    w.f32(m.head_translation->y);
    w.f32(m.head_translation->z);
  }
  return out;
}

FapFrameMessage decode_fap_frame(std::span<const std::uint8_t> payload, std::string_view source) {
  ByteReader r(payload, source);
  FapFrameMessage m;
  m.index = r.u32();
  m.send_time_us = r.u64();
  const std::size_t at = r.offset();
  const std::uint8_t flags = r.u8();
  if (flags & ~kFrameFlagsKnown) fail(source, at, "unknown frame flags " + std::to_string(flags));
  m.intra = flags & kFrameFlagIntra;
  const std::size_t len_at = r.offset();
  const std::uint16_t len = r.u16();
  if (len > kMaxFapCodecPayload) {
    fail(source, len_at, "codec payload length " + std::to_string(len) + " exceeds the limit");
  }
  auto p = r.bytes(len);
  m.payload.assign(p.begin(), p.end());
  if (flags & kFrameFlagHeadTranslation) {
    glm::vec3 t;
    t.x = r.f32();
    t.y = r.f32();
    t.z = r.f32();
    if (!finite3(t)) fail(source, r.offset() - 12, "head translation is not finite");
    m.head_translation = t;
  }
  r.expect_end();
  return m;
}

// ---------------- EndOfStream ----------------

Bytes encode_end_of_stream(const EndOfStream& m) {
  Bytes out;
  ByteWriter w(out);
  w.u32(m.frames_sent);
  return out;
}

EndOfStream decode_end_of_stream(std::span<const std::uint8_t> payload, std::string_view source) {
  ByteReader r(payload, source);
  EndOfStream m;
  m.frames_sent = r.u32();
  r.expect_end();
  return m;
}

}  // namespace fapstream
