#include "fapstream/protocol/fap_codec.hpp"

#include <algorithm>
#include <bit>
#include <cmath>
#include <cstdlib>
#include <string>
#include <unordered_map>

#include "arith.hpp"
#include "fapstream/common/error.hpp"
#include "fapstream/protocol/messages.hpp"

namespace fapstream {

// ---------------- Parameters and quantiser ----------------

void check_codec_params(const CodecParams& p) {
  if (p.codec != CodecId::kMpeg4 && p.codec != CodecId::kFapstream) {
    throw Error("codec: unknown codec id " + std::to_string(static_cast<int>(p.codec)));
  }
  if (p.fap_quant < 1 || p.fap_quant > kMaxFapQuant) {
    throw Error("codec: fap_quant " + std::to_string(p.fap_quant) + " outside 1..31");
  }
  if (p.intra_period < 1 || p.intra_period > kMaxIntraPeriod) {
    throw Error("codec: intra period " + std::to_string(p.intra_period) + " outside 1..65535");
  }
  if (p.mask.none()) throw Error("codec: empty FAP mask");
  int last = 2;  // the transform's FAPs first: the range rules below depend on them
  for (const std::uint8_t fap : p.transform.faps) {
    if (fap <= last || fap > kNumFaps || !p.mask.test(static_cast<std::size_t>(fap - 1)))
      throw Error("codec: transform FAP " + std::to_string(fap) +
                  " (FAPs 3..68 in the mask, ascending, once each)");
    last = fap;
  }
  for (std::size_t i = 0; i < p.intra_max.size(); ++i)
    for (const std::uint16_t r : {p.intra_max[i], p.inter_max[i]})
      if (!is_transformed(p, static_cast<int>(i) + 1) &&
          (r % kRangeDelta != 0 || r > kMaxRange || (r != 0 && i < 2)))
        throw Error("codec: bad range " + std::to_string(r) + " for FAP " + std::to_string(i + 1) +
                    " (a multiple of 60 up to " + std::to_string(kMaxRange) + ", FAPs 3..68)");
  for (int fap = 1; fap <= kNumFaps; ++fap) check_predictor(p, fap);
  if (!p.priors.empty()) {
    if (p.codec != CodecId::kFapstream) throw Error("codec: only the fapstream codec has priors");
    if (p.priors.size() != kTrainedContexts)
      throw Error("codec: " + std::to_string(p.priors.size()) + " context priors (0 or " +
                  std::to_string(kTrainedContexts) + ")");
    for (std::size_t i = 0; i < p.priors.size(); ++i)
      if (p.priors[i] > kMaxPriorIndex)
        throw Error("codec: context prior " + std::to_string(i) + " index " +
                    std::to_string(p.priors[i]) + " beyond " + std::to_string(kMaxPriorIndex));
  }
  const FapTransform& t = p.transform;
  if (t.faps.empty() && t.basis.empty() && t.analysis.empty()) return;
  const std::size_t n = t.faps.size();
  if (p.codec != CodecId::kFapstream) throw Error("codec: only the fapstream codec transforms");
  if (n == 0 || t.basis.size() != n * n || (!t.analysis.empty() && t.analysis.size() != n * n))
    throw Error("codec: transform of " + std::to_string(n) + " FAPs with " +
                std::to_string(t.basis.size()) + " basis entries (n x n)");
  for (const std::uint8_t fap : t.faps) {
    const auto i = static_cast<std::size_t>(fap - 1);
    if (!p.intra_max[i] || !p.inter_max[i] || p.intra_max[i] > kMaxCoefRange ||
        p.inter_max[i] > kMaxCoefRange)
      throw Error("codec: transformed FAP " + std::to_string(fap) + " has coefficient ranges " +
                  std::to_string(p.intra_max[i]) + " / " + std::to_string(p.inter_max[i]) +
                  " (1.." + std::to_string(kMaxCoefRange) + ")");
    if (p.predict[i] != FapPredictor{})
      throw Error("codec: transformed FAP " + std::to_string(fap) + " has a predictor");
  }
  for (const std::int32_t b : t.basis)
    if (b < -kMaxTransformEntry || b > kMaxTransformEntry)
      throw Error("codec: transform basis entry " + std::to_string(b) + " beyond +-" +
                  std::to_string(kMaxTransformEntry));
  for (int fap = 3; fap <= kNumFaps; ++fap)
    for (const std::uint8_t r : p.predict[static_cast<std::size_t>(fap - 1)].ref)
      if (r && is_transformed(p, r))
        throw Error("codec: predictor of FAP " + std::to_string(fap) +
                    " refers to the transformed FAP " + std::to_string(r));
}

namespace {
// True when column k of the transform's basis is all zeros.
bool silent_column(const FapTransform& t, std::size_t k) {
  const std::size_t n = t.faps.size();
  for (std::size_t j = 0; j < n; ++j)
    if (t.basis[j * n + k] != 0) return false;
  return true;
}
}  // namespace

bool is_silent(const CodecParams& p, int fap) {
  const auto& f = p.transform.faps;
  const auto it = std::lower_bound(f.begin(), f.end(), static_cast<std::uint8_t>(fap));
  if (it == f.end() || *it != fap || p.transform.basis.size() != f.size() * f.size()) return false;
  return silent_column(p.transform, static_cast<std::size_t>(it - f.begin()));
}

bool is_transformed(const CodecParams& p, int fap) {
  const auto& f = p.transform.faps;
  return std::binary_search(f.begin(), f.end(), static_cast<std::uint8_t>(fap));
}

void check_predictor(const CodecParams& p, int fap) {
  const FapPredictor& pr = p.predict[static_cast<std::size_t>(fap - 1)];
  if (pr == FapPredictor{}) return;
  const std::string where = "codec: predictor of FAP " + std::to_string(fap) + ": ";
  if (p.codec != CodecId::kFapstream) throw Error(where + "only the fapstream codec predicts");
  if (fap < 3 || !p.mask.test(static_cast<std::size_t>(fap - 1)))
    throw Error(where + "FAP not coded (3..68, in the mask)");
  for (int k = 0; k < 2; ++k) {
    const int r = pr.ref[static_cast<std::size_t>(k)];
    const int g = pr.gain[static_cast<std::size_t>(k)];
    if (r == 0 && (k == 0 || g != 0)) throw Error(where + "empty reference");
    if (r == 0) continue;
    if (r < 3 || r >= fap || !p.mask.test(static_cast<std::size_t>(r - 1)) ||
        (k == 1 && r == pr.ref[0]))
      throw Error(where + "reference FAP " + std::to_string(r) +
                  " (an earlier FAP in the mask, once)");
    if (g < -kMaxPredictGain || g > kMaxPredictGain)
      throw Error(where + "gain " + std::to_string(g) + " beyond +-" +
                  std::to_string(kMaxPredictGain));
  }
}

int intra_period_for(double fps, double seconds) {
  const double n = std::round(fps * seconds);
  if (!std::isfinite(n) || n < 1) return 1;
  return n > kMaxIntraPeriod ? kMaxIntraPeriod : static_cast<int>(n);
}

int fap_step(int fap, int fap_quant) { return fap_info(fap).quant_step * fap_quant; }

namespace {

int round_up_range(int lo, int hi, int fap_quant) {
  const int m = std::max(std::abs(lo), std::abs(hi));
  const int r = (m + kRangeDelta - 1) / kRangeDelta * kRangeDelta;
  return std::max(1, r / fap_quant);
}

}  // namespace

int intra_range(int fap, int fap_quant) {
  const FapInfo& f = fap_info(fap);
  return round_up_range(f.i_min, f.i_max, fap_quant);
}

int inter_range(int fap, int fap_quant) {
  const FapInfo& f = fap_info(fap);
  return round_up_range(f.p_min, f.p_max, fap_quant);
}

int intra_range(const CodecParams& p, int fap) {
  const int o = p.intra_max[static_cast<std::size_t>(fap - 1)];
  if (o && !p.transform.empty() && is_transformed(p, fap)) return o;
  return o ? std::max(1, o / p.fap_quant) : intra_range(fap, p.fap_quant);
}

int inter_range(const CodecParams& p, int fap) {
  const int o = p.inter_max[static_cast<std::size_t>(fap - 1)];
  if (o && !p.transform.empty() && is_transformed(p, fap)) return o;
  return o ? std::max(1, o / p.fap_quant) : inter_range(fap, p.fap_quant);
}

std::int32_t quantise(double x, int step) {
  if (!(x == x)) return 0;  // NaN: treated as no motion
  const double a = std::min(std::fabs(x), 1e12);
  const double level = std::floor(a / step + 0.5);
  const auto l = static_cast<std::int64_t>(std::min(level, 2e9));
  return static_cast<std::int32_t>(x < 0 ? -l : l);
}

namespace {

template <typename T>
T clampv(T v, T lo, T hi) {
  return v < lo ? lo : (v > hi ? hi : v);
}

Viseme clamp_viseme(Viseme v) {
  v.select1 = std::min<std::uint8_t>(v.select1, 14);
  v.select2 = std::min<std::uint8_t>(v.select2, 14);
  v.blend = std::min<std::uint8_t>(v.blend, 63);
  v.def = std::min<std::uint8_t>(v.def, 1);
  return v;
}

Expression clamp_expression(Expression e) {
  e.select1 = std::min<std::uint8_t>(e.select1, 6);
  e.select2 = std::min<std::uint8_t>(e.select2, 6);
  e.intensity1 = std::min<std::uint8_t>(e.intensity1, 63);
  e.intensity2 = std::min<std::uint8_t>(e.intensity2, 63);
  e.init_face = std::min<std::uint8_t>(e.init_face, 1);
  e.def = std::min<std::uint8_t>(e.def, 1);
  return e;
}

using Levels = std::array<std::int32_t, kNumFaps>;

// The twin the fapstream coder codes FAP `fap` against: its left/right twin when that is in
// the mask and coded before it (lower number), else 0. The coder, the hold and the predictor
// fit all follow this one rule.
int coded_twin(const CodecParams& p, int fap) {
  const int t = fap_info(fap).twin;
  if (!p.transform.empty() && (is_transformed(p, fap) || (t > 0 && is_transformed(p, t))))
    return 0;  // a slot of the transform carries a coefficient, not this FAP's level
  return t > 0 && t < fap && p.mask.test(static_cast<std::size_t>(t - 1)) ? t : 0;
}

// The one prediction rule (encoder, decoder, fit): integer maths, so every side agrees.
std::int64_t predict_level(const FapPredictor& pr, const std::array<std::int32_t, kNumFaps>& lv) {
  std::int64_t acc = 128;
  for (int k = 0; k < 2; ++k) {
    const int r = pr.ref[static_cast<std::size_t>(k)];
    if (r)
      acc += static_cast<std::int64_t>(pr.gain[static_cast<std::size_t>(k)]) *
             lv[static_cast<std::size_t>(r - 1)];
  }
  return acc >> 8;  // arithmetic shift: floor((sum + 128) / 256)
}

// The one rule that turns coded levels into reconstructed values; the encoder's reference and
// every decoder go through it, which is what makes both codecs exact.
FapFrame apply_levels(const CodecParams& p, const Levels& levels, bool intra, const Viseme& vis,
                      const Expression& expr, ReconState& st) {
  FapFrame out;
  out.mask = p.mask;
  const FapTransform& t = p.transform;
  const std::size_t n = t.faps.size();
  for (std::size_t k = 0; k < n; ++k) {
    // Coefficients are kept within +-kMaxCoefRange, so the sums below stay far inside int64.
    const auto i = static_cast<std::size_t>(t.faps[k] - 1);
    st.coef[i] = static_cast<std::int32_t>(clampv<std::int64_t>(
        (intra ? 0 : std::int64_t{st.coef[i]}) + levels[i], -kMaxCoefRange, kMaxCoefRange));
  }
  constexpr std::int64_t kFracLimit = std::int64_t{kReconLimit} << kTransformShift;
  for (std::size_t j = 0; j < n; ++j) {
    std::int64_t acc = 0;
    for (std::size_t k = 0; k < n; ++k)
      acc += std::int64_t{t.basis[j * n + k]} * st.coef[static_cast<std::size_t>(t.faps[k] - 1)];
    const auto i = static_cast<std::size_t>(t.faps[j] - 1);
    acc = clampv<std::int64_t>(acc, -kFracLimit, kFracLimit);
    // The value keeps its 1/256 fraction: on a FAT fitted on a rig's shapes a whole FAP unit
    // moves the mesh by more than the fit's error. The division is exact in double and the
    // conversion to float rounds to nearest in C++ and WebAssembly alike (exact below 2^15).
    out.value[i] = static_cast<float>(static_cast<double>(acc) / (1 << kTransformShift));
    st.value[i] =
        static_cast<std::int32_t>((acc + (1 << (kTransformShift - 1))) >> kTransformShift);
  }
  for (int fap = 3; fap <= kNumFaps; ++fap) {
    const auto i = static_cast<std::size_t>(fap - 1);
    if (!p.mask.test(i) || (n && is_transformed(p, fap))) continue;
    const std::int64_t step = fap_step(fap, p.fap_quant);
    const std::int64_t base = intra ? 0 : st.value[i];
    const std::int64_t v = clampv<std::int64_t>(base + levels[i] * step, -kReconLimit, kReconLimit);
    st.value[i] = static_cast<std::int32_t>(v);
    out.value[i] = static_cast<float>(v);
  }
  if (p.mask.test(0)) {
    st.viseme = vis;
    out.viseme = vis;
  }
  if (p.mask.test(1)) {
    st.expression = expr;
    out.expression = expr;
  }
  st.valid = true;
  return out;
}

}  // namespace

FapFrame reconstruct(const CodecParams& p, const FapFrame& frame, bool intra, ReconState& st,
                     std::array<std::int32_t, kNumFaps>* levels_out, const QuantTuning& tuning) {
  if (!st.valid) intra = true;
  const bool hold = tuning.hold > 0.5;
  const bool fs = p.codec == CodecId::kFapstream;
  Levels levels{};
  const FapTransform& t = p.transform;
  const std::size_t n = t.faps.size();
  if (n && t.analysis.size() != n * n)
    throw Error("codec: the transform has no analysis matrix (the encoder's, never sent)");
  if (n) {
    // Coefficient levels: the analysis of the frame's values (absent FAPs hold theirs) minus
    // the decoder's coefficients (inter), rounded, or held at 0 within `hold` of it.
    std::array<double, kNumFaps> x{};
    for (std::size_t j = 0; j < n; ++j) {
      const auto i = static_cast<std::size_t>(t.faps[j] - 1);
      const double prev = st.valid ? st.value[i] : 0.0;
      const double v = frame.mask.test(i) ? static_cast<double>(frame.value[i]) : prev;
      x[j] = v == v ? v : prev;
    }
    for (std::size_t k = 0; k < n; ++k) {
      double c = 0;
      for (std::size_t j = 0; j < n; ++j) c += t.analysis[k * n + j] * x[j];
      const int fap = t.faps[k];
      const auto i = static_cast<std::size_t>(fap - 1);
      const double target = intra ? c : c - st.coef[i];
      const int r = intra ? intra_range(p, fap) : inter_range(p, fap);
      levels[i] = clampv(quantise(target, 1), -r, r);
      if (hold && std::fabs(target) <= tuning.hold) levels[i] = 0;
      // Not in the bitstream. The encoder zeroes a silent coefficient's analysis row too, so
      // the column is scanned only in the rare frame another encoder's row gives it a level.
      if (levels[i] != 0 && silent_column(t, k)) levels[i] = 0;
    }
  }
  // Ascending FAP order, as the coders go: a prediction or twin reads only final levels.
  for (int fap = 3; fap <= kNumFaps; ++fap) {
    const auto i = static_cast<std::size_t>(fap - 1);
    if (!p.mask.test(i) || (n && is_transformed(p, fap))) continue;
    const int step = fap_step(fap, p.fap_quant);
    const double prev = st.valid ? st.value[i] : 0.0;
    // Absent FAPs hold their value: quantising the previous reconstruction gives exactly it.
    // Scalar coding is in whole FAP units, as MPEG-4's: a fractional value (the analysis keeps
    // fractions) is rounded first, so the hold sees whole-unit distances as it was tuned on.
    const double x =
        frame.mask.test(i) ? std::nearbyint(static_cast<double>(frame.value[i])) : prev;
    const double target = intra ? x : x - prev;
    const int r = intra ? intra_range(p, fap) : inter_range(p, fap);
    levels[i] = clampv(quantise(target, step), -r, r);
    if (hold && frame.mask.test(i) && !tuning.exempt.test(i)) {
      // The level whose residual the coder sends as a single "zero" decision.
      std::int64_t z = 0;
      if (fs && p.predict[i].ref[0]) {
        z = predict_level(p.predict[i], levels);
      } else if (const int t = fs ? coded_twin(p, fap) : 0) {
        z = levels[static_cast<std::size_t>(t - 1)];
      }
      if (z != levels[i] && z >= -r && z <= r &&
          std::fabs(target / step - static_cast<double>(z)) <= tuning.hold)
        levels[i] = static_cast<std::int32_t>(z);
    }
  }
  const Viseme vis = clamp_viseme(frame.mask.test(0) ? frame.viseme : st.viseme);
  const Expression expr = clamp_expression(frame.mask.test(1) ? frame.expression : st.expression);
  if (levels_out) *levels_out = levels;
  return apply_levels(p, levels, intra, vis, expr, st);
}

std::vector<FapFrame> reconstruct_sequence(const CodecParams& params,
                                           std::span<const FapFrame> frames,
                                           const QuantTuning& tuning) {
  check_codec_params(params);
  check_tuning(tuning);
  ReconState st;
  std::vector<FapFrame> out;
  out.reserve(frames.size());
  for (std::size_t k = 0; k < frames.size(); ++k) {
    out.push_back(reconstruct(params, frames[k], is_intra_index(k, params.intra_period), st,
                              nullptr, tuning));
  }
  return out;
}

void check_tuning(const QuantTuning& t) {
  if (!(t.hold >= 0.0 && t.hold <= kMaxHold)) {
    throw Error("codec: hold " + std::to_string(t.hold) + " steps is outside 0.." +
                std::to_string(kMaxHold).substr(0, 3));
  }
}

void fit_ranges(CodecParams& p, std::span<const FapFrame> frames, const QuantTuning& tuning) {
  check_codec_params(p);
  check_tuning(tuning);
  // The closed loop with the widest ranges: the levels the quantiser wants to send. Every
  // level it picks then fits the fitted ranges, so coding takes the same path.
  for (int fap = 3; fap <= kNumFaps; ++fap) {
    const auto i = static_cast<std::size_t>(fap - 1);
    const bool on = p.mask.test(i);
    const int widest = is_transformed(p, fap) ? kMaxCoefRange : kMaxRange;
    p.intra_max[i] = static_cast<std::uint16_t>(on ? widest : 0);
    p.inter_max[i] = static_cast<std::uint16_t>(on ? widest : 0);
  }
  std::array<std::int64_t, kNumFaps> need_i{}, need_p{};
  ReconState st;
  Levels lv{};
  for (std::size_t k = 0; k < frames.size(); ++k) {
    const bool intra = is_intra_index(k, p.intra_period) || k == 0;
    reconstruct(p, frames[k], intra, st, &lv, tuning);
    for (int fap = 3; fap <= kNumFaps; ++fap) {
      const auto i = static_cast<std::size_t>(fap - 1);
      if (!p.mask.test(i)) continue;
      auto& need = intra ? need_i[i] : need_p[i];
      need = std::max<std::int64_t>(need, std::abs(static_cast<std::int64_t>(lv[i])));
      // Any frame's coefficients may start a joiner's stream (encode_following).
      if (!p.transform.empty() && is_transformed(p, fap))
        need_i[i] = std::max<std::int64_t>(need_i[i], std::abs(std::int64_t{st.coef[i]}));
    }
  }
  // Range r at fap_quant q codes levels up to r / q: an override R needs R >= q * level.
  auto fit = [&](std::int64_t level, int deflt) -> std::uint16_t {
    if (level <= deflt) return 0;
    const std::int64_t want = level * p.fap_quant;
    const std::int64_t r = (want + kRangeDelta - 1) / kRangeDelta * kRangeDelta;
    return static_cast<std::uint16_t>(std::min<std::int64_t>(r, kMaxRange));
  };
  for (int fap = 3; fap <= kNumFaps; ++fap) {
    const auto i = static_cast<std::size_t>(fap - 1);
    if (!p.mask.test(i)) continue;
    if (!p.transform.empty() && is_transformed(p, fap)) {
      // A coefficient's range is in its own levels and always set (no table default).
      auto coef = [](std::int64_t level) {
        return static_cast<std::uint16_t>(std::clamp<std::int64_t>(level, 1, kMaxCoefRange));
      };
      p.intra_max[i] = coef(need_i[i]);
      p.inter_max[i] = coef(need_p[i]);
      continue;
    }
    p.intra_max[i] = fit(need_i[i], intra_range(fap, p.fap_quant));
    p.inter_max[i] = fit(need_p[i], inter_range(fap, p.fap_quant));
  }
}

namespace {

// Rough bits of a coded level (zero flag, sign, Elias-gamma magnitude): only compared.
double level_cost(std::int64_t x) {
  if (x == 0) return 0.4;
  const double a = static_cast<double>(x < 0 ? -x : x);
  return 2.0 + 2.0 * std::floor(std::log2(a));
}

}  // namespace

void fit_predictors(CodecParams& p, std::span<const FapFrame> frames, const QuantTuning& tuning) {
  check_tuning(tuning);
  const bool hold = tuning.hold > 0.5;
  if (hold) check_codec_params(p);
  const CodecParams loop =
      p;  // the closed loop the levels come from: a hold follows its predictors
  p.predict.fill(FapPredictor{});
  check_codec_params(p);
  if (p.codec != CodecId::kFapstream || frames.empty()) return;
  // The levels the codec will code, frame by frame (inter deltas; intra frames too, they
  // use the same predictors). At most 20,000 frames: enough to fit two gains.
  const std::size_t n = std::min<std::size_t>(frames.size(), 20000);
  std::vector<std::array<std::int32_t, kNumFaps>> levels(n);
  ReconState st;
  for (std::size_t k = 0; k < n; ++k)
    reconstruct(loop, frames[k], is_intra_index(k, p.intra_period), st, &levels[k], tuning);
  std::vector<int> faps;  // the FAPs coded one by one (a transform's slots have no predictors)
  for (int fap = 3; fap <= kNumFaps; ++fap)
    if (p.mask.test(static_cast<std::size_t>(fap - 1)) && !is_transformed(p, fap))
      faps.push_back(fap);
  auto col = [&](int fap, std::size_t k) {
    return static_cast<double>(levels[k][static_cast<std::size_t>(fap - 1)]);
  };
  auto cost_of = [&](int fap, const FapPredictor& pr) {
    double c = 0;
    for (std::size_t k = 0; k < n; ++k)
      c += level_cost(levels[k][static_cast<std::size_t>(fap - 1)] - predict_level(pr, levels[k]));
    return c;
  };
  auto q8 = [](double g) {
    return static_cast<std::int16_t>(
        std::clamp<long>(std::lround(g * 256.0), -kMaxPredictGain, kMaxPredictGain));
  };
  for (int fap : faps) {
    // What the codec does without a predictor: plain levels, or the twin's residual.
    const int twin = coded_twin(p, fap);
    double best = 0;
    for (std::size_t k = 0; k < n; ++k) {
      const std::int64_t v = levels[k][static_cast<std::size_t>(fap - 1)];
      best += twin ? (v == levels[k][static_cast<std::size_t>(twin - 1)]
                          ? 0.3
                          : 0.5 + level_cost(v - levels[k][static_cast<std::size_t>(twin - 1)]))
                   : level_cost(v);
    }
    const double base = best;
    FapPredictor chosen;
    // One reference: least-squares gain against every earlier FAP.
    for (int r : faps) {
      if (r >= fap) break;
      double sxx = 0, sxy = 0;
      for (std::size_t k = 0; k < n; ++k) {
        sxx += col(r, k) * col(r, k);
        sxy += col(r, k) * col(fap, k);
      }
      if (sxx <= 0) continue;
      FapPredictor pr;
      pr.ref[0] = static_cast<std::uint8_t>(r);
      pr.gain[0] = q8(sxy / sxx);
      if (pr.gain[0] == 0) continue;
      const double c = cost_of(fap, pr);
      if (c < best) {
        best = c;
        chosen = pr;
      }
    }
    if (chosen.ref[0] != 0) {
      // A second reference, gains refitted jointly (2 x 2 normal equations).
      const int r0 = chosen.ref[0];
      FapPredictor two = chosen;
      double best2 = best;
      for (int r : faps) {
        if (r >= fap || r == r0) continue;
        double a00 = 0, a01 = 0, a11 = 0, b0 = 0, b1 = 0;
        for (std::size_t k = 0; k < n; ++k) {
          const double x0 = col(r0, k), x1 = col(r, k), y = col(fap, k);
          a00 += x0 * x0;
          a01 += x0 * x1;
          a11 += x1 * x1;
          b0 += x0 * y;
          b1 += x1 * y;
        }
        const double det = a00 * a11 - a01 * a01;
        if (!(std::abs(det) > 1e-9 * a00 * a11)) continue;
        FapPredictor pr;
        pr.ref = {static_cast<std::uint8_t>(r0), static_cast<std::uint8_t>(r)};
        pr.gain = {q8((b0 * a11 - b1 * a01) / det), q8((b1 * a00 - b0 * a01) / det)};
        if (pr.gain[0] == 0 || pr.gain[1] == 0) continue;
        const double c = cost_of(fap, pr);
        if (c < best2) {
          best2 = c;
          two = pr;
        }
      }
      if (best2 < 0.97 * best) {
        chosen = two;
        best = best2;
      }
    }
    // Keep it only when it clearly pays (the estimate is rough).
    if (chosen.ref[0] != 0 && best < 0.95 * base)
      p.predict[static_cast<std::size_t>(fap - 1)] = chosen;
  }
}

void fit_codec(CodecParams& p, std::span<const FapFrame> frames, const QuantTuning& tuning,
               bool priors) {
  check_tuning(tuning);
  fit_ranges(p, frames);
  fit_predictors(p, frames);
  if (tuning.hold > 0.5) {
    // Once more along the held closed loop, whose levels differ from plain rounding's: the
    // predictors fitted to them code it a few percent cheaper (S07: 63.5 -> 60.7 bits/frame).
    fit_ranges(p, frames, tuning);
    fit_predictors(p, frames, tuning);
    fit_ranges(p, frames, tuning);
  }
  if (priors) {
    fit_priors(p, frames, tuning);
  } else {
    p.priors.clear();
  }
}

// ---------------- Entropy models ----------------

namespace {

// MPEG-4 predictive mode: one adaptive frequency model per FAP and per intra/inter, all counts
// 1 over the range alphabet, +1 per symbol, halved (rounding up) when the total reaches 16383.
class FreqModel {
 public:
  void reset(int symbols) {
    counts_.assign(static_cast<std::size_t>(symbols), 1);
    total_ = static_cast<std::uint32_t>(symbols);
  }
  bool empty() const { return counts_.empty(); }
  void encode(ArithEncoder& enc, int s) {
    std::uint32_t lo = 0;
    for (int j = 0; j < s; ++j) lo += counts_[static_cast<std::size_t>(j)];
    enc.encode(lo, lo + counts_[static_cast<std::size_t>(s)], total_);
    update(s);
  }
  int decode(ArithDecoder& dec) {
    const std::uint32_t target = dec.target(total_);
    std::uint32_t lo = 0;
    std::size_t s = 0;
    // target < total_ always, so the scan stops inside the alphabet.
    while (s + 1 < counts_.size() && lo + counts_[s] <= target) lo += counts_[s++];
    dec.consume(lo, lo + counts_[s], total_);
    update(static_cast<int>(s));
    return static_cast<int>(s);
  }

