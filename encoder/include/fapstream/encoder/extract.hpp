// `encoder --extract DIR` and the in-memory extraction other modes (serve) build on.
#pragma once
#include <array>
#include <span>
#include <string>

#include <glm/mat3x3.hpp>
#include <glm/vec3.hpp>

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
// `clip` ends in the head frame with head motion removed. `clip_drive` (optional): the
// weights that made `clip` (one frame per clip frame, targets by name); with it the FAT is
// refitted inside the targets' span on the drive and the clip together, as the shapes FAT is,
// and the model keeps the targets as the Fat payload's basis.
AnalysisResult analyse_shapes(const std::string& gltf_path, const FdpMap& fdps,
                              const AnalysisOptions& options,
                              const ShapeTrainingOptions& training_options = {},
                              AnimatedMesh* clip = nullptr, const MorphDrive* clip_drive = nullptr);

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

// --eye-axes as extract() applies it: "fitted", "clip" or "head" as given; "auto" (the default)
// is "clip" for a run that streams the clip it analyses (--listen, --publish or --http of an
// --input, no --extract, --synth-out or --livelink) and "fitted" otherwise.
std::string resolve_eye_axes(const EncoderOptions& o);

// Eyeball FAPs from a capture's eye angles (--eye-faps; docs/retargeting.md). A head without an
// eyeball sub-mesh (ICT-FaceKit) measures no eye rotation, so its stream would leave the eyes
// of every head that plays it still; a capture carries the gaze itself. `left_eye` /
// `right_eye`: the capture's Live Link eye angles (yaw, pitch, roll; radians), one per frame of
// `faps`, or both empty (no capture). `eyes`: the head's eyeballs (find_eyes / extract_faps),
// `head_rotation` its world -> head frame rotation (NeutralPose::rotation). `mode`: "auto" sets
// the FAPs of each eye that has no eyeball, "capture" of both eyes (in the eyeball's own axes
// where there is one, else the head's), "mesh" none. Values: livelink_eye_fap_angles /
// kAngleUnit, rounded (AU, 1e-5 rad), as the live path gives them. Returns the source of each
// eye's FAPs: [0] left (23, 25), [1] right (24, 26), "capture", "mesh" or "none". Throws Error
// for an unknown mode, or angles whose count is not the frame count.
std::array<std::string, 2> set_capture_eye_faps(FapSequence& faps, std::span<const EyeInfo> eyes,
                                                const glm::mat3& head_rotation,
                                                std::span<const glm::vec3> left_eye,
                                                std::span<const glm::vec3> right_eye,
                                                const std::string& mode);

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
