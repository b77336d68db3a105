// The encoder's level-choice policy for one model (QuantTuning, docs/codec.md "Hold").
#pragma once
#include <span>

#include "fapstream/common/face_model.hpp"
#include "fapstream/protocol/fap_codec.hpp"

namespace fapstream {

// Largest vertex motion, % of ES0, that one quantiser step of a FAP may cause for the hold to
// apply to it. Face Cap: every FAP is below 0.2% at fap_quant 1 except bend_nose (1.74%: a
// FAP the capture barely moves, whose least-squares FAT vectors are therefore long).
inline constexpr double kHoldMaxStepPctEs0 = 0.5;

// Largest distance (model units) any vertex of `model` moves, through its FAT, for one
// quantiser step (QP x fap_quant) of `fap`: the longest displacement vector of any interval
// times the step and the FAPU for mesh entries; for rigid entries the largest distance of
// their vertices from the pivot times the step's angle. 0 when the FAP has no table.
double fap_step_motion(const FaceModel& model, int fap, int fap_quant);

// QuantTuning for streaming `model` at `fap_quant`: `hold` (0..kMaxHold, else Error) for every
// FAP, except those whose step moves some vertex by more than max_step_pct_es0 % of the
// model's ES0 (fap_step_motion), which are exempt. A model without an ES0 exempts nothing.
QuantTuning hold_tuning(const FaceModel& model, int fap_quant, double hold,
                        double max_step_pct_es0 = kHoldMaxStepPctEs0);

// Transform coding (docs/codec.md "Transform"). One coefficient level at fap_quant 1 is this
// fraction of ES0 of mesh motion (RMS over the model's vertices, in the FAT's linearisation):
// q = fap_quant scales it. 2.2e-4 puts fap_quant 1 near the scalar codec's error at its
// default (Live Link S07 on Face Cap: 0.055% against 0.058% of ES0).
inline constexpr double kTransformStepEs0 = 2.2e-4;
// The metric's floor: a FAP combination the FAT's linearisation barely moves still moves the
// mesh by one level (kTransformStepEs0 x ES0) per this many FAP units, so at fap_quant 1 one
// level changes no FAP combination by more than this (FAP units).
inline constexpr double kTransformFloorFapUnits = 1024;
// How much error rounding the basis for SessionInfo may add, per coefficient, as a share of
// one level's uniform quantisation noise (step^2 / 12).
inline constexpr double kTransformBasisError = 0.01;
// Significant bits of its largest entry every basis column keeps whatever its moment.
inline constexpr int kTransformBasisMinBits = 6;

// Fits params.transform (fapstream codec) for streaming `frames` on `model` at
// params.fap_quant: every FAP of params.mask with a FAT table, except the head rotation
// 48-50, is coded as coefficients of a mesh-whitened principal-component basis of the
// frames' FAP vectors. M = the mean over frames of J^T J / vertices, J = the FAT's
// displacement per FAP unit at each FAP's value in that frame (the piecewise-linear slope,
// by central differences of the FAP's own table at 5 quantiles of its values, on at most
// ~8192 of the vertices the FAT moves), plus (kTransformStepEs0 x ES0 /
// kTransformFloorFapUnits)^2 on the diagonal; M = U^T U; the eigenvectors E of U C U^T (C = the
// frames' second moment of the FAP vector), largest first, give analysis = E^T U /
// (kTransformStepEs0 x fap_quant x ES0) and basis = its inverse in 1/2^kTransformShift FAP units,
// each column rounded to the coarsest power of two whose leak into the other coefficients stays
// under kTransformBasisError of a level's noise, keeping kTransformBasisMinBits (the analysis is
// then the exact inverse of the rounded basis). Clears the predictors (fit_codec
// refits them for the FAPs left scalar) and sets the transformed FAPs' ranges to kMaxCoefRange for
// fit_codec to fit. Returns false and leaves the transform empty for the mpeg4 codec, a model
// without ES0, fewer than 2 such FAPs, no frames, or a metric that is not positive definite.
bool fit_transform(CodecParams& params, const FaceModel& model, std::span<const FapFrame> frames);

// What the encoder does for a clip it knows in full: fits the codec (fit_codec with `tuning`)
// both FAP by FAP and with a transform (fit_transform), codes the clip with each, and keeps in
// `params` the one whose bits (each with its SessionInfo, the transform's with its basis) x RMS
// error (in the transform's mesh metric) is smaller (a transform coefficient the clip never
// codes, at every frame level 0, has its basis column sent as zeros and its analysis row zeroed:
// the same reconstruction for fewer SessionInfo bytes, Face Cap q1 2.7 -> 2.0 KB): the
// transform on real captures (S07 on Face Cap, its clip's FAT: 31.7 bits at 0.054% ES0 against
// 64.8 at 0.053%),
// FAP by FAP on the smooth built-in performance (2.65 kbit/s at 0.030% against 2.70 at 0.066%).
// Returns whether the transform was kept. Throws Error like fit_codec.
bool choose_transform(CodecParams& params, const FaceModel& model, std::span<const FapFrame> frames,
                      const QuantTuning& tuning);

}  // namespace fapstream
