// The FAP frame codecs that fill FapFrame payloads: `mpeg4` (ISO 14496-2 predictive mode, the
// anchor) and `fapstream` (default). Both share one quantiser, so for the same parameters they
// reconstruct identical values; docs/codec.md describes the bitstreams and design.
//
// Units: FAP values are in their own FAP unit (FAPU for translations, AU = 1e-5 rad for
// rotations), as in FapFrame. Reconstructed values are integer multiples of the step
// QP[i] x fap_quant (QP = fap_info(i).quant_step).
#pragma once
#include <array>
#include <bitset>
#include <cstdint>
#include <memory>
#include <span>
#include <string>
#include <vector>

#include "fapstream/common/fap_frame.hpp"
#include "fapstream/protocol/wire.hpp"

namespace fapstream {

// Cross-FAP prediction (fapstream codec only): FAP i's level is predicted from the levels of
// up to two FAPs coded before it in the same frame (ref < i), pred = (g0 l[r0] + g1 l[r1] +
// 128) >> 8 with gains in 1/256 (|g| <= kMaxPredictGain), and only the residual is coded. The
// lip contours' and the eyelids' FAPs move together in real captures. ref[0] == 0: none.
struct FapPredictor {
  std::array<std::uint8_t, 2> ref{};
  std::array<std::int16_t, 2> gain{};
  bool operator==(const FapPredictor&) const = default;
};
inline constexpr int kMaxPredictGain = 1024;  // 4.0

// Transform coding (fapstream codec only; docs/codec.md "Transform"): the FAPs in `faps`
// (n of them, ascending, in the mask) are not quantised one by one; the encoder codes n
// integer coefficient levels instead, one in the slot of each of these FAPs (slot k is the
// slot of faps[k]), and the reconstruction of FAP faps[j] is
//   value_j = (sum_k basis[j * n + k] * coef_k) / 2^kTransformShift
// in FAP units: the sum in int64, the quotient a multiple of 1/256 unit, exact in double and
// rounded to the nearest float (exact below 2^15 units), so every decoder agrees bit for bit.
// Transformed FAPs thus carry fractions (since protocol 7); scalar-coded FAPs are whole units
// (reconstruct rounds their input first). coef_k is the coefficient's level (intra frames) or
// the running sum of its delta levels (inter frames).
// So `basis` is FAP units per coefficient level in 1/2^kTransformShift. The encoder fits it
// to the model's mesh metric and the session's motion (fit_transform, encoder/tuning.hpp):
// one coefficient step moves the mesh about equally in every direction and most of the
// session's motion lies in a few coefficients. `analysis` is the encoder's forward matrix
// (coefficient levels per FAP unit, n x n, row k = coefficient k): never sent, empty on the
// decoder side; the encoder needs it (FapFrameEncoder refuses a transform without it).
inline constexpr int kTransformShift = 8;
inline constexpr std::int32_t kMaxTransformEntry = 1 << 24;  // |basis| bound (16.7M / 256 units)
// Largest power of two a basis column is sent over (SessionInfo, docs/protocol.md).
inline constexpr int kMaxBasisShift = 24;
// Largest coefficient range (levels): the fapstream coder's magnitudes reach 65535.
inline constexpr int kMaxCoefRange = 32767;
struct FapTransform {
  std::vector<std::uint8_t> faps;
  std::vector<std::int32_t> basis;
  std::vector<double> analysis;
  bool empty() const { return faps.empty(); }
  // The bitstream's content: the analysis matrix is the encoder's own.
  bool operator==(const FapTransform& o) const { return faps == o.faps && basis == o.basis; }
};

// Session-trained context priors (fapstream codec only, protocol 9; docs/codec.md "Trained
// priors"): the state every intra frame restores in the coder's shared contexts (the
// magnitudes' unary prefixes and suffix bits, the coefficient groups' zero flags and signs), in
// the fixed order of docs/protocol.md. Each entry is 0 (the protocol's default prior) or a
// probability index s in 1..kMaxPriorIndex: P(bit = 1) = prior_probability(s) / 65536, at full
// confidence (the context adapts over its window from there).
inline constexpr std::size_t kTrainedContexts = 510;
inline constexpr int kMaxPriorIndex = 63;
// The four families of trained contexts, in order (SessionInfo gives each its own "trained"
// flag context): the magnitudes' prefixes [0, 320), their suffixes [320, 384), the coefficient
// groups' zero flags [384, 468) and signs [468, 510).
inline constexpr std::size_t kPriorFamilies = 4;
inline constexpr std::array<std::size_t, kPriorFamilies + 1> kPriorFamilyStart = {0, 320, 384, 468,
                                                                                  510};
// The family 0..3 of trained context i (0..509).
constexpr int prior_family(std::size_t i) {
  int f = 0;
  while (f + 1 < static_cast<int>(kPriorFamilies) &&
         i >= kPriorFamilyStart[static_cast<std::size_t>(f + 1)])
    ++f;
  return f;
}
// P(bit = 1) in 1/65536 of index s (1..63): round(65536 / (1 + exp(-(s - 32) / 6.4))), a
// table (no libm on the decode path). Throws Error outside 1..63.
std::uint16_t prior_probability(int s);
// The index 1..63 nearest the protocol's default P(bit = 1) of trained context i (0..509):
// what SessionInfo codes the trained index against. Throws Error for i out of range.
int default_prior_index(std::size_t i);

struct CodecParams {
  CodecId codec = CodecId::kFapstream;
  int fap_quant = 1;           // global quantiser 1..31 (kMaxFapQuant)
  int intra_period = 50;       // frames between intra frames, 1..65535 (the session decides intra)
  std::bitset<kNumFaps> mask;  // FAPs coded in every frame (bit n-1 = FAP n); FAPs 1/2 included
  // Per-FAP symbol ranges in quantiser levels at fap_quant 1 (index fap-1): 0 = the FAP
  // table's default (see intra_range below), else a multiple of kRangeDelta up to
  // kMaxRange. fit_ranges() sets them so that a sequence is coded without clamping.
  std::array<std::uint16_t, kNumFaps> intra_max{};
  std::array<std::uint16_t, kNumFaps> inter_max{};
  // Per-FAP predictors (index fap-1); fapstream codec only, all empty for mpeg4.
  std::array<FapPredictor, kNumFaps> predict{};
  // Transform coding of some FAPs (fapstream codec only); empty = every FAP on its own. A
  // transformed FAP's slot has no predictor, no twin, and its ranges (intra_max/inter_max,
  // both set, 1..kMaxCoefRange) are the coefficient's, in levels, not divided by fap_quant.
  FapTransform transform;
  // Trained priors (fapstream codec only): empty, or kTrainedContexts indices 0..63 (above).
  std::vector<std::uint8_t> priors;
  auto operator==(const CodecParams& o) const {
    return codec == o.codec && fap_quant == o.fap_quant && intra_period == o.intra_period &&
           mask == o.mask && intra_max == o.intra_max && inter_max == o.inter_max &&
           predict == o.predict && transform == o.transform && priors == o.priors;
  }
};

// Throws Error("codec: <reason>") for an unknown codec id, fap_quant outside 1..31, an intra
// period outside 1..65535, an empty mask, a range override that is not a multiple of
// kRangeDelta in [0, kMaxRange] (or set for FAP 1/2), or a predictor that is set for the mpeg4
// codec, for a FAP outside 3..68 or the mask, refers to a FAP not before it in the mask (or
// twice), or has a gain beyond +-kMaxPredictGain; or a transform that is set for the mpeg4
// codec, names a FAP twice, out of order, outside 3..68 or the mask, has a basis that is not
// n x n or an entry beyond +-kMaxTransformEntry, an analysis matrix that is neither empty nor
// n x n, a transformed FAP without both range overrides, or a predictor on or from one; or
// priors that are set for the mpeg4 codec, are neither empty nor kTrainedContexts long, or
// hold an index beyond kMaxPriorIndex.
void check_codec_params(const CodecParams& params);
// True when FAP `fap` (1..68) is carried by params.transform.
bool is_transformed(const CodecParams& params, int fap);
// True when `fap` is transformed and its slot's coefficient is silent: its basis column is all
// zeros, so it carries nothing and is not in the bitstream (its level is always 0; protocol 9).
// The encoder sends a coefficient no frame of a clip uses so (choose_transform).
bool is_silent(const CodecParams& params, int fap);
// The predictor rules of check_codec_params for FAP `fap` (1..68) alone, same Error.
void check_predictor(const CodecParams& params, int fap);

// Intra refresh period in frames for `seconds` at `fps` (at least 1, at most kMaxIntraPeriod).
int intra_period_for(double fps, double seconds = 2.0);

// Simple success/failure result with a reason (for untrusted input on the decode path).
struct Status {
  bool ok = true;
  std::string reason;
  explicit operator bool() const { return ok; }
  static Status success() { return {}; }
  static Status failure(std::string why) { return {false, std::move(why)}; }
};

// ---- Quantiser (shared by both codecs, and the reference) ----

// Encoder-side choice of levels. Never sent: any decoder decodes what it produces. `hold` is in
// quantiser steps: a FAP whose exact level (value minus the previous reconstruction for inter
// frames, over the step) lies within `hold` of the level that codes cheapest takes that level
// instead of the nearest one. The cheapest level is the one whose coded residual is 0: the
// cross-FAP prediction (fapstream predictors), else the twin's level (fapstream, twin coded
// before), else 0 (no change in inter frames). hold <= 0.5 is plain rounding; the per-FAP
// error bound grows from step/2 to hold x step, the closed loop keeps it from accumulating.
// FAPs in `exempt` are always rounded plainly (the encoder exempts those whose single step
// moves the model a lot: hold_tuning() in encoder/tuning.hpp).
inline constexpr double kMaxHold = 2.0;
// What the encoder (`--fap-hold`) and the benches use unless told otherwise: no bits are spent
// on a change of one step or less (docs/codec.md, "Hold"). The library default stays 0.
inline constexpr double kDefaultHold = 1.0;
struct QuantTuning {
  double hold = 0.0;               // 0..kMaxHold
  std::bitset<kNumFaps> exempt{};  // bit fap-1: no hold for this FAP
  bool operator==(const QuantTuning&) const = default;
};
// Throws Error("codec: hold ...") when tuning.hold is outside [0, kMaxHold] or not a number.
void check_tuning(const QuantTuning& tuning);

// Step of FAP `fap` (3..68) in FAP units: QP[fap] * fap_quant.
int fap_step(int fap, int fap_quant);

// Alphabets in quantiser levels: the table's range rounded up to a multiple of RANGE_DELTA
// (60) and made symmetric (max(|min|, |max|)), divided by fap_quant (NOT by QP, as the
// reference software does). Levels outside are clamped to [-r, r] by the encoder.
inline constexpr int kRangeDelta = 60;
// Largest range override (levels at fap_quant 1): keeps the mpeg4 codec's frequency models
// (all counts 1 over 2r+1 symbols, total < 2^14) well inside the arithmetic coder's limit.
inline constexpr int kMaxRange = 60 * kRangeDelta;
int intra_range(int fap, int fap_quant);  // the table's default r: levels in [-r, r]
int inter_range(int fap, int fap_quant);
// The ranges in effect for a session: the override when set, else the default; / fap_quant
// (a transformed FAP's slot: its coefficient's override, not divided).
int intra_range(const CodecParams& params, int fap);
int inter_range(const CodecParams& params, int fap);
// Sets params.intra_max / inter_max (for FAPs in params.mask) so that coding `frames` with
// these params clamps nothing: per FAP the largest intra level and the largest closed-loop
// inter delta level at params.fap_quant, rounded up to kRangeDelta, where they exceed the
// table's default; capped at kMaxRange (beyond that values are still clamped). Uses
// params.fap_quant, intra_period, mask and predict (which the hold of `tuning` follows); call
// after setting them, and again after fit_predictors when tuning.hold > 0.5.
void fit_ranges(CodecParams& params, std::span<const FapFrame> frames,
                const QuantTuning& tuning = {});
// Chooses params.predict for the fapstream codec from the quantised levels of `frames` (call
// after fit_ranges): per FAP the one or two earlier FAPs whose least-squares combination
// shrinks the coded residuals the most, when that saves at least a few percent of a
// bit-cost estimate. Clears the predictors for the mpeg4 codec. Reconstruction is unchanged
// (prediction is in the level domain), only the bits are. With tuning.hold > 0.5 the levels
// are those of the held closed loop, which follows the predictors params holds on entry.
void fit_predictors(CodecParams& params, std::span<const FapFrame> frames,
                    const QuantTuning& tuning = {});
// Sets params.priors for the fapstream codec (clears them for mpeg4): codes `frames` once with
// the protocol's default priors, counts every trained context's bits, and keeps the index
// nearest each used context's frequency when coding `frames` with them saves more bits than
// their SessionInfo field costs; else leaves them empty. Call last (after ranges, predictors,
// transform). Throws Error on invalid params or tuning.
void fit_priors(CodecParams& params, std::span<const FapFrame> frames,
                const QuantTuning& tuning = {});
// The exact ideal cost (bits) of every trained context's symbols when `frames` are coded with
// `params` (its priors ignored), for each starting state: kTrainedContexts rows of
// kMaxPriorIndex + 1, row i entry 0 = the protocol's default, entry s = index s at full
// confidence; rows of unused contexts are 0. What fit_priors chooses from, and what the
// protocol's default priors were trained on (bench_rate_distortion --train-priors). Throws Error
// for the mpeg4 codec or a transform without its analysis matrix. With `plain_bits`, also
// stores the frames' coded size (bits, the default priors) there.
std::vector<double> prior_costs(const CodecParams& params, std::span<const FapFrame> frames,
                                const QuantTuning& tuning = {}, double* plain_bits = nullptr);
// What an encoder does before a session: fit_ranges, fit_predictors, and with a hold
// (tuning.hold > 0.5) fit_ranges, fit_predictors and fit_ranges again along the held closed
// loop (the hold follows the predictors and may need wider ranges); then, with `priors`,
// fit_priors. Pass priors = false when `frames` only stand in for the motion to be coded (a
// live stream fitted on a model's training FAPs): priors trained on other motion cost more
// than they save (docs/codec.md "Trained priors"). Throws Error on invalid params or tuning.
void fit_codec(CodecParams& params, std::span<const FapFrame> frames,
               const QuantTuning& tuning = {}, bool priors = true);

// Reconstructed values are kept in [-kReconLimit, kReconLimit] FAP units.
inline constexpr std::int32_t kReconLimit = 1 << 23;

// Rounding with no dead zone: level = sign(x) * floor(|x| / step + 1/2).
std::int32_t quantise(double x, int step);

// Per-FAP closed-loop state: the reconstructed value (integer FAP units) of the last frame.
struct ReconState {
  // index fap-1; unused for FAPs 1/2; a transformed FAP's value rounded to whole units
  std::array<std::int32_t, kNumFaps> value{};
  std::array<std::int32_t, kNumFaps> coef{};  // transform coefficient levels, by slot
  Viseme viseme;
  Expression expression;
  bool valid = false;  // false before the first intra frame
};

// The quantiser's closed-loop reconstruction of one frame, i.e. exactly what a decoder
// outputs. `levels_out` (optional) receives the coded level per FAP (index fap-1): the
// clamped absolute level for intra frames, the clamped delta level for inter frames.
// Rules: FAPs in params.mask but absent from frame.mask hold the previous reconstructed value
// (0 before any); FAPs outside params.mask are dropped. Viseme/expression fields are copied
// exactly (clamped to their field ranges). `state` is updated. Output mask = params.mask.
// Precondition: params checked; an inter frame needs state.valid (else it is coded as intra).
// `tuning` (checked by the caller) chooses levels as described at QuantTuning. Throws Error
// when params.transform is set without its analysis matrix.
FapFrame reconstruct(const CodecParams& params, const FapFrame& frame, bool intra,
                     ReconState& state, std::array<std::int32_t, kNumFaps>* levels_out = nullptr,
                     const QuantTuning& tuning = {});

// Closed-loop reference over a sequence: frame k is intra when k % params.intra_period == 0.
std::vector<FapFrame> reconstruct_sequence(const CodecParams& params,
                                           std::span<const FapFrame> frames,
                                           const QuantTuning& tuning = {});

// True when frame k of a stream is an intra frame for this intra period.
inline bool is_intra_index(std::uint64_t k, int intra_period) {
  return intra_period <= 1 || k % static_cast<std::uint64_t>(intra_period) == 0;
}

// ---- Codec ----

class FapCodecImpl;  // private (fap_codec.cpp)

// Encodes frames of one stream. Not thread-safe; one per client stream.
class FapFrameEncoder {
 public:
  // Throws Error when params or tuning are invalid (check_codec_params, check_tuning), or a
  // transform comes without its analysis matrix.
  explicit FapFrameEncoder(const CodecParams& params, const QuantTuning& tuning = {});
  ~FapFrameEncoder();
  FapFrameEncoder(FapFrameEncoder&&) noexcept;
  FapFrameEncoder& operator=(FapFrameEncoder&&) noexcept;

