#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <map>

#include "fapstream/common/error.hpp"
#include "fapstream/common/fap_file.hpp"
#include "fapstream/protocol/fap_codec.hpp"
#include "fapstream/protocol/messages.hpp"
#include "test_util.hpp"

namespace fapstream {
namespace {

using testing_util::Lcg;

CodecParams params_for(CodecId codec, int q, const std::bitset<kNumFaps>& mask, int period = 50) {
  CodecParams p;
  p.codec = codec;
  p.fap_quant = q;
  p.intra_period = period;
  p.mask = mask;
  return p;
}

std::bitset<kNumFaps> mask_of(const FapSequence& s) {
  std::bitset<kNumFaps> m;
  for (const auto& f : s.frames) m |= f.mask;
  return m;
}

void expect_same(const FapFrame& a, const FapFrame& b, const std::string& where) {
  ASSERT_EQ(a.mask, b.mask) << where;
  for (int fap = 3; fap <= kNumFaps; ++fap) {
    if (!a.has(fap)) continue;
    ASSERT_EQ(a.get(fap), b.get(fap)) << where << " FAP " << fap;  // bit-exact
  }
  if (a.has(1)) {
    ASSERT_TRUE(a.viseme == b.viseme) << where;
  }
  if (a.has(2)) {
    ASSERT_TRUE(a.expression == b.expression) << where;
  }
}

// Encodes and decodes `seq`, comparing every frame with the closed-loop reference; returns the
// total payload bytes.
std::size_t round_trip(const FapSequence& seq, const CodecParams& p, const std::string& name,
                       const QuantTuning& tuning = {}) {
  const auto ref = reconstruct_sequence(p, seq.frames, tuning);
  FapFrameEncoder enc(p, tuning);
  FapFrameDecoder dec(p);
  std::vector<std::uint8_t> buf;
  std::size_t bytes = 0;
  for (std::size_t k = 0; k < seq.frames.size(); ++k) {
    const bool intra = enc.encode(seq.frames[k], is_intra_index(k, p.intra_period), buf);
    EXPECT_EQ(intra, is_intra_index(k, p.intra_period));
    bytes += buf.size();
    expect_same(ref[k], enc.reconstructed(), name + " enc frame " + std::to_string(k));
    FapFrame out;
    const Status st = dec.decode(buf, intra, out);
    EXPECT_TRUE(st.ok) << name << " frame " << k << ": " << st.reason;
    expect_same(ref[k], out, name + " dec frame " + std::to_string(k));
    if (::testing::Test::HasFatalFailure()) return bytes;
  }
  return bytes;
}

// A real capture (Face Cap: depress_chin -1683, jumps of 1100 units in a frame) goes far
// beyond the table's ranges (FAP 18: intra 420, inter 180). fit_ranges widens exactly the
// ranges that need it, and then nothing is clamped: every value is within half a step.
TEST(Ranges, FitRangesCodesOutOfRangeValuesWithoutClamping) {
  FapSequence seq;
  seq.fps = 30;
  const float chin[] = {0, -400, -1683, -600, 500, 410, -1683, 0, 30, -1100};
  for (int k = 0; k < 40; ++k) {
    FapFrame f;
    f.set(18, chin[k % 10]);
    f.set(3, 50.f * static_cast<float>(k % 7));  // within the defaults
    f.set(48, 170.f * 35 * ((k % 3) - 1));       // head pitch at +-35 levels: default range
    seq.frames.push_back(f);
  }
  for (CodecId codec : {CodecId::kMpeg4, CodecId::kFapstream})
    for (int q : {1, 3}) {
      CodecParams p = params_for(codec, q, mask_of(seq), 10);
      // Without fitted ranges deltas are clamped to 180 / q levels: frame 2 lags by > 1000.
      const auto clamped = reconstruct_sequence(p, seq.frames);
      EXPECT_GT(std::abs(clamped[2].get(18) - seq.frames[2].get(18)), 1000.f);
      fit_ranges(p, seq.frames);
      EXPECT_EQ(p.intra_max[2], 0);   // FAP 3 fits the defaults
      EXPECT_EQ(p.inter_max[47], 0);  // FAP 48 too
      // Intra frames (0, 10, ...) hold 0; the largest delta is 410 -> -1683 (2093, at q = 3
      // 698 levels = 2094 units), rounded up to 2100.
      EXPECT_EQ(p.intra_max[17], 0);
      EXPECT_EQ(p.inter_max[17], 2100);
      const auto ref = reconstruct_sequence(p, seq.frames);
      for (std::size_t k = 0; k < seq.frames.size(); ++k)
        EXPECT_LE(std::abs(ref[k].get(18) - seq.frames[k].get(18)), q * 0.5f) << "frame " << k;
      round_trip(seq, p, std::string(codec_name(codec)) + " q" + std::to_string(q));
    }
  // Past kMaxRange values are clamped again (the cap), and the codec stays exact.
  FapSequence big = seq;
  for (auto& f : big.frames) f.set(18, f.get(18) * 3.f);
  CodecParams p = params_for(CodecId::kFapstream, 1, mask_of(big), 10);
  fit_ranges(p, big.frames);
  EXPECT_EQ(p.inter_max[17], kMaxRange);
  EXPECT_EQ(p.intra_max[17], 0);  // the intra frames still hold 0
  round_trip(big, p, "capped");
}

TEST(Quantiser, RoundsWithoutDeadZone) {
  EXPECT_EQ(quantise(0.0, 4), 0);
  EXPECT_EQ(quantise(1.99, 4), 0);
  EXPECT_EQ(quantise(2.0, 4), 1);  // |x| = step/2 rounds away from zero
  EXPECT_EQ(quantise(-2.0, 4), -1);
  EXPECT_EQ(quantise(5.9, 4), 1);
  EXPECT_EQ(quantise(6.0, 4), 2);
  EXPECT_EQ(quantise(-10.0, 4), -3);
  EXPECT_EQ(quantise(std::nan(""), 4), 0);
  EXPECT_EQ(fap_step(3, 1), 4);     // open_jaw QP 4
  EXPECT_EQ(fap_step(48, 2), 340);  // head pitch QP 170
  EXPECT_EQ(intra_range(3, 1), 1080);
  EXPECT_EQ(inter_range(3, 4), 90);    // 360 / 4
  EXPECT_EQ(intra_range(61, 1), 540);  // 540 already a multiple of 60
  EXPECT_EQ(intra_range(63, 1), 720);  // 680 rounded up to 720
  EXPECT_EQ(inter_range(47, 8), 52);   // 420 / 8 (integer)
}

TEST(Quantiser, ClosedLoopReferenceValues) {
  CodecParams p = params_for(CodecId::kFapstream, 2, {}, 3);
  p.mask.set(2);  // FAP 3, step 8
  ReconState st;
  FapFrame f;
  std::array<std::int32_t, kNumFaps> lv{};
  f.set(3, 100);
  EXPECT_EQ(reconstruct(p, f, true, st, &lv).get(3), 104.f);  // 100/8 = 12.5 -> 13 * 8
  EXPECT_EQ(lv[2], 13);
  f.set(3, 117);
  EXPECT_EQ(reconstruct(p, f, false, st, &lv).get(3), 120.f);  // delta 13 -> 2 -> 104 + 16
  EXPECT_EQ(lv[2], 2);
  f.set(3, 100000);  // delta far beyond the inter range 180 levels -> clamped
  EXPECT_EQ(reconstruct(p, f, false, st, &lv).get(3), 120.f + 180 * 8);
  EXPECT_EQ(lv[2], 180);
  f.clear(3);  // absent: holds the previous value
  EXPECT_EQ(reconstruct(p, f, false, st, &lv).get(3), 1560.f);
  EXPECT_EQ(lv[2], 0);
  f.set(3, -1e7);  // intra clamps to -540 levels (1080 / 2)
  EXPECT_EQ(reconstruct(p, f, true, st, &lv).get(3), -540.f * 8);
}

class CodecExact : public ::testing::TestWithParam<std::tuple<CodecId, int>> {};

// The params the encoder sends: ranges fitted to the clip and (fapstream) cross-FAP predictors.
CodecParams fitted(CodecParams p, const FapSequence& seq, const QuantTuning& tuning = {}) {
  fit_codec(p, seq.frames, tuning);
  return p;
}

QuantTuning hold_of(double h) {
  QuantTuning t;
  t.hold = h;
  return t;
}

// Largest |reconstruction - input| over the coded values, in steps of each FAP.
double max_error_steps(const CodecParams& p, const FapSequence& seq, const QuantTuning& t) {
  const auto ref = reconstruct_sequence(p, seq.frames, t);
  double worst = 0;
  for (std::size_t k = 0; k < seq.frames.size(); ++k)
    for (int fap = 3; fap <= kNumFaps; ++fap)
      if (seq.frames[k].has(fap))
        worst = std::max<double>(
            worst, std::abs(ref[k].get(fap) - seq.frames[k].get(fap)) / fap_step(fap, p.fap_quant));
  return worst;
}

TEST_P(CodecExact, SyntheticSequence) {
  const auto [codec, q] = GetParam();
  const FapSequence seq = testing_util::synthetic_sequence();
  const CodecParams p = params_for(codec, q, mask_of(seq));
  const std::size_t bytes = round_trip(seq, p, "synthetic");
  EXPECT_GT(bytes, seq.frames.size());  // something was coded
  round_trip(seq, fitted(p, seq), "synthetic, fitted");
  // The encoder's default hold: still exact between encoder, reference and decoder.
  round_trip(seq, fitted(p, seq, hold_of(kDefaultHold)), "synthetic, hold", hold_of(kDefaultHold));
}

TEST_P(CodecExact, XfaceClips) {
  if (!testing_util::have_xface())
    FAIL() << "no Xface clips under " << testing_util::data_dir() << "/xface/Faps";
  const auto [codec, q] = GetParam();
  for (const std::string& path : testing_util::xface_clips()) {
    const FapSequence seq = read_fap_file(path);
    ASSERT_GT(seq.frames.size(), 100u) << path;
    const CodecParams p = params_for(codec, q, mask_of(seq), intra_period_for(seq.fps));
    round_trip(seq, p, path);
    if (HasFatalFailure()) return;
    round_trip(seq, fitted(p, seq), path + " (fitted)");
    if (HasFatalFailure()) return;
    round_trip(seq, fitted(p, seq, hold_of(kDefaultHold)), path + " (hold)", hold_of(kDefaultHold));
    if (HasFatalFailure()) return;
  }
}

// ---- Hold (encoder-side level choice) ----

TEST(Hold, BoundsTheErrorAndSavesBitsOnXface) {
  if (!testing_util::have_xface())
    FAIL() << "no Xface clips under " << testing_util::data_dir() << "/xface/Faps";
  for (CodecId codec : {CodecId::kMpeg4, CodecId::kFapstream}) {
    std::size_t plain = 0, held = 0;
    for (const std::string& path : testing_util::xface_clips()) {
      const FapSequence seq = read_fap_file(path);
      const CodecParams base = params_for(codec, 2, mask_of(seq), intra_period_for(seq.fps));
      const CodecParams p0 = fitted(base, seq), p1 = fitted(base, seq, hold_of(1.0));
      // Plain rounding: half a step (fitted ranges clamp nothing); hold 1: one step.
      EXPECT_LE(max_error_steps(p0, seq, {}), 0.5 + 1e-9) << path;
      EXPECT_LE(max_error_steps(p1, seq, hold_of(1.0)), 1.0 + 1e-9) << path;
      plain += round_trip(seq, p0, path);
      held += round_trip(seq, p1, path + " (hold 1)", hold_of(1.0));
      if (HasFatalFailure()) return;
    }
    // Measured at q2 over all clips: fapstream 5,344 -> 4,531 bytes, mpeg4 30,010 -> 28,663
    // (its adaptive tables gain less from more zeros).
    const double want = codec == CodecId::kFapstream ? 0.9 : 0.98;
    EXPECT_LT(static_cast<double>(held), want * static_cast<double>(plain))
        << codec_name(codec) << ": " << plain << " -> " << held;
  }
}

TEST(Hold, AtMostHalfAStepIsPlainRounding) {
  const FapSequence seq = testing_util::synthetic_sequence();
  const CodecParams p = fitted(params_for(CodecId::kFapstream, 1, mask_of(seq)), seq);
  const auto plain = reconstruct_sequence(p, seq.frames);
  for (double h : {0.0, 0.25, 0.5}) {
    const auto got = reconstruct_sequence(p, seq.frames, hold_of(h));
    for (std::size_t k = 0; k < seq.frames.size(); ++k)
      expect_same(plain[k], got[k], "hold " + std::to_string(h) + " frame " + std::to_string(k));
  }
}

TEST(Hold, KeepsTheLevelThatCodesCheapest) {
  std::bitset<kNumFaps> m;
  m.set(3 - 1);   // open_jaw, QP 4
  m.set(51 - 1);  // lower_t_midlip_o, QP 2: its prediction below
  m.set(52 - 1);  // raise_b_midlip_o, QP 2
  CodecParams p = params_for(CodecId::kFapstream, 1, m);
  p.predict[51] = FapPredictor{{51, 0}, {512, 0}};  // FAP 52 ~ 2 x FAP 51's level
  ReconState st;
  std::array<std::int32_t, kNumFaps> lv{};
  FapFrame f;
  f.set(3, 400.f);
  f.set(51, 20.f);
  f.set(52, 40.f);
  reconstruct(p, f, true, st, &lv, hold_of(1.0));  // intra: 100, 10, 20 (20 = prediction)
  EXPECT_EQ(lv[2], 100);
  EXPECT_EQ(lv[51], 20);
  // Inter: open_jaw moves 3.5 (0.875 steps): held at 0; 6 steps is sent. FAP 51 moves 3 levels,
  // FAP 52 wants 7.8 levels where the prediction says 6: 1.8 steps away, so it is not held
  // at hold 1 but is at hold 2.
  f.set(3, 403.5f);
  f.set(51, 26.f);
  f.set(52, 55.6f);
  ReconState s1 = st, s2 = st;
  FapFrame r1 = reconstruct(p, f, false, s1, &lv, hold_of(1.0));
  EXPECT_EQ(lv[2], 0);
  EXPECT_EQ(r1.get(3), 400.f);
  EXPECT_EQ(lv[50], 3);
  EXPECT_EQ(lv[51], 8);  // nearest: round(15.6 / 2)
  reconstruct(p, f, false, s2, &lv, hold_of(2.0));
  EXPECT_EQ(lv[51], 6);  // the prediction 2 x 3
  // Without a predictor the cheapest level is the twin's, then 0: a held change is 0.
  p.predict[51] = {};
  ReconState s3 = st;
  f.set(52, 41.f);  // 0.5 steps from 40
  reconstruct(p, f, false, s3, &lv, hold_of(1.0));
  EXPECT_EQ(lv[51], 0);
}

TEST(Hold, OutOfRangeTuningIsRefused) {
  std::bitset<kNumFaps> m;
  m.set(3 - 1);
  const CodecParams p = params_for(CodecId::kFapstream, 1, m);
  for (double h : {-0.1, 2.01, std::nan("")}) {
    EXPECT_THROW(check_tuning(hold_of(h)), Error) << h;
    EXPECT_THROW(FapFrameEncoder(p, hold_of(h)), Error) << h;
    EXPECT_THROW(reconstruct_sequence(p, {}, hold_of(h)), Error) << h;
  }
  EXPECT_NO_THROW(check_tuning(hold_of(kMaxHold)));
}

// Ranges are fitted along the hold's own closed loop: nothing is clamped, so the error bound
// holds on a sequence far beyond the table's ranges.
TEST(Hold, FittedRangesFollowTheHold) {
  std::bitset<kNumFaps> m;
  m.set(18 - 1);  // depress_chin, QP 1: table ranges intra 420, inter 180
  FapSequence seq;
  seq.fps = 30;
  Lcg rng(7);
  double x = 0;
  for (int k = 0; k < 300; ++k) {
    x += (k % 20 < 10 ? 230.0 : -230.0) + (rng.uniform() - 0.5) * 6;
    FapFrame f;
    f.set(18, static_cast<float>(x));
    seq.frames.push_back(f);
  }
  const CodecParams p = fitted(params_for(CodecId::kFapstream, 1, m, 25), seq, hold_of(1.5));
  EXPECT_GT(intra_range(p, 18), 420);
  EXPECT_GT(inter_range(p, 18), 180);
  EXPECT_LE(max_error_steps(p, seq, hold_of(1.5)), 1.5 + 1e-9);
  round_trip(seq, p, "far", hold_of(1.5));
}

INSTANTIATE_TEST_SUITE_P(All, CodecExact,
                         ::testing::Combine(::testing::Values(CodecId::kMpeg4, CodecId::kFapstream),
                                            ::testing::Values(1, 2, 4, 8, 31)));

TEST(Codec, BothCodecsReconstructTheSameValues) {
  const FapSequence seq = testing_util::synthetic_sequence(120);
  const auto a = reconstruct_sequence(params_for(CodecId::kMpeg4, 2, mask_of(seq)), seq.frames);
  const auto b = reconstruct_sequence(params_for(CodecId::kFapstream, 2, mask_of(seq)), seq.frames);
  for (std::size_t k = 0; k < a.size(); ++k) expect_same(a[k], b[k], "frame " + std::to_string(k));
}

// Every frame of `seq` coded by one encoder (intra every `period`): the payloads, in order.
std::vector<std::vector<std::uint8_t>> payloads_of(const FapSequence& seq, const CodecParams& p,
                                                   int period) {
  FapFrameEncoder enc(p);
  std::vector<std::vector<std::uint8_t>> payloads;
  std::vector<std::uint8_t> buf;
  for (std::size_t k = 0; k < seq.frames.size(); ++k) {
    enc.encode(seq.frames[k], is_intra_index(k, period), buf);
    payloads.push_back(buf);
  }
  return payloads;
}

// A decoder that joins at an intra frame (no earlier payloads) decodes exactly from there.
TEST(Codec, FreshDecoderStartsAtAnyIntraFrame) {
  const FapSequence seq = testing_util::synthetic_sequence(200);
  for (CodecId codec : {CodecId::kMpeg4, CodecId::kFapstream}) {
    const CodecParams p = fitted(params_for(codec, 1, mask_of(seq), 25), seq);
    const auto ref = reconstruct_sequence(p, seq.frames);
    const auto payloads = payloads_of(seq, p, 25);
    for (std::size_t start = 25; start < seq.frames.size(); start += 50) {
      FapFrameDecoder dec(p);
      FapFrame out;
      EXPECT_FALSE(dec.decode(payloads[start + 1], false, out).ok);  // inter before intra
      for (std::size_t k = start; k < seq.frames.size(); ++k) {
        ASSERT_TRUE(dec.decode(payloads[k], is_intra_index(k, 25), out).ok) << k;
        expect_same(ref[k], out, "join " + std::to_string(start) + " frame " + std::to_string(k));
      }
    }
  }
}

// Cross-FAP prediction: on the Xface clips (inner and outer lip contours move together) the
// fitted predictors cut fapstream's bits by a third (measured 90.4 -> 57.9 bits/frame at q1,
// bench_codec); the reconstruction is the same, bit for bit.
TEST(Predictors, CutXfaceBitsAndKeepTheReconstruction) {
  if (!testing_util::have_xface())
    FAIL() << "no Xface clips under " << testing_util::data_dir() << "/xface/Faps";
  std::size_t plain = 0, predicted = 0;
  int with_predictor = 0;
  for (const std::string& path : testing_util::xface_clips()) {
    const FapSequence seq = read_fap_file(path);
    CodecParams p = params_for(CodecId::kFapstream, 1, mask_of(seq), intra_period_for(seq.fps));
    fit_ranges(p, seq.frames);
    plain += round_trip(seq, p, path);
    const CodecParams q = fitted(p, seq);
    for (const FapPredictor& pr : q.predict) with_predictor += pr.ref[0] != 0;
    predicted += round_trip(seq, q, path + " predicted");
    const auto a = reconstruct_sequence(p, seq.frames);
    const auto b = reconstruct_sequence(q, seq.frames);
    for (std::size_t k = 0; k < a.size(); ++k)
      expect_same(a[k], b[k], path + " " + std::to_string(k));
    CodecParams m4 = p;
    m4.codec = CodecId::kMpeg4;
    fit_predictors(m4, seq.frames);
    for (const FapPredictor& pr : m4.predict) EXPECT_EQ(pr.ref[0], 0);  // mpeg4: none
  }
  EXPECT_GT(with_predictor, 8 * 10);  // more than 10 predicted FAPs per clip
  EXPECT_LT(static_cast<double>(predicted), 0.75 * static_cast<double>(plain));
  EXPECT_GT(static_cast<double>(predicted), 0.5 * static_cast<double>(plain));
}

TEST(Codec, FapstreamBeatsMpeg4OnSynthetic) {
  const FapSequence seq = testing_util::synthetic_sequence();
  const std::size_t m4 = round_trip(seq, params_for(CodecId::kMpeg4, 1, mask_of(seq)), "m4");
  const std::size_t fs = round_trip(seq, params_for(CodecId::kFapstream, 1, mask_of(seq)), "fs");
  EXPECT_LT(fs, m4);
}

// A hand-made transform of FAPs 3, 4, 5 (basis in FAP units per level: lower triangular, so
// the analysis is its exact inverse), FAP 19 left scalar.
CodecParams transform_params(int period) {
  std::bitset<kNumFaps> m;
  m.set(2).set(3).set(4).set(18);
  CodecParams p = params_for(CodecId::kFapstream, 1, m, period);
  p.transform.faps = {3, 4, 5};
  p.transform.basis = {10 * 256, 0, 0, -5 * 256, 10 * 256, 0, 0, 0, 20 * 256};
  p.transform.analysis = {0.1, 0, 0, 0.05, 0.1, 0, 0, 0, 0.05};
  for (int fap : {3, 4, 5}) {
    p.intra_max[static_cast<std::size_t>(fap - 1)] = kMaxCoefRange;
    p.inter_max[static_cast<std::size_t>(fap - 1)] = kMaxCoefRange;
  }
  return p;
}

FapSequence transform_sequence(std::size_t frames) {
  FapSequence seq;
  for (std::size_t k = 0; k < frames; ++k) {
    const double t = static_cast<double>(k) * 0.07;
    FapFrame f;
    f.set(3, static_cast<float>(std::round(900 * std::sin(t))));
    f.set(4, static_cast<float>(std::round(-450 * std::sin(t) + 80 * std::cos(3 * t))));
    f.set(5, static_cast<float>(std::round(1500 * std::cos(0.5 * t))));
    f.set(19, static_cast<float>(std::round(300 * std::sin(2 * t))));
    if (k % 7 == 3) f.clear(4);  // absent: holds its value
    seq.frames.push_back(f);
  }
  return seq;
}

// Transform coding: decode(encode) is the reference bit for bit, a fresh decoder joins at any
// intra frame, and a FAP's error is bounded by half a level of every coefficient it is made of
// (plain rounding): FAP 3 0.5 x 10, FAP 4 0.5 x (5 + 10), FAP 5 0.5 x 20, plus the final
// rounding to whole FAP units; the scalar FAP 19 within half its step (QP 2).
TEST(Transform, DecodesExactlyWithinHalfALevelAndJoinsAtIntraFrames) {
  const FapSequence seq = transform_sequence(160);
  CodecParams p = transform_params(40);
  fit_codec(p, seq.frames);
  // 900 / 10: the largest coefficient of any frame (a joiner may start at any), in levels.
  EXPECT_EQ(intra_range(p, 3), 90);
  EXPECT_EQ(p.predict[18], FapPredictor{});
  round_trip(seq, p, "transform");
  const auto ref = reconstruct_sequence(p, seq.frames);
  const std::map<int, double> bound{{3, 5.5}, {4, 8.0}, {5, 10.5}, {19, 1.0}};
  float held4 = 0;
  for (std::size_t k = 0; k < seq.frames.size(); ++k) {
    if (seq.frames[k].has(4)) held4 = seq.frames[k].get(4);
    for (const auto& [fap, b] : bound) {
      const float want = fap == 4 ? held4 : seq.frames[k].get(fap);
      ASSERT_LE(std::abs(ref[k].get(fap) - want), b) << "frame " << k << " FAP " << fap;
    }
  }
  const auto payloads = payloads_of(seq, p, 40);
  for (std::size_t start : {40u, 120u}) {
    FapFrameDecoder dec(p);
    FapFrame out;
    for (std::size_t k = start; k < seq.frames.size(); ++k) {
      ASSERT_TRUE(dec.decode(payloads[k], is_intra_index(k, 40), out).ok) << k;
      expect_same(ref[k], out, "join " + std::to_string(start) + " frame " + std::to_string(k));
    }
  }
  // The decoder side has no analysis matrix and needs none.
  CodecParams sent = p;
  sent.transform.analysis.clear();
  FapFrameDecoder dec(sent);
  FapFrame out;
  ASSERT_TRUE(dec.decode(payloads[0], true, out).ok);
  expect_same(ref[0], out, "decoder without analysis");
  // With the hold, coefficients within one level of no change stay: fewer bits, still exact.
  CodecParams held = transform_params(40);
  fit_codec(held, seq.frames, hold_of(1.0));
  const std::size_t plain = round_trip(seq, p, "plain");
  EXPECT_LT(round_trip(seq, held, "held", hold_of(1.0)), plain);
}

// The golden clip: four transformed FAPs (a diagonal basis of 10 units a level, ranges 100),
// intra every 4 frames, eight frames of slowly moving levels.
CodecParams golden_transform_params() {
  std::bitset<kNumFaps> m;
  m.set(2).set(3).set(4).set(5);
  CodecParams p = params_for(CodecId::kFapstream, 1, m, 4);
  p.transform.faps = {3, 4, 5, 6};
  p.transform.basis = {10 * 256, 0, 0, 0, 0, 10 * 256, 0, 0, 0, 0, 10 * 256, 0, 0, 0, 0, 10 * 256};
  p.transform.analysis = {0.1, 0, 0, 0, 0, 0.1, 0, 0, 0, 0, 0.1, 0, 0, 0, 0, 0.1};
  for (int fap : {3, 4, 5, 6}) {
    p.intra_max[static_cast<std::size_t>(fap - 1)] = 100;
    p.inter_max[static_cast<std::size_t>(fap - 1)] = 100;
  }
  return p;
}
FapSequence golden_transform_sequence() {
  FapSequence seq;
  const int lv[8][4] = {{40, -7, 3, 2}, {42, -7, 4, 3},  {45, -6, 6, 5},  {45, -6, 7, 4},
                        {47, -5, 9, 6}, {50, -5, 11, 8}, {50, -4, 13, 9}, {53, -4, 15, 12}};
  for (const auto& row : lv) {
    FapFrame f;
    for (int j = 0; j < 4; ++j) f.set(3 + j, static_cast<float>(10 * row[j]));
    seq.frames.push_back(f);
  }
  return seq;
}
// The payloads of `seq` (intra every 4 frames) in hex, one space after each.
std::string hex_payloads(const FapSequence& seq, const CodecParams& p) {
  std::string hex;
  for (const auto& pl : payloads_of(seq, p, 4)) {
    for (std::uint8_t b : pl) hex += "0123456789abcdef"[b >> 4], hex += "0123456789abcdef"[b & 15];
    hex += ' ';
  }
  return hex;
}

// Protocol 8's payload: the golden bytes of a four-coefficient transform, intra every 4 frames.
// Coefficients 2 and 3 share their zero-flag and sign contexts (group 2-3 of the index groups,
// docs/codec.md "Coefficient groups"), 0 and 1 have their own; protocol 7 coded every
// coefficient with its own contexts and gave other bytes for five of these eight frames.
TEST(Transform, GoldenPayloadsOfCoefficientGroups) {
  const CodecParams p = golden_transform_params();
  const FapSequence seq = golden_transform_sequence();
  EXPECT_EQ(hex_payloads(seq, p), "92cdee6c e034 a908 0e40 940cd9ca e2f8 52f8 d718 ");
  round_trip(seq, p, "golden transform");
}

// A silent coefficient (its basis column all zeros, protocol 9) is not in the bitstream: the
// golden clip with coefficient 3 (FAP 6's slot) silent codes three coefficients, FAP 6 plays 0
// whatever the analysis says, and every decode is the encoder's reconstruction.
TEST(Transform, SilentCoefficientsAreNotCoded) {
  CodecParams p = golden_transform_params();
  p.transform.basis[3 * 4 + 3] = 0;  // FAP 6 moved only by coefficient 3
  EXPECT_TRUE(is_silent(p, 6));
  EXPECT_FALSE(is_silent(p, 5));
  EXPECT_FALSE(is_silent(p, 19));  // not transformed
  const FapSequence seq = golden_transform_sequence();
  EXPECT_EQ(hex_payloads(seq, p), "92cdee80 e030 a9 0e 940cda e2f8 5380 d6 ");
  round_trip(seq, p, "silent coefficient");
  for (const FapFrame& f : reconstruct_sequence(p, seq.frames)) EXPECT_EQ(f.get(6), 0.f);
  // Three coefficients' symbols only: never more bytes than the four-coefficient clip.
  const CodecParams full = golden_transform_params();
  const auto a = payloads_of(seq, p, 4), b = payloads_of(seq, full, 4);
  for (std::size_t k = 0; k < a.size(); ++k) EXPECT_LE(a[k].size(), b[k].size()) << k;
}

// check_codec_params refuses `p` with an error naming `what`.
void expect_params_refused(const CodecParams& p, const char* what) {
  try {
    check_codec_params(p);
    ADD_FAILURE() << "accepted " << what;
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find(what), std::string::npos) << e.what();
  }
}

// The four families of trained contexts (SessionInfo's "trained" flags) and their borders.
static_assert(prior_family(0) == 0 && prior_family(319) == 0 && prior_family(320) == 1 &&
              prior_family(383) == 1 && prior_family(384) == 2 && prior_family(467) == 2 &&
              prior_family(468) == 3 && prior_family(kTrainedContexts - 1) == 3);

// Trained priors (protocol 9): fit_priors keeps them where the clip pays their SessionInfo
// bytes back, the priors travel in SessionInfo, and a decoder built from the decoded
// SessionInfo (no analysis matrix) reproduces the encoder's reconstruction bit for bit, also
// when it joins at a later intra frame.
TEST(Priors, TrainedOnTheClipCodeItCheaperAndDecodeExactly) {
  const FapSequence seq = transform_sequence(1200);
  CodecParams p = transform_params(30);
  fit_priors(p, seq.frames);
  ASSERT_EQ(p.priors.size(), kTrainedContexts);
  const auto used = std::count_if(p.priors.begin(), p.priors.end(), [](auto s) { return s; });
  EXPECT_GT(used, 20);
  EXPECT_LT(used, 200);  // only the contexts this clip uses
  // Each kept index saves more than its ~8-bit entry on the clip's own symbols, is the cheapest
  // start of its context, and a context the clip never uses has no costs at all.
  const std::vector<double> cost = prior_costs(p, seq.frames);
  ASSERT_EQ(cost.size(), kTrainedContexts * (kMaxPriorIndex + 1));
  for (std::size_t i = 0; i < kTrainedContexts; ++i) {
    const double* row = &cost[i * (kMaxPriorIndex + 1)];
    const double lowest = *std::min_element(row + 1, row + kMaxPriorIndex + 1);
    if (p.priors[i]) {
      EXPECT_LT(row[p.priors[i]], row[0] - 8.0) << i;
      EXPECT_EQ(row[p.priors[i]], lowest) << i;
    } else if (row[0] == 0) {
      EXPECT_EQ(lowest, 0.0) << i;
    }
  }
  EXPECT_THROW(prior_costs(params_for(CodecId::kMpeg4, 1, mask_of(seq)), seq.frames), Error);
  CodecParams plain = p;
  plain.priors.clear();
  SessionInfo info;
  info.codec = p;
  const std::vector<std::uint8_t> si = encode_session_info(info);
  info.codec = plain;
  const std::size_t si_plain = encode_session_info(info).size();
  std::size_t with = 0, without = 0;
  for (const auto& pl : payloads_of(seq, p, 30)) with += pl.size();
  for (const auto& pl : payloads_of(seq, plain, 30)) without += pl.size();
  double plain_bits = 0;
  prior_costs(p, seq.frames, {}, &plain_bits);  // the trace's own pass, priors ignored
  EXPECT_EQ(plain_bits, 8.0 * static_cast<double>(without));
  EXPECT_GT(si.size(), si_plain);
  EXPECT_LT(with + si.size(), without + si_plain);
  EXPECT_LT(static_cast<double>(with), 0.97 * static_cast<double>(without))
      << with << " bytes with priors, " << without << " without";

  const SessionInfo got = decode_session_info(si);
  EXPECT_EQ(got.codec.priors, p.priors);
  EXPECT_TRUE(got.codec.transform.analysis.empty());
  const auto payloads = payloads_of(seq, p, 30);
  FapFrameEncoder enc(p);
  std::vector<std::uint8_t> buf;
  FapFrameDecoder dec(got.codec), late(got.codec);
  std::vector<FapFrame> recon;
  for (std::size_t k = 0; k < seq.frames.size(); ++k) {
    const bool intra = is_intra_index(k, 30);
    enc.encode(seq.frames[k], intra, buf);
    recon.push_back(enc.reconstructed());
    ASSERT_EQ(buf, payloads[k]) << k;
    FapFrame out;
    ASSERT_TRUE(dec.decode(buf, intra, out).ok) << k;
    expect_same(enc.reconstructed(), out, "frame " + std::to_string(k));
    if (k >= 300) {
      ASSERT_TRUE(late.decode(buf, intra, out).ok) << k;
      expect_same(enc.reconstructed(), out, "late frame " + std::to_string(k));
    }
  }
  // The same contexts without the priors decode differently: they are in the bitstream.
  FapFrameDecoder wrong(plain);
  FapFrame out;
  std::size_t differ = 0;
  for (std::size_t k = 0; k < 60; ++k) {
    const bool ok = wrong.decode(payloads[k], is_intra_index(k, 30), out).ok;
    bool same = ok;
    for (int fap : {3, 4, 5, 19}) same = same && out.get(fap) == recon[k].get(fap);
    differ += same ? 0 : 1;
  }
  EXPECT_GT(differ, 30u);

  // A clip of two intra periods does not pay ~100 bytes back: no priors.
  const FapSequence short_seq = transform_sequence(60);
  CodecParams q = transform_params(30);
  fit_priors(q, short_seq.frames);
  EXPECT_TRUE(q.priors.empty());
  // The mpeg4 codec has no such contexts.
  CodecParams m4 = params_for(CodecId::kMpeg4, 1, mask_of(seq));
  fit_priors(m4, seq.frames);
  EXPECT_TRUE(m4.priors.empty());
}

// The priors' effect on the bitstream, pinned: the golden clip above with every coefficient
// group's inter zero flags trained to P(nonzero) = 0.93 (index 49) and the magnitudes' first
// intra prefix bit to 0.07 (index 15).
TEST(Priors, GoldenPayloadsWithTrainedPriors) {
  CodecParams p = golden_transform_params();
  p.priors.assign(kTrainedContexts, 0);
  for (std::size_t i = 384; i < 384 + 42; ++i) p.priors[i] = 49;  // coef_zero[0][*][*][*]
  for (std::size_t i = 160; i < 160 + 80; ++i) p.priors[i] = 15;  // prefix[1][0][*][*]
  const FapSequence seq = golden_transform_sequence();
  EXPECT_EQ(hex_payloads(seq, p), "b337fbc90dbbc0 64b0 7180 002c b337fd5878157e58 73d2 0198 9d70 ");
  round_trip(seq, p, "golden priors");
  EXPECT_EQ(prior_probability(49), 61237);
  EXPECT_EQ(prior_probability(15), 4299);
  EXPECT_EQ(prior_probability(32), 32768);
  EXPECT_THROW(prior_probability(64), Error);
  EXPECT_EQ(default_prior_index(384), 23);  // inter zero flag, class 0, after a zero: 0.2
  EXPECT_THROW(default_prior_index(kTrainedContexts), Error);
}

TEST(Priors, RulesAreChecked) {
  CodecParams p = transform_params(30);
  p.priors.assign(kTrainedContexts, 0);
  EXPECT_NO_THROW(check_codec_params(p));
  const auto refused = expect_params_refused;
  CodecParams c = p;
  c.priors.pop_back();
  refused(c, "509 context priors");
  c = p;
  c.priors[7] = 64;
  refused(c, "context prior 7 index 64");
  c = params_for(CodecId::kMpeg4, 1, p.mask);
  c.priors.assign(kTrainedContexts, 0);
  refused(c, "only the fapstream codec has priors");
}

TEST(Transform, RulesAreChecked) {
  const CodecParams good = transform_params(40);
  EXPECT_NO_THROW(check_codec_params(good));
  const auto refused = expect_params_refused;
  CodecParams p = good;
  p.codec = CodecId::kMpeg4;
  refused(p, "only the fapstream codec transforms");
  p = good;
  p.transform.basis.pop_back();
  refused(p, "8 basis entries");
  p = good;
  p.transform.faps = {3, 5, 4};
  refused(p, "transform FAP 4");
  p = good;
  p.mask.reset(4);
  refused(p, "transform FAP 5");
  p = good;
  p.inter_max[3] = 0;
  refused(p, "coefficient ranges");
  p = good;
  p.transform.basis[4] = kMaxTransformEntry + 1;
  refused(p, "basis entry");
  p = good;
  p.predict[18].ref = {4, 0};  // FAP 19 from the transformed FAP 4
  p.predict[18].gain = {256, 0};
  refused(p, "refers to the transformed FAP 4");
  p = good;
  p.transform.analysis.clear();
  EXPECT_NO_THROW(check_codec_params(p));   // a decoder's params
  EXPECT_THROW(FapFrameEncoder{p}, Error);  // the encoder needs it
}

TEST(Codec, InvalidParamsThrow) {
  std::bitset<kNumFaps> m;
  m.set(2);
  EXPECT_THROW(FapFrameEncoder(params_for(CodecId::kMpeg4, 0, m)), Error);
  EXPECT_THROW(FapFrameEncoder(params_for(CodecId::kMpeg4, 32, m)), Error);
  EXPECT_THROW(FapFrameEncoder(params_for(CodecId::kMpeg4, 1, {})), Error);
  EXPECT_THROW(FapFrameDecoder(params_for(static_cast<CodecId>(9), 1, m)), Error);
  EXPECT_THROW(FapFrameDecoder(params_for(CodecId::kFapstream, 1, m, 0)), Error);
}

TEST(Codec, Mpeg4HeaderMismatchIsRejected) {
  const FapSequence seq = testing_util::synthetic_sequence(3);
  const CodecParams p = params_for(CodecId::kMpeg4, 4, mask_of(seq));
  FapFrameEncoder enc(p);
  std::vector<std::uint8_t> buf;
  enc.encode(seq.frames[0], true, buf);
  ASSERT_FALSE(buf.empty());
  EXPECT_EQ(buf[0] >> 5, 0b101);  // is_intra 1, fba_object_mask 01
  CodecParams other = p;
  other.fap_quant = 3;
  FapFrame out;
  const Status st = FapFrameDecoder(other).decode(buf, true, out);
  EXPECT_FALSE(st.ok);
  EXPECT_NE(st.reason.find("fap_quant 4"), std::string::npos) << st.reason;
  // The frame flags say inter but the bitstream says intra.
  FapFrameDecoder d(p);
  ASSERT_TRUE(d.decode(buf, true, out).ok);
  EXPECT_FALSE(d.decode(buf, false, out).ok);
  EXPECT_FALSE(d.has_state());
}

// Random corruption never crashes (run under ASan/UBSan) and never yields values outside the
// reconstructable range.
TEST(Codec, RandomBitFlipsNeverCrash) {
  const FapSequence seq = testing_util::synthetic_sequence(60);
  Lcg rng(99);
  for (CodecId codec : {CodecId::kMpeg4, CodecId::kFapstream}) {
    const CodecParams p = params_for(codec, 1, mask_of(seq), 10);
    FapFrameEncoder enc(p);
    std::vector<std::vector<std::uint8_t>> payloads;
    std::vector<std::uint8_t> buf;
    for (std::size_t k = 0; k < seq.frames.size(); ++k) {
      enc.encode(seq.frames[k], is_intra_index(k, 10), buf);
      payloads.push_back(buf);
    }
    int failures = 0;
    for (int trial = 0; trial < 300; ++trial) {
      FapFrameDecoder dec(p);
      for (std::size_t k = 0; k < payloads.size(); ++k) {
        std::vector<std::uint8_t> b = payloads[k];
        if (rng.next() % 4 == 0 && !b.empty()) {
          b[rng.next() % b.size()] ^= static_cast<std::uint8_t>(1u << (rng.next() % 8));
        }
        if (rng.next() % 50 == 0) b.resize(rng.next() % (b.size() + 1));
        if (rng.next() % 100 == 0) b.resize(b.size() + rng.next() % 64, 0xFF);
        FapFrame out;
        const bool intra = is_intra_index(k, 10);
        if (!intra && !dec.has_state()) continue;
        const Status st = dec.decode(b, intra, out);
        if (!st.ok) {
          ++failures;
          EXPECT_FALSE(st.reason.empty());
          continue;
        }
        for (int fap = 3; fap <= kNumFaps; ++fap) {
          if (out.has(fap)) {
            ASSERT_LE(std::fabs(out.get(fap)), float(kReconLimit));
          }
        }
      }
    }
    EXPECT_GT(failures, 0) << codec_name(codec);  // corruption is detected at least sometimes
  }
}

}  // namespace
}  // namespace fapstream
