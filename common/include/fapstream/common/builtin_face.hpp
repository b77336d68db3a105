// The built-in procedural face: a deterministic head with every FDP the FAPUs and FAP groups
// 2-10 need, an anatomical ground-truth rig (not a FAT), a scripted performance, and a FAT
// sampled from the rig so decoders can play any .fap on it. Lives in common/ so that the
// decoder (which never links encoder code) can play .fap files on it; docs/synth.md.
#pragma once
#include <cstdint>
#include <span>
#include <vector>

#include <glm/mat3x3.hpp>
#include <glm/vec3.hpp>

#include "fapstream/common/face_model.hpp"
#include "fapstream/common/fap_frame.hpp"

namespace fapstream {

struct BuiltinFace {
  // Neutral mesh in the MPEG-4 head frame (gaze +z, +y up), sub-meshes "skin", "left_eye",
  // "right_eye" (+ others), FDP map, FAPUs, and a FAT sampled from the rig.
  FaceModel model;
  std::vector<int> supported_faps;  // low-level FAPs the rig moves (ascending), incl. 48-50
  // Fixed placement of the head in the "artist's scene": synthetic frames written to files
  // are world = world_rotation * head + world_translation, so the encoder has to find the
  // neutral pose itself.
  glm::mat3 world_rotation{1.f};
  glm::vec3 world_translation{0.f};
  // Private rig parameters (hinge, falloff centres...) live behind this pointer-free blob.
  std::vector<float> rig;
};

// Builds the face with about `vertices` vertices (2,000 .. 200,000+). Same arguments, same
// face, bit for bit. Throws Error for a vertex count out of range.
BuiltinFace make_builtin_face(std::uint32_t vertices = 20000, std::uint64_t seed = 1);

// The scripted performance: speech-like jaw/lip motion, blinks, brow raises, smiles, gaze
// shifts, head turns (48-50) and a small head translation (head_translation channel, model
// units). Values are the truth in FAP units; mask = supported_faps. Deterministic per seed.
FapSequence make_builtin_performance(const BuiltinFace& face, double seconds = 10.0,
                                     double fps = 25.0, std::uint64_t seed = 1);

// Ground-truth rig: positions for `frame` in the head frame, with head rotation and the
// translation (if given) applied about FDP 7.1, but without the world placement. `out` has
// model.mesh.vertex_count() elements. Allocates nothing.
void pose_builtin_face(const BuiltinFace& face, const FapFrame& frame,
                       const glm::vec3* head_translation, std::span<glm::vec3> out);

// Ground truth per FAP: displacement of every vertex (head frame, model units) when FAP `fap`
// alone has `value`. `out` has vertex_count() elements; zero where the FAP does not act.
void builtin_fap_displacement(const BuiltinFace& face, int fap, float value,
                              std::span<glm::vec3> out);

// Applies the world placement to head-frame positions (in place).
void to_world(const BuiltinFace& face, std::span<glm::vec3> positions);

}  // namespace fapstream
