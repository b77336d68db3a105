// The encoder's level-choice policy for one model (QuantTuning, docs/codec.md "Hold").
#pragma once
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

}  // namespace fapstream
