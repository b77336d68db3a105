// The built-in procedural face: a deterministic head with every FDP the FAPUs and FAP groups
// 2-10 need, an anatomical ground-truth rig (not a FAT), a scripted performance, and a FAT
// sampled from the rig so decoders can play any .fap on it. Lives in common/ so that the
// decoder (which never links encoder code) can play .fap files on it; docs/synth.md.
#pragma once
#include <array>
#include <cstdint>
#include <span>
#include <vector>

#include <glm/mat3x3.hpp>
#include <glm/vec3.hpp>

#include "fapstream/common/face_model.hpp"
#include "fapstream/common/fap_frame.hpp"

namespace fapstream {

// Rig data of the built-in face. Internal to common/src/builtin_face*.cpp: other code must not
// depend on its members (they change with the rig); use the functions below.
struct BuiltinRig {
  enum class Kind : std::uint8_t { kNone, kFalloff, kJaw, kJawShift, kLid, kEyeball, kHead };
  struct FapRig {
    Kind kind = Kind::kNone;
    float min_value = 0.f, max_value = 0.f;  // sane range of the rig (FAP units)
    float growth = 0.f;                   // falloff radius grows by this factor at |v| = max_value
    int eye = 0;                          // 0 left, 1 right (lids, eyeballs)
    bool upper = true;                    // lids: upper or lower
    std::uint32_t fdp_vertex = 0;         // vertex of the FAP's FDP (pupil for eyeballs)
    std::vector<std::uint32_t> vertices;  // region
    std::vector<float> dist;  // normalised falloff distance (falloff), or weight (jaw, lid)
    std::vector<float> side;  // multiplier 0..1 (falloff: side of the lip/eye slit)
    std::vector<float> corr;  // lids: correction falloff (1 at the FDP)
  };
  std::array<FapRig, kNumFaps> faps;
  glm::vec3 jaw_hinge{0.f};
  float jaw_rotation_share = 0.75f;       // part of the chin's drop made by the jaw rotation
  std::array<glm::vec3, 2> eye_centre{};  // eyeball centres (left, right)
  std::array<float, 2> eye_radius{};      // eyeball radius
};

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
  // Private rig parameters (hinge, falloff regions...), see BuiltinRig.
  BuiltinRig rig;
};

// Smallest and largest vertex budget make_builtin_face accepts.
inline constexpr std::uint32_t kBuiltinMinVertices = 2000;
inline constexpr std::uint32_t kBuiltinMaxVertices = 1000000;

// Builds the face with about `vertices` vertices (2,000 .. 1,000,000; the result is within a
// few percent of it). Same arguments, same face, bit for bit. Throws Error for a vertex count
// out of range.
BuiltinFace make_builtin_face(std::uint32_t vertices = 20000, std::uint64_t seed = 1);

// Sane range [min, max] of FAP `fap` on the built-in rig (FAP units; {0, 0} when unsupported).
// Inside the FAP table's range; the performance stays inside it, the FAT borders span it.
std::array<float, 2> builtin_fap_range(const BuiltinFace& face, int fap);

// The scripted performance: speech-like jaw/lip motion, blinks, brow raises, smiles, gaze
// shifts, head turns (48-50) and a small head translation (head_translation channel, model
// units). Values are the truth in FAP units, integers; mask = supported_faps on every frame.
// Frame 0 is the neutral face (all values 0). round(seconds * fps) frames, at least 1.
// Deterministic per seed. Throws Error for non-positive or non-finite seconds / fps.
FapSequence make_builtin_performance(const BuiltinFace& face, double seconds = 10.0,
                                     double fps = 25.0, std::uint64_t seed = 1);

// Ground-truth rig: positions for `frame` in the head frame, with head rotation and the
// translation (if given) applied about FDP 7.1, but without the world placement. `out` has
// model.mesh.vertex_count() elements. Allocates nothing. Unmasked FAPs count as 0.
void pose_builtin_face(const BuiltinFace& face, const FapFrame& frame,
                       const glm::vec3* head_translation, std::span<glm::vec3> out);

// Ground truth per FAP: displacement of every vertex (head frame, model units) when FAP `fap`
// alone has `value`. `out` has vertex_count() elements; zero where the FAP does not act
// (and everywhere for FAPs 48-50, which pose_builtin_face applies as the head rotation).
void builtin_fap_displacement(const BuiltinFace& face, int fap, float value,
                              std::span<glm::vec3> out);

// Applies the world placement to head-frame positions (in place).
void to_world(const BuiltinFace& face, std::span<glm::vec3> positions);

// Positions of every frame of `seq` (world placement applied when `world`), frame-major:
// frames x vertex_count. Used by the --synth-out writers and by tests.
std::vector<glm::vec3> pose_builtin_sequence(const BuiltinFace& face, const FapSequence& seq,
                                             bool world);

}  // namespace fapstream
