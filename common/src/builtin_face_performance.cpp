// The built-in face's scripted performance: events (syllables, blinks, brow raises, smiles,
// saccades) drawn from a seeded splitmix64, summed per frame, clamped, rounded.
#include <algorithm>
#include <array>
#include <cmath>
#include <iterator>
#include <utility>
#include <vector>

#include "builtin_face_internal.hpp"
#include "fapstream/common/builtin_face.hpp"
#include "fapstream/common/error.hpp"

namespace fapstream {
namespace {

using builtin_detail::smooth01;
using builtin_detail::SplitMix;
constexpr double kPi = 3.14159265358979323846;

struct Event {
  double t0, dur;
  int type;
  double amp, a2;
  // Per FAP: its own gain, timing shift (s) and, for the lower lip following the jaw, ratio
  // factor. No two FAPs are driven in a fixed proportion: a joint least-squares fit of the
  // FAP fields (FAT analysis) needs them decorrelated.
  std::array<float, kNumFaps + 1> gain{}, shift{}, follow{};
  // Long events (brows, smiles): a per-FAP wobble (Hz, phase) so held shapes are not rigid.
  std::array<float, kNumFaps + 1> wobble_hz{}, wobble_phase{};
};

constexpr std::pair<int, int> kCornerPairs[] = {{6, 53}, {7, 54}, {12, 59}, {13, 60}};
bool is_corner_fap(int fap) {
  for (const auto& [inner, outer] : kCornerPairs)
    if (fap == inner || fap == outer) return true;
  return false;
}

Event make_event(SplitMix& rng, double t0, double dur, int type) {
  Event e{t0, dur, type, rng.range(0.4, 1.0), rng.sym(), {}, {}, {}, {}, {}};
  for (std::size_t f = 0; f <= std::size_t(kNumFaps); ++f) {
    e.gain[f] = float(rng.range(0.35, 1.0));
    e.shift[f] = float(rng.range(-0.18, 0.18) * dur);
    e.follow[f] = float(rng.range(0.7, 1.05));
    e.wobble_hz[f] = float(rng.range(0.4, 1.4));
    e.wobble_phase[f] = float(rng.range(0, 2 * kPi));
  }
  return e;
}

// sin^2 bell over [t0, t0 + dur].
double bell(double t, const Event& e) {
  const double s = (t - e.t0) / e.dur;
  if (s <= 0 || s >= 1) return 0;
  const double v = std::sin(kPi * s);
  return v * v;
}
// Smooth plateau with ramps of `ramp` (fraction of the duration).
double plateau(double t, const Event& e, double ramp) {
  const double s = (t - e.t0) / e.dur;
  if (s <= 0 || s >= 1) return 0;
  return smooth01(s / ramp) * smooth01((1 - s) / ramp);
}

std::vector<Event> schedule(SplitMix& rng, double length, double gap_lo, double gap_hi,
                            double dur_lo, double dur_hi, int types, double start) {
  std::vector<Event> out;
  for (double t = start + rng.range(0, gap_hi - gap_lo); t < length;) {
    const double dur = rng.range(dur_lo, dur_hi);
    out.push_back(make_event(rng, t, dur, int(rng.uniform() * types)));
    t += dur + rng.range(gap_lo, gap_hi);
  }
  return out;
}

// Calibration: slots of one short pulse per cluster. FAPs of one cluster overlap on the skin,
// so they pulse in different slots (alone in their region); clusters are far apart (mouth, left
// and right eye + brow + lid-cheek, ears, eyeballs). Mirror FAPs never share a slot; signs and
// amplitudes are random per pulse.
// Mouth slots: one FAP, or a mirror pair whose fields are far enough apart not to overlap.
constexpr std::array<int, 2> kMouthSlots[] = {
    {3, 0},  {4, 0},  {5, 0},  {14, 0},  {15, 0},  {16, 0},  {17, 0},  {18, 0}, {51, 0},
    {52, 0}, {63, 0}, {64, 0}, {8, 0},   {9, 0},   {10, 0},  {11, 0},  {55, 0}, {56, 0},
    {57, 0}, {58, 0}, {6, 7},  {12, 13}, {53, 54}, {59, 60}, {39, 40}, {61, 62}};
constexpr int kEyeLeft[] = {19, 21, 31, 33, 35, 37, 41};
constexpr int kEyeRight[] = {22, 38, 20, 32, 42, 34, 36};
constexpr int kEyeballs[] = {23, 26, 25, 24};  // one eyeball FAP per slot
constexpr int kEars[][2] = {{65, 67}, {68, 66}};
constexpr int kCalibrationSlots = int(std::size(kMouthSlots));

std::vector<int> calibration_slot(int s) {
  std::vector<int> faps;
  for (int fap : kMouthSlots[s])
    if (fap) faps.push_back(fap);
  faps.push_back(kEyeLeft[std::size_t(s) % std::size(kEyeLeft)]);
  faps.push_back(kEyeRight[std::size_t(s) % std::size(kEyeRight)]);
  faps.push_back(kEyeballs[s % 4]);
  for (const auto& c : kEars) faps.push_back(c[s % 2]);
  return faps;
}

// Vertical motion of the lower-lip FDPs (and the chin boss 2.10) under the jaw's rigid motion,
// per unit of chin drop (seed 1; the seed changes it by a few percent, `follow` by more). The
// rig's open_jaw leaves these points to their own FAPs (MPEG-4), so speech drives them too.
constexpr std::pair<int, double> kJawFollow[] = {{5, 1.47},  {10, 1.13}, {11, 1.13}, {52, 1.42},
                                                 {57, 1.39}, {58, 1.39}, {18, 1.19}};

}  // namespace

FapSequence make_builtin_performance(const BuiltinFace& face, double seconds, double fps,
                                     std::uint64_t seed) {
  if (!(seconds > 0) || !std::isfinite(seconds) || !(fps > 0) || !std::isfinite(fps))
    throw Error("built-in performance: seconds and fps must be positive");
  const double frames_d = std::round(seconds * fps);
  if (frames_d > 10'000'000) throw Error("built-in performance: too many frames");
  const std::size_t n = std::max<std::size_t>(1, std::size_t(frames_d));
  SplitMix rng(seed * 0xD1B54A32D192ED03ull + 0xABCDEFull);

  // Calibration section first when the clip is long enough (>= 7.8 s at 25 fps).
  const std::size_t slot_frames = std::max<std::size_t>(3, std::size_t(std::lround(0.12 * fps)));
  std::size_t n_cal = std::size_t(kCalibrationSlots) * slot_frames;
  if (2 * n < 5 * n_cal) n_cal = 0;
  std::vector<std::vector<std::pair<int, double>>> cal(n_cal ? std::size_t(kCalibrationSlots) : 0);
  for (std::size_t s = 0; s < cal.size(); ++s)
    for (int fap : calibration_slot(int(s))) {
      const auto r = builtin_fap_range(face, fap);
      // A mirror pair pulses in opposite directions: they co-move in smiles and speech.
      const bool pair_second = kMouthSlots[s][1] == fap;
      const bool negative = pair_second ? cal[s][0].second > 0 : rng.uniform() < 0.5;
      const double end = (r[0] < 0 && negative) ? r[0] : r[1];
      const bool eyeball = fap >= 23 && fap <= 26;  // fewer pulses: larger ones
      // Alone, the lip corners fold the skin between 2.4 and 8.3 beyond ~35% of their range,
      // the jaw (lower lip held by its own FAPs) beyond ~30%, the other lip FAPs beyond ~60%.
      const bool mouth = fap <= 18 || (fap >= 51 && fap <= 60);
      const double a = eyeball                 ? rng.range(0.6, 0.9)
                       : is_corner_fap(fap)    ? rng.range(0.2, 0.3)
                       : fap == 3 || fap == 15 ? rng.range(0.2, 0.28)
                       : mouth                 ? rng.range(0.3, 0.5)
                                               : rng.range(0.45, 0.8);
      cal[s].push_back({fap, end * a});
    }
  const double len = double(n - n_cal) / fps;  // the performance proper

  // Speech: words of 2..5 syllables; syllable types open (a), spread (e/i), round (o/u),
  // closed (m/b/p).
  std::vector<Event> syl;
  for (double t = 0.35; t < len;) {
    const int count = 2 + int(rng.uniform() * 4);
    for (int k = 0; k < count && t < len; ++k) {
      const double dur = rng.range(0.16, 0.30);
      syl.push_back(make_event(rng, t, dur, int(rng.uniform() * 4)));
      t += dur * 0.8;  // syllables overlap a little, like coarticulation
    }
    t += rng.range(0.15, 0.5) + (rng.uniform() < 0.2 ? 0.6 : 0.0);
  }
  const auto blinks = schedule(rng, len, 2.0, 4.5, 0.18, 0.30, 1, 0.5);
  const auto brows = schedule(rng, len, 1.5, 4.5, 0.8, 1.5, 3, 0.6);
  auto smiles = schedule(rng, len, 2.0, 5.0, 1.2, 2.5, 1, 1.0);
  for (Event& e : smiles) e.amp = 0.6 + 0.4 * e.amp;  // deliberate expressions, not hints
  const auto saccades = schedule(rng, len, 0.3, 1.2, 0.06, 0.06, 1, 0.3);
  const auto turns = schedule(rng, len, 1.0, 3.0, 1.5, 3.0, 2, 0.5);  // look left / right
  // Continuous channels: two sines each, head slow (0.08-0.45 Hz), the small ones faster.
  std::array<double, 32> ph{}, fr{};
  for (std::size_t k = 0; k < ph.size(); ++k)
    ph[k] = rng.range(0, 2 * kPi), fr[k] = k < 10 ? rng.range(0.08, 0.45) : rng.range(0.2, 0.8);
  // Per saccade: common gaze target, and per eye a vergence / pitch offset.
  std::vector<std::array<double, 4>> gaze_target;
  for (std::size_t k = 0; k < saccades.size(); ++k) {
    const double yaw = rng.range(-18000, 18000), pitch = rng.range(-12000, 12000);
    gaze_target.push_back({yaw + rng.range(-5000, 5000), yaw - rng.range(-5000, 5000),
                           pitch + rng.range(-2500, 2500), pitch + rng.range(-2500, 2500)});
  }
  // Winks: one eye closes much less on about a quarter of the blinks.
  std::vector<std::array<double, 2>> blink_eye;
  for (std::size_t k = 0; k < blinks.size(); ++k) {
    std::array<double, 2> g{rng.range(0.8, 1.0), rng.range(0.8, 1.0)};
    if (rng.uniform() < 0.25) g[rng.uniform() < 0.5 ? 0 : 1] *= rng.range(0.0, 0.4);
    blink_eye.push_back(g);
  }

  FapSequence seq;
  seq.name = "fapstream_builtin";
  seq.fps = fps;
  seq.frames.resize(n);
  seq.head_translation.resize(n);
  for (std::size_t f = 0; f < n; ++f) {
    std::array<double, kNumFaps + 1> v{};
    FapFrame& fr_out = seq.frames[f];
    if (f < n_cal) {
      // sin^2 pulse per slot: 0 on the slot's first frame (frame 0 is neutral).
      const std::size_t s = f / slot_frames, j = f % slot_frames;
      const double b = std::pow(std::sin(kPi * double(j) / double(slot_frames)), 2);
      for (const auto& [fap, value] : cal[s]) v[std::size_t(fap)] = value * b;
      for (int fap : face.supported_faps)
        fr_out.set(fap, float(std::round(v[std::size_t(fap)])) + 0.f);  // + 0.f: no negative zero
      seq.head_translation[f] = glm::vec3(0.f);
      continue;
    }
    const double t = double(f - n_cal) / fps;
    const double env = smooth01(t / 0.4);  // the performance starts from the neutral face
    auto sn = [&](int k, double scale) {
      const auto a = std::size_t(2 * k), b = a + 1;
      return scale * (0.75 * std::sin(2 * kPi * fr[a] * t + ph[a]) +
                      0.45 * std::sin(2 * kPi * fr[b] * t + ph[b]));
    };
    // FAP `fap`'s share of event e: base x amplitude x its own gain, at its own timing.
    auto add_bell = [&](const Event& e, int fap, double base) {
      const auto k = std::size_t(fap);
      v[k] += base * e.amp * e.gain[k] * bell(t - e.shift[k], e);
    };
    auto add_plateau = [&](const Event& e, int fap, double base, double gain_scale) {
      const auto k = std::size_t(fap);
      const double wobble =
          1 + 0.3 * std::sin(2 * kPi * e.wobble_hz[k] * (t - e.t0) + e.wobble_phase[k]);
      v[k] += base * e.amp * (1 - gain_scale * (1 - e.gain[k])) * wobble *
              plateau(t - e.shift[k], e, 0.3);
    };
    for (const Event& e : syl) {
      if (t < e.t0 - e.dur || t > e.t0 + 2 * e.dur) continue;
      static constexpr double kJaw[] = {480, 200, 220, 50};
      const double jaw = kJaw[e.type] * e.amp * (0.5 + 0.5 * e.gain[3]);
      v[3] += jaw * bell(t - e.shift[3], e);
      // The lower lip and the chin boss follow the jaw down, each with its own ratio and lag.
      for (const auto& [fap, ratio] : kJawFollow) {
        const auto k = std::size_t(fap);
        v[k] -= ratio * e.follow[k] * jaw * bell(t - e.shift[k], e);
      }
      switch (e.type) {
        case 0:  // open: upper lip up a little
          for (int k : {4, 51}) add_bell(e, k, -40);
          for (int k : {8, 9, 55, 56}) add_bell(e, k, -30);
          break;
        case 1:  // spread
          for (int k : {6, 7, 53, 54}) add_bell(e, k, 120);
          for (int k : {12, 13, 59, 60}) add_bell(e, k, 40);
          break;
        case 2:  // round
          for (int k : {16, 17}) add_bell(e, k, 250);
          for (int k : {6, 7, 53, 54}) add_bell(e, k, -150);
          break;
        default:  // closed: lips pressed against the small jaw drop
          for (int k : {4, 51}) add_bell(e, k, 60);
          for (int k : {8, 9, 55, 56}) add_bell(e, k, 40);
          for (int k : {5, 52}) add_bell(e, k, 150);
          for (int k : {10, 11, 57, 58}) add_bell(e, k, 100);
          break;
      }
    }
    for (std::size_t k = 0; k < blinks.size(); ++k) {
      const Event& e = blinks[k];
      for (int eye = 0; eye < 2; ++eye) {
        const int upper = 19 + eye, lower = 21 + eye;
        const double s = (t - e.t0 - std::abs(e.shift[std::size_t(upper)]) * 0.2) / e.dur;
        if (s <= 0 || s >= 1) continue;
        const double p = s < 0.4 ? smooth01(s / 0.4) : 1 - smooth01((s - 0.4) / 0.6);  // fast close
        v[std::size_t(upper)] += 1000 * p * blink_eye[k][std::size_t(eye)];
        v[std::size_t(lower)] +=
            150 * p * blink_eye[k][std::size_t(eye)] * e.gain[std::size_t(lower)];
      }
    }
    for (const Event& e : brows) {
      if (e.type < 2) {  // raise, sometimes one-sided-ish
        const double l = 1 + 0.3 * e.a2, r = 1 - 0.3 * e.a2;
        add_plateau(e, 31, 200 * l, 1), add_plateau(e, 32, 200 * r, 1);
        add_plateau(e, 33, 220 * l, 1), add_plateau(e, 34, 220 * r, 1);
        add_plateau(e, 35, 150 * l, 1), add_plateau(e, 36, 150 * r, 1);
        add_plateau(e, 65, 40, 1), add_plateau(e, 66, 40, 1);
      } else {  // frown
        add_plateau(e, 31, -120, 1), add_plateau(e, 32, -120, 1);
        add_plateau(e, 33, -50, 1), add_plateau(e, 34, -50, 1);
        add_plateau(e, 37, 100, 1), add_plateau(e, 38, 100, 1);
        add_plateau(e, 61, 40, 1), add_plateau(e, 62, 40, 1);
      }
    }
    for (const Event& e : smiles) {
      // Corners: gains 0.35..1 with the wobble (smirks too); cheeks and lids more symmetric.
      for (int k : {12, 13, 59, 60}) add_plateau(e, k, 220, 1);
      for (int k : {6, 7, 53, 54}) add_plateau(e, k, 120, 1);
      for (int k : {41, 42}) add_plateau(e, k, 220, 0.7);
      for (int k : {21, 22}) add_plateau(e, k, 150, 0.7);
      for (int k : {61, 62, 39, 40}) add_plateau(e, k, 40, 1);
      add_plateau(e, 63, 30, 1);
    }
    // Gaze: step to each saccade's target over 60 ms and hold; the upper lids follow pitch.
    std::array<double, 4> gaze{};
    for (std::size_t k = 0; k < saccades.size(); ++k) {
      const double s = smooth01((t - saccades[k].t0) / saccades[k].dur);
      for (std::size_t c = 0; c < 4; ++c) gaze[c] += (gaze_target[k][c] - gaze[c]) * s;
    }
    v[23] = gaze[0], v[24] = gaze[1], v[25] = gaze[2], v[26] = gaze[3];
    v[19] += 0.004 * gaze[2], v[20] += 0.004 * gaze[3];
    // Head: slow turns, nods and tilts; small jaw, nose and ear motion.
    v[49] = sn(0, 9000) + sn(1, 5000);
    for (const Event& e : turns)
      v[49] += (e.type ? 1 : -1) * (14000 + 8000 * e.amp) * plateau(t, e, 0.3);
    v[48] = sn(2, 8000) + sn(3, 4000);
    v[50] = sn(4, 5000);
    v[14] += 40 + sn(5, 35);
    v[15] += sn(6, 40);
    v[64] += sn(7, 25);
    v[67] += sn(8, 20), v[68] += sn(10, 20);
    v[65] += sn(11, 15);
    v[63] += sn(9, 15);
    v[39] += sn(12, 15), v[40] += sn(13, 15), v[61] += sn(14, 12), v[62] += sn(15, 12);
    for (int fap : face.supported_faps) {
      const auto range = builtin_fap_range(face, fap);
      double x = std::clamp(v[std::size_t(fap)] * env, double(range[0]), double(range[1]));
      if (fap >= 48 && fap <= 50) x = std::clamp(x, -30000.0, 30000.0);  // |head angle| <= 0.3 rad
      fr_out.set(fap, float(std::round(x)) + 0.f);                       // + 0.f: no negative zero
    }
    seq.head_translation[f] = glm::vec3(float(0.004 * env * std::sin(2 * kPi * 0.11 * t + ph[1])),
                                        float(0.003 * env * std::sin(2 * kPi * 0.17 * t + ph[2])),
                                        float(0.005 * env * std::sin(2 * kPi * 0.08 * t + ph[3])));
  }
  return seq;
}

}  // namespace fapstream