 private:
  void update(int s) {
    ++counts_[static_cast<std::size_t>(s)];
    if (++total_ >= 16383) {
      total_ = 0;
      for (auto& c : counts_) {
        c = static_cast<std::uint16_t>((c + 1) / 2);
        total_ += c;
      }
    }
  }
  std::vector<std::uint16_t> counts_;
  std::uint32_t total_ = 0;
};

// fapstream: adaptive binary contexts. p1 is P(bit = 1) in 1/65536; the update divides by
// (n + 2) with n counting up to `limit`, so a context starts as a counting (KT-like) estimate
// and settles into an exponential window of about `limit` symbols.
struct BitCtx {
  std::uint16_t p1 = 32768;
  std::uint8_t n = 0;
  std::uint8_t limit = 30;
};

BitCtx prior(double p1, int n0, int limit) {
  BitCtx c;
  c.p1 = static_cast<std::uint16_t>(std::clamp(p1, 0.01, 0.99) * 65536.0);
  c.n = static_cast<std::uint8_t>(n0);
  c.limit = static_cast<std::uint8_t>(limit);
  return c;
}

constexpr std::uint32_t kBinTotal = 4096;

std::uint32_t p0_of(const BitCtx& c) {
  const std::uint32_t p0 = kBinTotal - (c.p1 >> 4);
  return std::clamp<std::uint32_t>(p0, 16, kBinTotal - 16);
}

void update(BitCtx& c, int bit) {
  const int target = bit ? 65535 : 0;
  const int delta = (target - static_cast<int>(c.p1)) / (static_cast<int>(c.n) + 2);
  c.p1 = static_cast<std::uint16_t>(static_cast<int>(c.p1) + delta);
  if (c.n < c.limit) ++c.n;
}

void put_bit(ArithEncoder& enc, BitCtx& c, int bit) {
  const std::uint32_t p0 = p0_of(c);
  if (bit) {
    enc.encode(p0, kBinTotal, kBinTotal);
  } else {
    enc.encode(0, p0, kBinTotal);
  }
  update(c, bit);
}

int get_bit(ArithDecoder& dec, BitCtx& c) {
  const std::uint32_t p0 = p0_of(c);
  const int bit = dec.target(kBinTotal) >= p0 ? 1 : 0;
  if (bit) {
    dec.consume(p0, kBinTotal, kBinTotal);
  } else {
    dec.consume(0, p0, kBinTotal);
  }
  update(c, bit);
  return bit;
}

// Equiprobable bits through the coder (fixed fields of FAPs 1/2 in the fapstream codec).
void put_raw(ArithEncoder& enc, std::uint32_t v, int bits) {
  for (int b = bits - 1; b >= 0; --b) {
    const std::uint32_t bit = (v >> b) & 1u;
    enc.encode(bit ? 2048 : 0, bit ? 4096 : 2048, kBinTotal);
  }
}
std::uint32_t get_raw(ArithDecoder& dec, int bits) {
  std::uint32_t v = 0;
  for (int b = 0; b < bits; ++b) {
    const std::uint32_t bit = dec.target(kBinTotal) >= 2048 ? 1u : 0u;
    dec.consume(bit ? 2048 : 0, bit ? 4096 : 2048, kBinTotal);
    v = (v << 1) | bit;
  }
  return v;
}

constexpr int kMaxExp = 15;  // magnitudes < 2^16: every range alphabet fits (<= 3721 levels)
constexpr int kClasses = 5;

int mag_class(std::int32_t prev) {
  const auto a = static_cast<std::uint32_t>(prev < 0 ? -prev : prev);
  return std::min(static_cast<int>(std::bit_width(a)), kClasses - 1);
}

// Context class of a predicted FAP's residual: the larger of the FAP's previous delta class and
// the prediction's (a large prediction means a moving region and a larger residual).
int pred_class(int cls, std::int64_t pred) {
  const auto a =
      static_cast<std::uint32_t>(std::min<std::int64_t>(pred < 0 ? -pred : pred, 1 << 20));
  const int pcl = std::min(static_cast<int>(std::bit_width(a)), kClasses - 1);
  return std::max(cls, pcl);
}

// A transform's coefficients share zero-flag and sign contexts in groups by their index k
// (0, 1, 2-3, 4-7, 8-15, 16-31, 32+): the basis orders them by variance, so the index says how
// active a coefficient is, and a shared context learns within an intra period where 50 contexts
// of their own would still be relearning (protocol 8; S07 q1 32.9 -> 30.7 bits/frame).
constexpr int kCoefGroups = 7;

int coef_group(std::size_t k) {
  return std::min(static_cast<int>(std::bit_width(k)), kCoefGroups - 1);
}

// P(bit = 1) in 1/65536 of a trained prior's index: round(65536 / (1 + exp(-(s - 32) / 6.4))),
// s = 1..63 (index 0 unused). Logistic steps of 0.16 in log-odds: the coding loss of the
// rounding is far below a bit per context over an intra period.
constexpr std::array<std::uint16_t, kMaxPriorIndex + 1> kPriorP1 = {
    0,     512,   598,   698,   815,   951,   1109,  1292,  1506,  1754,  2041,  2374,  2758,
    3202,  3713,  4299,  4971,  5739,  6611,  7600,  8714,  9964,  11357, 12899, 14595, 16444,
    18442, 20582, 22849, 25226, 27689, 30213, 32768, 35323, 37847, 40310, 42687, 44954, 47094,
    49092, 50941, 52637, 54179, 55572, 56822, 57936, 58925, 59797, 60565, 61237, 61823, 62334,
    62778, 63162, 63495, 63782, 64030, 64244, 64427, 64585, 64721, 64838, 64938, 65024};

// The index whose probability is nearest p1 (1/65536).
int nearest_prior_index(int p1) {
  int best = 1;
  for (int s = 2; s <= kMaxPriorIndex; ++s)
    if (std::abs(kPriorP1[static_cast<std::size_t>(s)] - p1) <
        std::abs(kPriorP1[static_cast<std::size_t>(best)] - p1))
      best = s;
  return best;
}

// One context's bits over a clip, as fit_priors records them.
constexpr std::uint8_t kTraceReset = 2;
struct BitTrace {
  std::uint32_t generation = ~0u;
  std::vector<std::uint8_t> bits;  // 0, 1, or kTraceReset
};

// The ideal code length (bits) of a trace whose context starts every period at `init`.
double trace_cost(const std::vector<std::uint8_t>& bits, const BitCtx& init) {
  static const std::vector<double> cost = [] {
    std::vector<double> t(kBinTotal + 1, 0.0);
    for (std::uint32_t x = 1; x <= kBinTotal; ++x) t[x] = -std::log2(x / double{kBinTotal});
    return t;
  }();
  BitCtx c = init;
  double total = 0;
  for (const std::uint8_t b : bits) {
    if (b == kTraceReset) {
      c = init;
      continue;
    }
    const std::uint32_t p0 = p0_of(c);
    total += cost[b ? kBinTotal - p0 : p0];
    update(c, b);
  }
  return total;
}

// Contexts of the fapstream coder. Index [m] is 0 for inter, 1 for intra frames.
struct FsContexts {
  BitCtx zero[2][kNumFaps][3][2];    // [m][fap][prev-delta class 0..2][previous FAP nonzero]
  BitCtx sign[2][kNumFaps][3];       // [m][fap][prev sign: none, +, -]
  BitCtx twin_same[2][kNumFaps][2];  // [m][fap][twin value zero]
  BitCtx twin_sign[2][3];            // [m][sign of the twin's value]
  BitCtx prefix[2][2][kClasses][kMaxExp + 1];  // [m][twin residual][class][position]
  BitCtx suffix[2][kMaxExp + 1][2];            // [m][exponent][first bit / others]
  BitCtx vis_same[2];                          // [0 viseme, 1 expression] inter only
  BitCtx coef_zero[2][kCoefGroups][3][2];      // as zero, per coefficient group
  BitCtx coef_sign[2][kCoefGroups][3];         // as sign, per coefficient group
  // Training only (fit_priors): every coded bit recorded by its context, a kTraceReset before
  // the first bit after each reset (intra frame); else null.
  std::unordered_map<const BitCtx*, BitTrace>* tally = nullptr;
  std::uint32_t generation = 0;  // resets so far

