// `encoder --extract DIR` and the in-memory extraction other modes (serve) build on.
#pragma once
#include <string>

#include "fapstream/encoder/analysis.hpp"
#include "fapstream/encoder/options.hpp"
#include "fapstream/encoder/training.hpp"

namespace fapstream {

// The model of a head fitted on its clip (--fat-source animation): analyse(), with `rest` the
// input's rest pose (anim.mesh.positions) put in as the neutral frame 0 and taken out of the
// FAPs, head motion and reconstruction check again. `anim` is transformed in place (head frame,
// head motion removed), as analyse() does.
AnalysisResult analyse_animation(AnimatedMesh& anim, const FdpMap& fdps, AnalysisOptions options,
                                 bool rest);

// The model of a glTF head fitted on the training drive of its own morph targets
// (--fat-source shapes, training.hpp): neutral = rest pose, no head motion. faps/head_motion
// are the training motion's (rest frame left out) until play_clip replaces them.
// With `clip` (world space, the model's vertex order): the clip's FAPs are measured on the
// drive's model and the FAT is refitted on the drive and the clip together (fat_source
// "shapes+clip"); faps, head_motion and the reconstruction error are then the clip's, and
// `clip` ends in the head frame with head motion removed.
AnalysisResult analyse_shapes(const std::string& gltf_path, const FdpMap& fdps,
                              const AnalysisOptions& options,
                              const ShapeTrainingOptions& training_options = {},
                              AnimatedMesh* clip = nullptr);

// Plays `clip` (world space, the model's vertex order) on the model in `r`: faps, head_motion,
// active_faps and the reconstruction error become the clip's (analyse_clip; `clip` ends in the
// head frame with head motion removed); the model is unchanged.
void play_clip(AnalysisResult& r, AnimatedMesh& clip, const AnalysisOptions& options);

// --fat-source as extract() applies it: "shapes" (the FAT from the training drive of the
// glTF's own morph targets; the clip makes only the FAP stream), "both" (the drive and the
// clip together; without a clip as "shapes"), "animation" (the FAT fitted on the clip). "auto"
// (the default) is "both" for a glTF with named morph targets driven by --weights, "shapes"
// for such a glTF otherwise, "animation" for every other input and the built-in face. Throws
// Error for shapes/both on an input that is not glTF, or when the glTF cannot be read.
std::string resolve_fat_source(const EncoderOptions& o);

// Imports the input named by `o` (or the built-in face when o.input is empty), reads the FDP
// map (o.fdp; the built-in face brings its own) and analyses it. With the shapes FAT source the
// model (neutral, FAPUs, FAT) comes from a training drive of the head's morph targets
// (training.hpp) and the clip (--weights capture, or the file's own animation; the training
// motion itself when the file has none) gives the FAPs on it. Throws Error.
AnalysisResult extract(const EncoderOptions& o);

// Writes DIR/model.obj, face.fdp, face.fat, face.wrl, anim.fap and report.json (each
// atomically) from `result`. `o` gives the method names for the report.
void write_extraction(const std::string& dir, const AnalysisResult& result,
                      const EncoderOptions& o);

// extract() + write_extraction() into o.extract; prints a summary unless o.quiet. Returns 0.
int run_extract(const EncoderOptions& o);

}  // namespace fapstream