  // Replaces `out` with the codec payload of `frame` (at most kMaxFapCodecPayload bytes).
  // The first frame is always coded as intra (intra is forced when there is no state).
  // Returns whether the frame was coded as intra.
  bool encode(const FapFrame& frame, bool intra, std::vector<std::uint8_t>& out);
  // Codes `leader`'s last reconstruction exactly (same params; throws Error when they differ
  // or the leader has coded nothing): the levels that take this stream's state to the
  // leader's (its transform coefficients, its values on the quantiser grid), no hold. How a
  // viewer joins a live timeline between its intra frames: after an intra frame of this
  // encoder, it decodes what the leader's viewers decode, frame for frame. Values beyond this
  // stream's ranges are clamped like any level (fit_ranges fits the coefficients' intra
  // ranges to every frame's coefficients, so a transform never is).
  bool encode_following(const FapFrameEncoder& leader, bool intra, std::vector<std::uint8_t>& out);
  // The reconstruction of the last encoded frame (what the decoder outputs).
  const FapFrame& reconstructed() const;
  // Bits of the last payload before byte padding and trailing-zero trimming.
  std::size_t last_bit_count() const;
  const CodecParams& params() const;

 private:
  friend std::vector<double> prior_costs(const CodecParams&, std::span<const FapFrame>,
                                         const QuantTuning&, double*);
  std::unique_ptr<FapCodecImpl> impl_;
};

// Decodes the payloads of one stream. Never crashes or over-allocates on corrupt input.
class FapFrameDecoder {
 public:
  explicit FapFrameDecoder(const CodecParams& params);  // throws Error on invalid params
  ~FapFrameDecoder();
  FapFrameDecoder(FapFrameDecoder&&) noexcept;
  FapFrameDecoder& operator=(FapFrameDecoder&&) noexcept;

  // Decodes one payload into `out` (mask = params.mask). A fresh decoder can start at any
  // intra frame. Fails (state unchanged) on an inter frame before the first intra frame, a
  // truncated / corrupt payload, a header that disagrees with `intra` or the params, or
  // decoded values out of range. After a failure the decoder waits for the next intra frame
  // (has_state() is false).
  Status decode(std::span<const std::uint8_t> payload, bool intra, FapFrame& out);
  bool has_state() const;  // true once an intra frame was decoded
  const CodecParams& params() const;

 private:
  std::unique_ptr<FapCodecImpl> impl_;
};

}  // namespace fapstream