  void put(ArithEncoder& enc, BitCtx& ctx, int bit) {
    if (tally) {
      BitTrace& t = (*tally)[&ctx];
      if (t.generation != generation) {
        t.generation = generation;
        t.bits.push_back(kTraceReset);
      }
      t.bits.push_back(static_cast<std::uint8_t>(bit));
    }
    put_bit(enc, ctx, bit);
  }

  // The trained contexts in SessionInfo's order (kTrainedContexts of them): f(index, context).
  template <class F>
  void for_each_trained(F&& f) {
    std::size_t i = 0;
    for (auto& a : prefix)
      for (auto& b : a)
        for (auto& cl : b)
          for (BitCtx& x : cl) f(i++, x);
    for (auto& a : suffix)
      for (auto& b : a)
        for (BitCtx& x : b) f(i++, x);
    for (auto& a : coef_zero)
      for (auto& b : a)
        for (auto& cl : b)
          for (BitCtx& x : cl) f(i++, x);
    for (auto& a : coef_sign)
      for (auto& b : a)
        for (BitCtx& x : b) f(i++, x);
  }

  // The zero flag's P(nonzero): intra values are mostly nonzero; inter deltas follow the
  // previous one. cls = previous delta class 0..2, a = previously coded FAP nonzero.
  static BitCtx zero_prior(int m, int cls, int a) {
    return prior(m ? 0.6 : (cls == 0 ? (a ? 0.45 : 0.2) : (a ? 0.8 : 0.6)), 2, 30);
  }
  // The sign follows the previous delta's (cls: none, +, -).
  static BitCtx sign_prior(int cls) {
    return prior(cls == 1 ? 0.25 : (cls == 2 ? 0.75 : 0.5), cls == 0 ? 0 : 2, 30);
  }

