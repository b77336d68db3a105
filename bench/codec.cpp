// bench_codec: bits per frame of the two FAP codecs (mpeg4 anchor vs fapstream) on every Xface
// clip and the built-in synthetic performance, at fap_quant 1, 2, 4, 8, intra refresh 2 s.
// Prints a table, or JSON with --json. Also checks that each decode matches the quantiser's
// closed-loop reconstruction (exits 1 if not). --hold H: the encoder's QuantTuning::hold
// (default kDefaultHold, as `encoder --fap-hold`); rms_error_qp = RMS of reconstruction minus
// input over the coded FAP values, in units of each FAP's table step QP.
//
//   bench_codec [--json] [--data DIR] [--intra-seconds S] [--hold H] [--fap FILE]...
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <string>
#include <vector>

#include "fapstream/common/builtin_face.hpp"
#include "fapstream/common/fap_file.hpp"
#include "fapstream/encoder/tuning.hpp"
#include "fapstream/protocol/fap_codec.hpp"
#include "fapstream/protocol/messages.hpp"

using namespace fapstream;

namespace {

struct Clip {
  std::string name;
  FapSequence seq;
  bool xface = false;
};

struct Result {
  std::string clip;
  std::string codec;
  int q = 0;
  std::size_t frames = 0;
  int faps = 0;
  double fps = 0;
  double bits_per_frame = 0;              // codec payload, byte-aligned
  double raw_bits_per_frame = 0;          // before byte padding
  double wire_bytes_per_frame = 0;        // whole FapFrame message incl. 9-byte frame header
  double intra_bits = 0, inter_bits = 0;  // mean per intra / inter frame
  double kbps = 0;
  double encode_us = 0, decode_us = 0;  // per frame
  double rms_error_qp = 0;
  bool exact = true;
};

Result run(const Clip& clip, CodecId codec, int q, double intra_seconds, double hold,
           const FaceModel& model) {
  // As `encoder --fap CLIP --vertices 2000` (scripts/measure-bitrate): the hold's exemptions
  // come from the model the encoder streams, the built-in face.
  const QuantTuning tuning = hold_tuning(model, q, hold);
  CodecParams p;
  p.codec = codec;
  p.fap_quant = q;
  p.intra_period = intra_period_for(clip.seq.fps, intra_seconds);
  for (const auto& f : clip.seq.frames) p.mask |= f.mask;
  fit_codec(p, clip.seq.frames, tuning);  // as the encoder does
  Result r;
  r.clip = clip.name;
  r.codec = std::string(codec_name(codec));
  r.q = q;
  r.frames = clip.seq.frames.size();
  r.faps = static_cast<int>(p.mask.count());
  r.fps = clip.seq.fps;
  const auto ref = reconstruct_sequence(p, clip.seq.frames, tuning);
  FapFrameEncoder enc(p, tuning);
  std::vector<std::vector<std::uint8_t>> payloads;
  std::vector<bool> intra;
  std::vector<std::uint8_t> buf;
  std::size_t bytes = 0, raw_bits = 0, wire = 0, nintra = 0, bintra = 0;
  auto t0 = std::chrono::steady_clock::now();
  for (std::size_t k = 0; k < r.frames; ++k) {
    intra.push_back(enc.encode(clip.seq.frames[k], is_intra_index(k, p.intra_period), buf));
    payloads.push_back(buf);
    raw_bits += enc.last_bit_count();
  }
  auto t1 = std::chrono::steady_clock::now();
  FapFrameDecoder dec(p);
  FapFrame out;
  for (std::size_t k = 0; k < r.frames; ++k) {
    const Status st = dec.decode(payloads[k], intra[k], out);
    if (!st.ok || out.mask != ref[k].mask) r.exact = false;
    for (int fap = 3; fap <= kNumFaps && r.exact; ++fap)
      if (out.has(fap) && out.get(fap) != ref[k].get(fap)) r.exact = false;
  }
  auto t2 = std::chrono::steady_clock::now();
  double se = 0;
  std::size_t ne = 0;
  for (std::size_t k = 0; k < r.frames; ++k)
    for (int fap = 3; fap <= kNumFaps; ++fap)
      if (clip.seq.frames[k].has(fap)) {
        const double e = (ref[k].get(fap) - clip.seq.frames[k].get(fap)) / fap_step(fap, 1);
        se += e * e;
        ++ne;
      }
  r.rms_error_qp = ne ? std::sqrt(se / static_cast<double>(ne)) : 0;
  for (std::size_t k = 0; k < r.frames; ++k) {
    bytes += payloads[k].size();
    FapFrameMessage m;
    m.payload = payloads[k];
    m.intra = intra[k];
    wire += kFrameHeaderSize + encode_fap_frame(m).size();
    if (intra[k]) {
      ++nintra;
      bintra += payloads[k].size() * 8;
    }
  }
  const double n = static_cast<double>(r.frames);
  r.bits_per_frame = bytes * 8.0 / n;
  r.raw_bits_per_frame = raw_bits / n;
  r.wire_bytes_per_frame = wire / n;
  r.intra_bits = nintra ? double(bintra) / nintra : 0;
  r.inter_bits = r.frames > nintra ? double(bytes * 8 - bintra) / double(r.frames - nintra) : 0;
  r.kbps = r.bits_per_frame * r.fps / 1000.0;
  r.encode_us = std::chrono::duration<double, std::micro>(t1 - t0).count() / n;
  r.decode_us = std::chrono::duration<double, std::micro>(t2 - t1).count() / n;
  return r;
}

}  // namespace

