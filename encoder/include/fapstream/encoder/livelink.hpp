// Live Link Face CSV captures (ARKit blendshape weights + head and eye angles) driving a
// glTF head's morph targets and nodes (the Face Cap head; docs/facecap.md).
#pragma once
#include <cstddef>
#include <string>
#include <string_view>
#include <vector>

#include <glm/gtc/quaternion.hpp>
#include <glm/mat3x3.hpp>
#include <glm/vec2.hpp>
#include <glm/vec3.hpp>

#include "fapstream/encoder/animated_mesh.hpp"

namespace fapstream {

inline constexpr std::size_t kArkitShapes = 52;

// One Live Link Face recording, one entry per CSV row (face-lost rows already replaced by the
// last good row, see face_lost_frames).
struct LiveLinkCapture {
  double fps = 30.0;                // rows per second, from the timecodes (see parse_livelink_csv)
  double timecode_rate = 60.0;      // frame rate of the timecode's FF field
  std::vector<std::string> shapes;  // the 52 ARKit names in column order ("EyeBlinkLeft")
  std::vector<float> weights;       // rows x shapes.size(), 0..1
  // Per row, radians: (yaw, pitch, roll) as the CSV gives them.
  std::vector<glm::vec3> head, left_eye, right_eye;
  std::vector<double> seconds;       // timecode of each row, seconds since the first row
  std::size_t face_lost_frames = 0;  // rows with BlendShapeCount 0 (held)
  std::size_t rows() const { return head.size(); }
};

// Parses a Live Link Face CSV: header "Timecode,BlendShapeCount," + the 52 ARKit weights in
// any order + HeadYaw,HeadPitch,HeadRoll,LeftEyeYaw,LeftEyePitch,LeftEyeRoll,RightEyeYaw,
// RightEyePitch,RightEyeRoll (any order after the first two). Rows: timecode HH:MM:SS:FF.mmm,
// BlendShapeCount, then one number per column; a row whose BlendShapeCount is 0 (face lost)
// may have only the first two fields and repeats the last good row (leading face-lost rows
// take the first good row). The timecode rate is the smallest of 24/25/30/48/50/60 above the
// largest FF seen; fps = (rows - 1) / (last - first timecode) (30 with fewer than two rows).
// max_rows > 0 keeps only the first max_rows data rows.
// Throws Error("<source>:<line>: <reason>") for a bad header (missing, duplicate or unknown
// column), a row with the wrong field count, a non-number, a malformed or decreasing
// timecode, a weight outside [-1, 2] (captures reach ~1.08), an angle beyond 2 pi, and for a
// file without any good row. A row with BlendShapeCount 0 and all fields is also face-lost.
LiveLinkCapture parse_livelink_csv(std::string_view text, std::string_view source,
                                   std::size_t max_rows = 0);
LiveLinkCapture read_livelink_csv(const std::string& path, std::size_t max_rows = 0);

// ARKit CamelCase name -> Face Cap glTF morph target name: "EyeBlinkLeft" -> "eyeBlink_L",
// "JawOpen" -> "jawOpen" (first letter lowered; a Left/Right suffix after a two-word stem ->
// _L/_R, both the performer's side; after a one-word stem it is a direction and stays:
// "JawLeft" -> "jawLeft", "MouthRight" -> "mouthRight"). Empty for an empty name.
std::string arkit_to_facecap_name(std::string_view arkit);

// A per-frame drive of a glTF head: morph weights by target name plus head and eye angles.
struct MorphDrive {
  double fps = 30.0;
  std::vector<std::string> targets;  // target names (mesh.extras.targetNames), e.g. "eyeBlink_L"
  std::vector<float> weights;        // frames x targets.size()
  // Optional per frame (empty = rest pose), radians, (yaw, pitch, roll). Applied as
  // R = Ry(yaw) Rx(pitch) Rz(roll) in the head's rest frame (x = face's left, y = up,
  // z = out of the face): head about the head group node's origin, eyes about each eye group
  // node's origin on top of the head.
  std::vector<glm::vec3> head, left_eye, right_eye;  // left = the performer's left
  std::size_t frames() const { return targets.empty() ? 0 : weights.size() / targets.size(); }
};

// The drive of a capture: weights renamed by arkit_to_facecap_name, angles copied.
MorphDrive drive_from_livelink(const LiveLinkCapture& capture);

// The rotation of Live Link angles (yaw, pitch, roll; radians) in the head's rest frame
// (x = the face's left, y = up, z = out of the face). Eyes (`eye` true): R = Ry(-yaw) Rx(pitch)
// Rz(-roll), the angles of the mirrored frame: Live Link's eye yaw is positive toward the
// performer's RIGHT (-x) and pitch positive looking down, measured on the captures in data/
// (S07: LeftEyeYaw against EyeLookInLeft - EyeLookOutLeft: correlation +0.9999; RightEyeYaw
// against EyeLookOutRight - EyeLookInRight: +0.9999; LeftEyePitch against EyeLookDownLeft -
// EyeLookUpLeft: +0.997); its eye roll is the Euler by-product of yaw x pitch (correlation
// 0.9999), so it flips with the yaw. Head: R = Ry(yaw) Rx(pitch) Rz(roll), unverified (no
// capture here moves its head).
// import_gltf_driven and LiveFrameAnalyser both turn angles into rotations with this.
glm::quat livelink_rotation(glm::vec3 ypr, bool eye);

// The full Live Link eye angles (yaw, pitch, roll; radians) of an eye at Live Link's `yaw` and
// `pitch`: roll = atan(tan(yaw) sin(pitch)), so that livelink_rotation gives R = Rx(pitch')
// Ry(-yaw'), an eye turned about the head's vertical first and then pitched about its own
// turned x axis, the FAT's order. That is how Live Link Face's eyes turn: this roll matches the
// captures' to 0.0002-0.0046 rad rms (S88, S07, alex_rom_3, apfel; their roll itself is
// 0.007-0.022 rad rms).
glm::vec3 livelink_eye_angles(float yaw, float pitch);

// The eyeball FAP angles of Live Link eye angles `ypr` (yaw, pitch, roll; radians, as the CSV
// gives them): returns (yaw, pitch) in radians as FAPs 23/24 and 25/26 measure them (the FAT's
// R = T Rx(pitch) Ry(yaw) T^T; yaw positive toward the face's left, pitch positive looking
// down), i.e. eye_yaw_pitch(T^T Q R Q^T T) with R = livelink_rotation(ypr, true). `q` is the
// world -> head frame rotation (NeutralPose::rotation), `axes` the eye's rotation frame T in
// the head frame (EyeInfo::axes; identity = the head's own axes, for a head without eyeballs).
// Divide by kAngleUnit (1e-5 rad) for FAP values. The live path and --eye-faps capture share it.
glm::vec2 livelink_eye_fap_angles(glm::vec3 ypr, const glm::mat3& q, const glm::mat3& axes);

// Imports `gltf_path` (as import_gltf does: merged vertex order, world space) with its own
// animations replaced by `drive`: frame f has time f / drive.fps. Every mesh with
// extras.targetNames is driven (a full-body avatar has the targets on head, teeth and eyes):
// each of its targets takes the weight of the drive target of the same name, else of the same
// ARKit shape in another spelling (arkit.hpp; "BrowInnerUp" drives the halves "browInnerUp_L"
// and "_R"). An ARKit shape the head lacks is left out; any other drive name the file lacks is
// an error. The head group node is the lowest common ancestor of all meshes, the eye group
// nodes the parents of the nodes named eyeLeft / eyeRight (performer's right / left); a head
// without those nodes ignores the eye angles (its eyeLook* shapes turn the eyes). Throws Error
// naming the file for a glTF import error, a non-ARKit target name the file does not have,
// or a missing head node when head angles are given.
AnimatedMesh import_gltf_driven(const std::string& gltf_path, const MorphDrive& drive,
                                const std::vector<std::string>& meshes = {});

// What import_gltf_driven can drive in a glTF: the morph target names (extras.targetNames of
// the first mesh that has them; empty when none) and whether the eye nodes eyeLeft/eyeRight
// exist (so eye angles can be given). Throws Error like import_gltf for unreadable files.
struct GltfRig {
  std::vector<std::string> targets;
  bool eye_nodes = false;
};
GltfRig inspect_gltf_rig(const std::string& gltf_path, const std::vector<std::string>& meshes = {});

}  // namespace fapstream