  void reset() {
    ++generation;
    for (int m = 0; m < 2; ++m) {
      for (int f = 0; f < kNumFaps; ++f) {
        for (int c = 0; c < 3; ++c) {
          for (int a = 0; a < 2; ++a) zero[m][f][c][a] = zero_prior(m, c, a);
          sign[m][f][c] = sign_prior(c);
        }
        twin_same[m][f][0] = prior(0.85, 2, 40);
        twin_same[m][f][1] = prior(0.9, 2, 40);
      }
      for (int g = 0; g < kCoefGroups; ++g) {
        for (int c = 0; c < 3; ++c) {
          for (int a = 0; a < 2; ++a) coef_zero[m][g][c][a] = zero_prior(m, c, a);
          coef_sign[m][g][c] = sign_prior(c);
        }
      }
      for (auto& s : twin_sign[m]) s = prior(0.5, 0, 30);
      for (auto& t : prefix[m]) {
        for (int c = 0; c < kClasses; ++c) {
          for (int j = 0; j <= kMaxExp; ++j) {
            // Continue the unary exponent with a probability that falls as it passes the
            // previous delta's exponent.
            const double p = m ? 0.85 : (j + 1 < c ? 0.8 : (j + 1 == c ? 0.5 : 0.3));
            t[c][j] = prior(p, 1, 30);
          }
        }
      }
      for (auto& e : suffix[m]) {
        e[0] = prior(0.4, 0, 30);
        e[1] = prior(0.5, 0, 30);
      }
    }
    vis_same[0] = prior(0.8, 2, 30);
    vis_same[1] = prior(0.8, 2, 30);
  }
  // The defaults, then the session's trained priors (empty: none) at full confidence.
  void reset(const std::vector<std::uint8_t>& priors) {
    reset();
    if (priors.empty()) return;
    for_each_trained([&](std::size_t i, BitCtx& c) {
      if (!priors[i]) return;
      c.p1 = kPriorP1[priors[i]];
      c.n = c.limit;
    });
  }
};
// for_each_trained's order is the header's families.
static_assert(sizeof(FsContexts::prefix) == kPriorFamilyStart[1] * sizeof(BitCtx));
static_assert(sizeof(FsContexts::suffix) ==
              (kPriorFamilyStart[2] - kPriorFamilyStart[1]) * sizeof(BitCtx));
static_assert(sizeof(FsContexts::coef_zero) ==
              (kPriorFamilyStart[3] - kPriorFamilyStart[2]) * sizeof(BitCtx));
static_assert(sizeof(FsContexts::coef_sign) ==
              (kPriorFamilyStart[4] - kPriorFamilyStart[3]) * sizeof(BitCtx));
static_assert(kPriorFamilyStart[4] == kTrainedContexts);

// Magnitude >= 1: Elias-gamma binarisation (unary exponent, then the bits below the top one),
// every bit through an adaptive context.
void put_mag(ArithEncoder& enc, FsContexts& c, int m, int twin, int cls, std::uint32_t a) {
  const int k = static_cast<int>(std::bit_width(a)) - 1;
  for (int j = 0; j < k; ++j) c.put(enc, c.prefix[m][twin][cls][j], 1);
  if (k < kMaxExp) c.put(enc, c.prefix[m][twin][cls][k], 0);
  for (int b = k - 1; b >= 0; --b) {
    c.put(enc, c.suffix[m][k][b == k - 1 ? 0 : 1], static_cast<int>((a >> b) & 1u));
  }
}

bool get_mag(ArithDecoder& dec, FsContexts& c, int m, int twin, int cls, std::uint32_t& a) {
  int k = 0;
  while (k < kMaxExp && get_bit(dec, c.prefix[m][twin][cls][k])) ++k;
  a = 1;
  for (int b = k - 1; b >= 0; --b) {
    a = (a << 1) | static_cast<std::uint32_t>(get_bit(dec, c.suffix[m][k][b == k - 1 ? 0 : 1]));
  }
  return true;
}

}  // namespace

// ---------------- Codec state (shared by encoder and decoder) ----------------

class FapCodecImpl {
 public:
  explicit FapCodecImpl(const CodecParams& p) : params(p) {
    check_codec_params(p);
    for (int fap = 3; fap <= kNumFaps; ++fap) {
      const auto i = static_cast<std::size_t>(fap - 1);
      // A silent coefficient (its basis column all zeros) carries nothing: its slot is not in
      // the bitstream and its level is 0 (protocol 9).
      if (!p.mask.test(i) || is_silent(p, fap)) continue;
      faps.push_back(fap);
      twin_of[i] = coded_twin(p, fap);
    }
    group.fill(-1);
    for (std::size_t k = 0; k < p.transform.faps.size(); ++k)
      group[static_cast<std::size_t>(p.transform.faps[k] - 1)] =
          static_cast<std::int8_t>(coef_group(k));
  }

