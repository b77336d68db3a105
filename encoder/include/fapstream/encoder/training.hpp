// Training motion made from a head's own blendshapes (--fat-source shapes, docs/extraction.md):
// the FAT of a rigged head is fitted to what its rig can do, not to whatever clip came with it,
// so it holds for any capture that drives the same rig.
#pragma once
#include <cstddef>
#include <cstdint>
#include <string>
#include <vector>

#include "fapstream/common/face_model.hpp"
#include "fapstream/common/fdp_map.hpp"
#include "fapstream/encoder/livelink.hpp"

namespace fapstream {

struct ShapeTrainingOptions {
  int single_steps = 4;             // each target alone at 1/n, 2/n, ..., 1
  bool pairs = true;                // pairs that share a moved FDP or moved vertices
  int random_per_target = 48;       // sparse random mixtures: this many per live target
  double random_active = 8.0;       // expected number of targets on in a random frame
  bool eyes = true;                 // eye yaw/pitch grid when the glTF has eye nodes
  std::uint64_t seed = 1;           // same seed, same drive
  std::vector<std::string> meshes;  // --meshes: the glTF nodes/meshes imported (empty: auto)
  // The FAT fit on the drive (AnalysisOptions; docs/extraction.md "Shapes FAT"): one interval
  // per side (the rig is linear in its weights, and finer intervals learn the drive's quirks),
  // a ridge of 1e-7 of each column's diagonal (shapes told apart by small FAP differences stay
  // apart; 1e-7 played the held-out captures best, docs/extraction.md) and stage-1 coverage 0.1
  // (several shapes move each FAP, each over its own patch).
  int intervals_per_side = 1;
  double ridge = 1e-7;
  double coverage = 0.1;
  // Refit the FAT's mesh entries inside the span of the targets (analyse_shapes without a clip):
  // each column a combination of the targets, fitted on the drive's weights; the Fat payload
  // then codes the columns as that combination (docs/codec.md, protocol 5).
  bool in_target_span = true;
};

struct ShapeTraining {
  MorphDrive drive;                // frame 0 is the rest pose (every weight 0)
  std::vector<std::string> empty;  // targets that move no vertex (left out)
  // Every non-empty target at weight 1 (gaze shapes included), in the importer's frame (world,
  // model units): its vertices that move by more than 1e-5 of the head's size. analyse_shapes
  // turns them into the head frame as FaceModel::targets (the Fat payload's basis).
  std::vector<MorphTarget> targets;
  std::vector<std::size_t> target_index;  // per targets[i]: its index in drive.targets
  std::size_t singles = 0, pairs = 0, random = 0, eye_frames = 0;  // frame counts by kind
};

// Builds the training drive of the glTF at `gltf_path` from its morph targets
// (extras.targetNames): frame 0 the rest pose; every non-empty target alone over its range
// (weights 1/n .. 1); for every pair of targets that move a common mapped FDP, or a common
// vertex by at least 10% of each one's peak motion, the pair at (1, 1), (1, 1/2) and (1/2, 1);
// sparse random mixtures (each target on with probability random_active / targets, weight
// uniform in (0, 1]) so that co-activation is seen beyond pairs. With eye nodes (eyeLeft /
// eyeRight) both eyes also turn (Live Link's angles, with the roll it would write for them:
// livelink_eye_angles): a 5 x 5 yaw x pitch grid (+-0.5 rad yaw, +-0.4 rad pitch)
// and half of the mixtures at a random gaze (there the right eye turned in by ARKit's
// vergence, 0.063 +- 0.03 rad, and pitched +-0.01 rad apart, so that the two eyes' FAPs are not
// collinear); the eight ARKit gaze shapes (eyeLook{In,Out,Up,
// Down}{Left,Right}, any spelling) are then never set alone but follow the eye angles with
// the gains ARKit uses (measured on the Live Link captures), so that the skin motion of a gaze
// rides on the eyeball FAPs. Weights never exceed 1. Throws Error naming the file when it has
// no named morph targets or every target is empty.
ShapeTraining make_shape_training(const std::string& gltf_path, const FdpMap& fdps,
                                  const ShapeTrainingOptions& options = {});

}  // namespace fapstream