int main(int argc, char** argv) {
  bool json = false;
  std::string data = FAPSTREAM_DATA_DIR;  // the repository's data/ (CMake cache variable)
  double intra_seconds = 2.0;
  double hold = kDefaultHold;  // --hold: QuantTuning::hold, steps
  const FaceModel builtin = make_builtin_face(2000).model;
  std::vector<std::string> extra;  // --fap FILE: more clips (e.g. an extraction's anim.fap)
  for (int i = 1; i < argc; ++i) {
    if (!std::strcmp(argv[i], "--json")) {
      json = true;
    } else if (!std::strcmp(argv[i], "--data") && i + 1 < argc) {
      data = argv[++i];
    } else if (!std::strcmp(argv[i], "--intra-seconds") && i + 1 < argc) {
      intra_seconds = std::atof(argv[++i]);
    } else if (!std::strcmp(argv[i], "--hold") && i + 1 < argc) {
      hold = std::atof(argv[++i]);
      if (!(hold >= 0 && hold <= kMaxHold)) {
        std::fprintf(stderr, "bench_codec: --hold %s is outside 0..%g\n", argv[i], kMaxHold);
        return 2;
      }
    } else if (!std::strcmp(argv[i], "--fap") && i + 1 < argc) {
      extra.emplace_back(argv[++i]);
    } else {
      std::fprintf(stderr,
                   "usage: bench_codec [--json] [--data DIR] [--intra-seconds S] [--hold H] "
                   "[--fap FILE]...\n");
      return 2;
    }
  }
  std::vector<Clip> clips;
  const std::string faps = data + "/xface/Faps";
  if (std::filesystem::is_directory(faps)) {
    std::vector<std::string> paths;
    for (const auto& e : std::filesystem::directory_iterator(faps))
      if (e.path().extension() == ".fap") paths.push_back(e.path().string());
    std::sort(paths.begin(), paths.end());
    for (const auto& p : paths)
      clips.push_back({std::filesystem::path(p).stem().string(), read_fap_file(p), true});
  } else {
    std::fprintf(stderr, "note: no Xface clips under %s\n", faps.c_str());
  }
  {
    const BuiltinFace face = make_builtin_face(2000);
    clips.push_back({"builtin-synthetic", make_builtin_performance(face, 10.0, 25.0), false});
  }
  for (const std::string& p : extra) clips.push_back({p, read_fap_file(p), false});

  std::vector<Result> results;
  bool all_exact = true;
  for (const Clip& c : clips)
    for (int q : {1, 2, 4, 8})
      for (CodecId id : {CodecId::kMpeg4, CodecId::kFapstream}) {
        results.push_back(run(c, id, q, intra_seconds, hold, builtin));
        all_exact = all_exact && results.back().exact;
      }

  // Means over the Xface clips per (codec, q), and the fapstream/mpeg4 ratio.
  struct Mean {
    int q;
    double m4 = 0, fs = 0;
    int n = 0;
  };
  std::vector<Mean> means;
  for (int q : {1, 2, 4, 8}) {
    Mean m{q};
    for (std::size_t i = 0; i + 1 < results.size(); i += 2) {
      const bool xf = clips[i / 8].xface;
      if (!xf || results[i].q != q) continue;
      m.m4 += results[i].bits_per_frame;
      m.fs += results[i + 1].bits_per_frame;
      ++m.n;
    }
    if (m.n) {
      m.m4 /= m.n;
      m.fs /= m.n;
    }
    means.push_back(m);
  }

  if (json) {
    std::printf("{\n  \"intra_seconds\": %g,\n  \"hold\": %g,\n  \"results\": [\n", intra_seconds,
                hold);
    for (std::size_t i = 0; i < results.size(); ++i) {
      const Result& r = results[i];
      const double ratio = (i % 2 == 1) ? r.bits_per_frame / results[i - 1].bits_per_frame : 1.0;
      std::printf(
          "    {\"clip\": \"%s\", \"codec\": \"%s\", \"fap_quant\": %d, \"frames\": %zu, "
          "\"faps\": %d, \"fps\": %g, \"bits_per_frame\": %.2f, \"raw_bits_per_frame\": %.2f, "
          "\"intra_frame_bits\": %.1f, \"inter_frame_bits\": %.2f, \"kbit_per_s\": %.3f, "
          "\"wire_bytes_per_frame\": %.2f, \"ratio_vs_mpeg4\": %.3f, \"encode_us\": %.2f, "
          "\"decode_us\": %.2f, \"rms_error_qp\": %.3f, \"exact\": %s}%s\n",
          r.clip.c_str(), r.codec.c_str(), r.q, r.frames, r.faps, r.fps, r.bits_per_frame,
          r.raw_bits_per_frame, r.intra_bits, r.inter_bits, r.kbps, r.wire_bytes_per_frame, ratio,
          r.encode_us, r.decode_us, r.rms_error_qp, r.exact ? "true" : "false",
          i + 1 < results.size() ? "," : "");
    }
    std::printf("  ],\n  \"xface_means\": [\n");
    for (std::size_t i = 0; i < means.size(); ++i)
      std::printf(
          "    {\"fap_quant\": %d, \"mpeg4_bits_per_frame\": %.2f, "
          "\"fapstream_bits_per_frame\": %.2f, \"ratio\": %.3f}%s\n",
          means[i].q, means[i].m4, means[i].fs, means[i].m4 ? means[i].fs / means[i].m4 : 0,
          i + 1 < means.size() ? "," : "");
    std::printf("  ],\n  \"all_exact\": %s\n}\n", all_exact ? "true" : "false");
  } else {
    std::printf(
        "FAP codecs, intra refresh %.1f s, hold %g steps; bits/frame = codec payload "
        "(byte-aligned); err = RMS reconstruction error in table steps (QP)\n\n",
        intra_seconds, hold);
    std::printf("%-18s %2s %6s %4s | %8s %8s %8s %8s | %8s %8s %8s %8s | %6s %6s %6s\n", "clip",
                "Q", "frames", "faps", "m4 b/f", "m4 kb/s", "m4 intra", "m4 inter", "fs b/f",
                "fs kb/s", "fs intra", "fs inter", "fs/m4", "m4 err", "fs err");
    for (std::size_t i = 0; i + 1 < results.size(); i += 2) {
      const Result& a = results[i];
      const Result& b = results[i + 1];
      std::printf(
          "%-18s %2d %6zu %4d | %8.1f %8.2f %8.1f %8.1f | %8.1f %8.2f %8.1f %8.1f | %6.3f %6.3f "
          "%6.3f%s\n",
          a.clip.c_str(), a.q, a.frames, a.faps, a.bits_per_frame, a.kbps, a.intra_bits,
          a.inter_bits, b.bits_per_frame, b.kbps, b.intra_bits, b.inter_bits,
          b.bits_per_frame / a.bits_per_frame, a.rms_error_qp, b.rms_error_qp,
          a.exact && b.exact ? "" : "  NOT EXACT");
    }
    std::printf("\nXface means (%d clips):\n", means.empty() ? 0 : means[0].n);
    std::printf("%2s %12s %12s %8s\n", "Q", "mpeg4 b/f", "fapstream b/f", "ratio");
    for (const Mean& m : means)
      std::printf("%2d %12.1f %12.1f %8.3f\n", m.q, m.m4, m.fs, m.m4 ? m.fs / m.m4 : 0);
    std::printf("\ngoals: fapstream <= 0.5 x mpeg4 at the same Q; <= 100 bits/frame at Q=1\n");
    if (!means.empty() && means[0].n)
      std::printf("       Q=1: ratio %.3f (%s), %.1f bits/frame (%s)\n", means[0].fs / means[0].m4,
                  means[0].fs / means[0].m4 <= 0.5 ? "met" : "NOT met", means[0].fs,
                  means[0].fs <= 100 ? "met" : "NOT met");
    std::printf(
        "timing (mean over all runs): encode %.2f us/frame, decode %.2f us/frame\n",
        [&] {
          double s = 0;
          for (auto& r : results) s += r.encode_us;
          return s / results.size();
        }(),
        [&] {
          double s = 0;
          for (auto& r : results) s += r.decode_us;
          return s / results.size();
        }());
    std::printf("all decodes exact: %s\n", all_exact ? "yes" : "NO");
  }
  return all_exact ? 0 : 1;
}