  // The zero-flag and sign contexts of FAP slot i: its own, or its coefficient group's.
  BitCtx& zero_ctx(int m, std::size_t i, int cls, int prev_nonzero) {
    const int g = group[i];
    const int c = std::min(cls, 2);
    return g >= 0 ? fs->coef_zero[m][g][c][prev_nonzero] : fs->zero[m][i][c][prev_nonzero];
  }
  BitCtx& sign_ctx(int m, std::size_t i, int sc) {
    const int g = group[i];
    return g >= 0 ? fs->coef_sign[m][g][sc] : fs->sign[m][i][sc];
  }

  void reset_models() {
    if (params.codec == CodecId::kMpeg4) {
      for (int fap : faps) {
        const auto i = static_cast<std::size_t>(fap - 1);
        intra_model[i].reset(2 * intra_range(params, fap) + 1);
        inter_model[i].reset(2 * inter_range(params, fap) + 1);
      }
    } else {
      if (!fs) fs = std::make_unique<FsContexts>();
      fs->reset(params.priors);
    }
    prev_levels.fill(0);
  }

  // Codes `lv` (the levels that took the state to `next`, whose reconstruction is `last`)
  // into `out`, then makes `next` the state; returns `intra`.
  bool write(const Levels& lv, bool intra, const ReconState& next, std::vector<std::uint8_t>& out);
  void write_mpeg4(BitWriter& bw, const Levels& lv, bool intra, const Viseme& vis,
                   const Expression& expr);
  Status read_mpeg4(BitReader& br, bool intra, Levels& lv, Viseme& vis, Expression& expr);
  void write_fs(ArithEncoder& enc, const Levels& lv, bool intra, const Viseme& vis,
                const Expression& expr);
  Status read_fs(ArithDecoder& dec, bool intra, Levels& lv, Viseme& vis, Expression& expr);

  CodecParams params;
  QuantTuning tuning;     // encoder only
  std::vector<int> faps;  // masked low-level FAPs, ascending
  Levels twin_of{};       // earlier masked twin per FAP (index fap-1), 0 if none
  std::array<std::int8_t, kNumFaps> group{};  // coefficient group per FAP slot, -1 if none
  ReconState state;
  FapFrame last;
  std::size_t last_bits = 0;
  Levels prev_levels{};  // last frame's coded delta levels (0 after an intra frame)
  FreqModel intra_model[kNumFaps], inter_model[kNumFaps];
  std::unique_ptr<FsContexts> fs;
};

// MPEG-4 frame: header bits (docs/codec.md), FAP 1/2 as fixed-width bits, then one arithmetic
// coder session over the masked low-level FAPs, flushed.
void FapCodecImpl::write_mpeg4(BitWriter& bw, const Levels& lv, bool intra, const Viseme& vis,
                               const Expression& expr) {
  bw.put(intra ? 1 : 0, 1);
  bw.put(1, 2);  // fba_object_mask: FAPs present
  if (intra) {
    bw.put(0, 1);  // is_frame_rate
    bw.put(0, 1);  // is_time_code
  }
  bw.put(0, 1);  // skip_frames
  if (intra) {
    bw.put(static_cast<std::uint32_t>(params.fap_quant), 5);
    for (int g = 1; g <= kNumFapGroups; ++g) {
      const int first = fap_group_first(g), n = fap_group_size(g);
      int count = 0;
      for (int k = 0; k < n; ++k)
        count += params.mask.test(static_cast<std::size_t>(first - 1 + k));
      bw.put(1, 1);  // marker
      const int type = count == 0 ? 0 : (count == n ? 3 : 1);
      bw.put(static_cast<std::uint32_t>(type), 2);
      if (type == 1) {
        for (int k = 0; k < n; ++k)
          bw.put(params.mask.test(static_cast<std::size_t>(first - 1 + k)), 1);
      }
    }
    bw.put(0, 1);  // gender
    bw.put(0, 1);  // coding_type: predictive
    bw.put(0, 4);  // is_i_new_max/min, is_p_new_max/min: default ranges (levels are clamped)
  }
  if (params.mask.test(0)) {
    bw.put(vis.select1, 4);
    bw.put(vis.select2, 4);
    bw.put(vis.blend, 6);
    bw.put(vis.def, 1);
  }
  if (params.mask.test(1)) {
    bw.put(expr.select1, 3);
    bw.put(expr.intensity1, 6);
    bw.put(expr.select2, 3);
    bw.put(expr.intensity2, 6);
    bw.put(expr.init_face, 1);
    bw.put(expr.def, 1);
  }
  if (faps.empty()) return;
  ArithEncoder enc(bw);
  for (int fap : faps) {
    const auto i = static_cast<std::size_t>(fap - 1);
    const int r = intra ? intra_range(params, fap) : inter_range(params, fap);
    (intra ? intra_model[i] : inter_model[i]).encode(enc, lv[i] + r);
  }
  enc.finish();
}

Status FapCodecImpl::read_mpeg4(BitReader& br, bool intra, Levels& lv, Viseme& vis,
                                Expression& expr) {
  if (br.get(1) != (intra ? 1u : 0u)) {
    return Status::failure(std::string("is_intra bit disagrees with the frame flags"));
  }
  if (br.get(2) != 1) return Status::failure("fba_object_mask is not 'FAPs only'");
  if (intra && (br.get(1) || br.get(1))) {
    return Status::failure("frame rate / time code fields are not supported");
  }
  if (br.get(1)) return Status::failure("skip_frames is not supported");
  if (intra) {
    const auto q = br.get(5);
    if (static_cast<int>(q) != params.fap_quant) {
      return Status::failure("fap_quant " + std::to_string(q) + " differs from the session's " +
                             std::to_string(params.fap_quant));
    }
    std::bitset<kNumFaps> mask;
    for (int g = 1; g <= kNumFapGroups; ++g) {
      const int first = fap_group_first(g), n = fap_group_size(g);
      if (br.get(1) != 1)
        return Status::failure("missing marker bit in group " + std::to_string(g));
      const auto type = br.get(2);
      for (int k = 0; k < n; ++k) {
        const bool on = type == 3 || ((type == 1 || type == 2) && br.get(1));
        mask.set(static_cast<std::size_t>(first - 1 + k), on);
      }
    }
    if (mask != params.mask) return Status::failure("FAP mask differs from the session's");
    br.get(1);  // gender: not used
    if (br.get(1)) return Status::failure("DCT coding_type is not supported");
    if (br.get(4)) return Status::failure("new ranges are not supported");
  }
  if (params.mask.test(0)) {
    vis.select1 = static_cast<std::uint8_t>(br.get(4));
    vis.select2 = static_cast<std::uint8_t>(br.get(4));
    vis.blend = static_cast<std::uint8_t>(br.get(6));
    vis.def = static_cast<std::uint8_t>(br.get(1));
    if (vis.select1 > 14 || vis.select2 > 14) return Status::failure("viseme_select out of 0..14");
  }
  if (params.mask.test(1)) {
    expr.select1 = static_cast<std::uint8_t>(br.get(3));
    expr.intensity1 = static_cast<std::uint8_t>(br.get(6));
    expr.select2 = static_cast<std::uint8_t>(br.get(3));
    expr.intensity2 = static_cast<std::uint8_t>(br.get(6));
    expr.init_face = static_cast<std::uint8_t>(br.get(1));
    expr.def = static_cast<std::uint8_t>(br.get(1));
    if (expr.select1 > 6 || expr.select2 > 6)
      return Status::failure("expression_select out of 0..6");
  }
  if (faps.empty()) return Status::success();
  ArithDecoder dec(br);
  for (int fap : faps) {
    const auto i = static_cast<std::size_t>(fap - 1);
    const int r = intra ? intra_range(params, fap) : inter_range(params, fap);
    lv[i] = (intra ? intra_model[i] : inter_model[i]).decode(dec) - r;
  }
  return Status::success();
}

// fapstream frame: everything through one adaptive binary arithmetic coder session.
void FapCodecImpl::write_fs(ArithEncoder& enc, const Levels& lv, bool intra, const Viseme& vis,
                            const Expression& expr) {
  FsContexts& c = *fs;
  const int m = intra ? 1 : 0;
  if (params.mask.test(0)) {
    const bool same = !intra && vis == state.viseme;
    if (!intra) c.put(enc, c.vis_same[0], same ? 1 : 0);
    if (!same) {
      put_raw(enc, vis.select1, 4);
      put_raw(enc, vis.select2, 4);
      put_raw(enc, vis.blend, 6);
      put_raw(enc, vis.def, 1);
    }
  }
  if (params.mask.test(1)) {
    const bool same = !intra && expr == state.expression;
    if (!intra) c.put(enc, c.vis_same[1], same ? 1 : 0);
    if (!same) {
      put_raw(enc, expr.select1, 3);
      put_raw(enc, expr.intensity1, 6);
      put_raw(enc, expr.select2, 3);
      put_raw(enc, expr.intensity2, 6);
      put_raw(enc, expr.init_face, 1);
      put_raw(enc, expr.def, 1);
    }
  }
  int prev_nonzero = 0;
  for (int fap : faps) {
    const auto i = static_cast<std::size_t>(fap - 1);
    const std::int32_t v = lv[i];
    const int cls = intra ? 0 : mag_class(prev_levels[i]);
    if (params.predict[i].ref[0]) {
      const std::int64_t pred = predict_level(params.predict[i], lv);
      const std::int64_t d = v - pred;
      const int pc = pred_class(cls, pred);
      c.put(enc, c.zero[m][i][std::min(pc, 2)][prev_nonzero], d != 0 ? 1 : 0);
      if (d != 0) {
        c.put(enc, c.sign[m][i][pred == 0 ? 0 : (pred > 0 ? 1 : 2)], d < 0 ? 1 : 0);
        put_mag(enc, c, m, 1, pc, static_cast<std::uint32_t>(d < 0 ? -d : d));
      }
    } else if (const int t = twin_of[i]) {
      const std::int32_t tv = lv[static_cast<std::size_t>(t - 1)];
      const bool same = v == tv;
      c.put(enc, c.twin_same[m][i][tv == 0 ? 1 : 0], same ? 1 : 0);
      if (!same) {
        const std::int32_t d = v - tv;
        c.put(enc, c.twin_sign[m][tv == 0 ? 0 : (tv > 0 ? 1 : 2)], d < 0 ? 1 : 0);
        put_mag(enc, c, m, 1, cls, static_cast<std::uint32_t>(d < 0 ? -d : d));
      }
    } else {
      c.put(enc, zero_ctx(m, i, cls, prev_nonzero), v != 0 ? 1 : 0);
      if (v != 0) {
        const std::int32_t pl = prev_levels[i];
        c.put(enc, sign_ctx(m, i, intra || pl == 0 ? 0 : (pl > 0 ? 1 : 2)), v < 0 ? 1 : 0);
        put_mag(enc, c, m, 0, cls, static_cast<std::uint32_t>(v < 0 ? -v : v));
      }
    }
    prev_nonzero = v != 0 ? 1 : 0;
  }
  enc.finish_short();  // our bitstream: the decoder reads zeros past the end
}

Status FapCodecImpl::read_fs(ArithDecoder& dec, bool intra, Levels& lv, Viseme& vis,
                             Expression& expr) {
  FsContexts& c = *fs;
  const int m = intra ? 1 : 0;
  if (params.mask.test(0)) {
    const bool same = !intra && get_bit(dec, c.vis_same[0]);
    if (same) {
      vis = state.viseme;
    } else {
      vis.select1 = static_cast<std::uint8_t>(get_raw(dec, 4));
      vis.select2 = static_cast<std::uint8_t>(get_raw(dec, 4));
      vis.blend = static_cast<std::uint8_t>(get_raw(dec, 6));
      vis.def = static_cast<std::uint8_t>(get_raw(dec, 1));
      if (vis.select1 > 14 || vis.select2 > 14)
        return Status::failure("viseme_select out of 0..14");
    }
  }
  if (params.mask.test(1)) {
    const bool same = !intra && get_bit(dec, c.vis_same[1]);
    if (same) {
      expr = state.expression;
    } else {
      expr.select1 = static_cast<std::uint8_t>(get_raw(dec, 3));
      expr.intensity1 = static_cast<std::uint8_t>(get_raw(dec, 6));
      expr.select2 = static_cast<std::uint8_t>(get_raw(dec, 3));
      expr.intensity2 = static_cast<std::uint8_t>(get_raw(dec, 6));
      expr.init_face = static_cast<std::uint8_t>(get_raw(dec, 1));
      expr.def = static_cast<std::uint8_t>(get_raw(dec, 1));
      if (expr.select1 > 6 || expr.select2 > 6)
        return Status::failure("expression_select out of 0..6");
    }
  }
  int prev_nonzero = 0;
  for (int fap : faps) {
    const auto i = static_cast<std::size_t>(fap - 1);
    const int cls = intra ? 0 : mag_class(prev_levels[i]);
    std::int64_t v = 0;
    if (params.predict[i].ref[0]) {
      const std::int64_t pred = predict_level(params.predict[i], lv);
      v = pred;
      const int pc = pred_class(cls, pred);
      if (get_bit(dec, c.zero[m][i][std::min(pc, 2)][prev_nonzero])) {
        const int neg = get_bit(dec, c.sign[m][i][pred == 0 ? 0 : (pred > 0 ? 1 : 2)]);
        std::uint32_t a = 0;
        get_mag(dec, c, m, 1, pc, a);
        v += neg ? -static_cast<std::int64_t>(a) : a;
      }
    } else if (const int t = twin_of[i]) {
      const std::int32_t tv = lv[static_cast<std::size_t>(t - 1)];
      if (get_bit(dec, c.twin_same[m][i][tv == 0 ? 1 : 0])) {
        v = tv;
      } else {
        const int neg = get_bit(dec, c.twin_sign[m][tv == 0 ? 0 : (tv > 0 ? 1 : 2)]);
        std::uint32_t a = 0;
        get_mag(dec, c, m, 1, cls, a);
        v = static_cast<std::int64_t>(tv) + (neg ? -static_cast<std::int64_t>(a) : a);
      }
    } else if (get_bit(dec, zero_ctx(m, i, cls, prev_nonzero))) {
      const std::int32_t pl = prev_levels[i];
      const int neg = get_bit(dec, sign_ctx(m, i, intra || pl == 0 ? 0 : (pl > 0 ? 1 : 2)));
      std::uint32_t a = 0;
      get_mag(dec, c, m, 0, cls, a);
      v = neg ? -static_cast<std::int64_t>(a) : a;
    }
    const int r = intra ? intra_range(params, fap) : inter_range(params, fap);
    if (v < -r || v > r) {
      return Status::failure("FAP " + std::to_string(fap) + " level " + std::to_string(v) +
                             " outside its range +-" + std::to_string(r));
    }
    lv[i] = static_cast<std::int32_t>(v);
    prev_nonzero = v != 0 ? 1 : 0;
  }
  return Status::success();
}

// ---------------- Public classes ----------------

FapFrameEncoder::FapFrameEncoder(const CodecParams& params, const QuantTuning& tuning)
    : impl_(std::make_unique<FapCodecImpl>(params)) {
  check_tuning(tuning);
  const std::size_t n = params.transform.faps.size();
  if (params.transform.analysis.size() != n * n)
    throw Error("codec: the transform has no analysis matrix (the encoder's, never sent)");
  impl_->tuning = tuning;
}
FapFrameEncoder::~FapFrameEncoder() = default;
FapFrameEncoder::FapFrameEncoder(FapFrameEncoder&&) noexcept = default;
FapFrameEncoder& FapFrameEncoder::operator=(FapFrameEncoder&&) noexcept = default;
const FapFrame& FapFrameEncoder::reconstructed() const { return impl_->last; }
const CodecParams& FapFrameEncoder::params() const { return impl_->params; }
std::size_t FapFrameEncoder::last_bit_count() const { return impl_->last_bits; }

bool FapFrameEncoder::encode(const FapFrame& frame, bool intra, std::vector<std::uint8_t>& out) {
  FapCodecImpl& s = *impl_;
  if (!s.state.valid) intra = true;
  if (intra) s.reset_models();
  Levels lv{};
  // The coder needs the previous viseme/expression, so code before updating the state.
  ReconState next = s.state;
  s.last = reconstruct(s.params, frame, intra, next, &lv, s.tuning);
  return s.write(lv, intra, next, out);
}

bool FapFrameEncoder::encode_following(const FapFrameEncoder& leader, bool intra,
                                       std::vector<std::uint8_t>& out) {
  FapCodecImpl& s = *impl_;
  const ReconState& lead = leader.impl_->state;
  if (!(leader.impl_->params == s.params)) throw Error("codec: the leader's params differ");
  if (!lead.valid) throw Error("codec: the leader has coded no frame");
  if (!s.state.valid) intra = true;
  if (intra) s.reset_models();
  // The levels that land exactly on the leader's state: its coefficients (a transform), its
  // values on the quantiser grid (every other FAP), each as it stands or as the change from
  // ours; clamped to the ranges like any level.
  Levels lv{};
  for (int fap : s.faps) {
    const auto i = static_cast<std::size_t>(fap - 1);
    const int r = intra ? intra_range(s.params, fap) : inter_range(s.params, fap);
    std::int64_t l = 0;
    if (!s.params.transform.empty() && is_transformed(s.params, fap)) {
      l = std::int64_t{lead.coef[i]} - (intra ? 0 : s.state.coef[i]);
    } else {
      l = quantise(static_cast<double>(lead.value[i]) - (intra ? 0.0 : s.state.value[i]),
                   fap_step(fap, s.params.fap_quant));
    }
    lv[i] = static_cast<std::int32_t>(clampv<std::int64_t>(l, -r, r));
  }
  ReconState next = s.state;
  s.last = apply_levels(s.params, lv, intra, lead.viseme, lead.expression, next);
  return s.write(lv, intra, next, out);
}

bool FapCodecImpl::write(const Levels& lv, bool intra, const ReconState& next,
                         std::vector<std::uint8_t>& out) {
  FapCodecImpl& s = *this;
  out.clear();
  BitWriter bw(out);
  if (s.params.codec == CodecId::kMpeg4) {
    s.write_mpeg4(bw, lv, intra, s.last.viseme, s.last.expression);
  } else {
    ArithEncoder enc(bw);
    s.write_fs(enc, lv, intra, s.last.viseme, s.last.expression);
  }
  s.last_bits = bw.bit_count();
  bw.finish();
  // The decoder reads zero bits past the end, so trailing zero bytes carry nothing.
  while (!out.empty() && out.back() == 0) out.pop_back();
  s.state = next;
  for (int fap : s.faps) {
    const auto i = static_cast<std::size_t>(fap - 1);
    s.prev_levels[i] = intra ? 0 : lv[i];
  }
  return intra;
}

FapFrameDecoder::FapFrameDecoder(const CodecParams& params)
    : impl_(std::make_unique<FapCodecImpl>(params)) {}
FapFrameDecoder::~FapFrameDecoder() = default;
FapFrameDecoder::FapFrameDecoder(FapFrameDecoder&&) noexcept = default;
FapFrameDecoder& FapFrameDecoder::operator=(FapFrameDecoder&&) noexcept = default;
bool FapFrameDecoder::has_state() const { return impl_->state.valid; }
const CodecParams& FapFrameDecoder::params() const { return impl_->params; }

Status FapFrameDecoder::decode(std::span<const std::uint8_t> payload, bool intra, FapFrame& out) {
  FapCodecImpl& s = *impl_;
  if (!intra && !s.state.valid) return Status::failure("inter frame before the first intra frame");
  if (payload.size() > kMaxFapCodecPayload) return Status::failure("codec payload too large");
  if (intra) s.reset_models();
  Levels lv{};
  Viseme vis = s.state.viseme;
  Expression expr = s.state.expression;
  BitReader br(payload);
  Status st;
  if (s.params.codec == CodecId::kMpeg4) {
    st = s.read_mpeg4(br, intra, lv, vis, expr);
  } else {
    ArithDecoder dec(br);
    st = s.read_fs(dec, intra, lv, vis, expr);
  }
  if (!st) {
    // Contexts were partly updated: resynchronise at the next intra frame.
    s.state.valid = false;
    st.reason = std::string(codec_name(s.params.codec)) + " codec: " + st.reason;
    return st;
  }
  out = apply_levels(s.params, lv, intra, vis, expr, s.state);
  for (int fap : s.faps) {
    const auto i = static_cast<std::size_t>(fap - 1);
    s.prev_levels[i] = intra ? 0 : lv[i];
  }
  return st;
}

// ---------------- Trained priors ----------------

std::uint16_t prior_probability(int s) {
  if (s < 1 || s > kMaxPriorIndex)
    throw Error("codec: prior index " + std::to_string(s) + " outside 1..63");
  return kPriorP1[static_cast<std::size_t>(s)];
}

int default_prior_index(std::size_t i) {
  static const std::vector<int> table = [] {
    std::vector<int> t(kTrainedContexts);
    auto c = std::make_unique<FsContexts>();
    c->reset();
    c->for_each_trained([&](std::size_t k, BitCtx& x) { t[k] = nearest_prior_index(x.p1); });
    return t;
  }();
  if (i >= table.size()) throw Error("codec: trained context " + std::to_string(i) + " of 510");
  return table[i];
}

std::vector<double> prior_costs(const CodecParams& p, std::span<const FapFrame> frames,
                                const QuantTuning& tuning, double* plain_bits) {
  check_tuning(tuning);
  if (p.codec != CodecId::kFapstream) throw Error("codec: only the fapstream codec has priors");
  CodecParams plain = p;
  plain.priors.clear();
  std::unordered_map<const BitCtx*, BitTrace> tally;
  FapFrameEncoder enc(plain, tuning);
  enc.impl_->fs = std::make_unique<FsContexts>();
  enc.impl_->fs->tally = &tally;
  std::vector<std::uint8_t> out;
  double bits = 0;
  for (std::size_t k = 0; k < frames.size(); ++k) {
    enc.encode(frames[k], is_intra_index(k, plain.intra_period), out);
    bits += 8.0 * static_cast<double>(out.size());
  }
  if (plain_bits) *plain_bits = bits;
  // The symbols a context codes do not depend on its probabilities, so each context's trace
  // gives the exact ideal cost of any starting state.
  std::vector<double> cost(kTrainedContexts * (kMaxPriorIndex + 1), 0.0);
  FsContexts defaults;
  defaults.reset();
  std::vector<BitCtx> def;
  defaults.for_each_trained([&](std::size_t, BitCtx& c) { def.push_back(c); });
  enc.impl_->fs->for_each_trained([&](std::size_t i, BitCtx& c) {
    const auto it = tally.find(&c);
    if (it == tally.end()) return;
    double* row = &cost[i * (kMaxPriorIndex + 1)];
    row[0] = trace_cost(it->second.bits, def[i]);
    for (int s = 1; s <= kMaxPriorIndex; ++s) {
      BitCtx init = def[i];
      init.p1 = kPriorP1[static_cast<std::size_t>(s)];
      init.n = init.limit;
      row[s] = trace_cost(it->second.bits, init);
    }
  });
  return cost;
}

// What one trained prior costs in SessionInfo, about: its flag and its index's distance.
constexpr double kPriorEntryBits = 8.0;

void fit_priors(CodecParams& p, std::span<const FapFrame> frames, const QuantTuning& tuning) {
  check_tuning(tuning);
  p.priors.clear();
  if (p.codec != CodecId::kFapstream || frames.empty()) return;
  if (!p.transform.empty() && p.transform.analysis.empty()) return;  // a decoder's params
  auto info_bits = [](const CodecParams& c) {
    SessionInfo info;
    info.codec = c;
    return 8.0 * static_cast<double>(encode_session_info(info).size());
  };
  auto code = [&](const CodecParams& c) {
    FapFrameEncoder enc(c, tuning);
    std::vector<std::uint8_t> out;
    double bits = 0;
    for (std::size_t k = 0; k < frames.size(); ++k) {
      enc.encode(frames[k], is_intra_index(k, c.intra_period), out);
      bits += 8.0 * static_cast<double>(out.size());
    }
    return bits + info_bits(c);
  };
  // Per context the index that codes its trace cheapest, kept when it saves more than its
  // SessionInfo entry costs. The trace's pass also gives the plain coding's bits.
  double plain_bits = 0;
  const std::vector<double> cost = prior_costs(p, frames, tuning, &plain_bits);
  CodecParams trained = p;
  trained.priors.assign(kTrainedContexts, 0);
  for (std::size_t i = 0; i < kTrainedContexts; ++i) {
    const double* row = &cost[i * (kMaxPriorIndex + 1)];
    double best = row[0] - kPriorEntryBits;
    for (int s = 1; s <= kMaxPriorIndex; ++s)
      if (row[s] < best) {
        best = row[s];
        trained.priors[i] = static_cast<std::uint8_t>(s);
      }
  }
  if (std::none_of(trained.priors.begin(), trained.priors.end(), [](auto x) { return x; })) return;
  // SessionInfo's priors cost ~100 bytes: a clip of a few intra periods may not pay them back.
  if (code(trained) < plain_bits + info_bits(p)) p.priors = std::move(trained.priors);
}

}  // namespace fapstream
