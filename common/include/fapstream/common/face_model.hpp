// What the decoder needs to animate a face in higher mode: neutral mesh, FDPs, FAPUs, FAT.
// The encoder builds it, the protocol carries it, the decoder applies it.
#pragma once
#include <cstdint>
#include <optional>
#include <span>
#include <string>
#include <vector>

#include "fapstream/common/fap_frame.hpp"
#include "fapstream/common/fapu.hpp"
#include "fapstream/common/fat.hpp"
#include "fapstream/common/fdp_map.hpp"
#include "fapstream/common/mesh.hpp"

namespace fapstream {

// One displacement field of the neutral mesh: a blendshape head's morph target at weight 1, in
// the head frame and model units, on the vertices it moves (ascending, unique).
struct MorphTarget {
  std::vector<std::uint32_t> vertices;
  std::vector<glm::vec3> offsets;  // one per vertex
};

struct FaceModel {
  Mesh mesh;  // neutral pose, MPEG-4 head frame
  FdpMap fdps;
  FapuValues fapu;
  Fat fat;
  // Optional: the head's morph targets, when it has them (a glTF with a shapes FAT). Not part
  // of the animation: the Fat payload sends them once as the basis its columns are predicted
  // from (docs/protocol.md, Fat), and decoding the FAT needs no more than that.
  std::vector<MorphTarget> targets;
  // Centre of head rotation (FDP 7.1 of the neutral mesh).
  glm::vec3 head_pivot() const;
};

// Throws Error when the mesh, the FAT or the FDP indices are inconsistent.
void validate_face_model(const FaceModel& model, std::string_view source);

// deform_reference's first step: the model's rigid FAT entries (eyeballs) at `frame`'s values
// turn `pos` (model units) in place about their pivots, ascending FAP order, each rotating the
// current positions; FAPs absent from the mask count as 0. `head_faps` false leaves tables
// 48-50 out (the analysis compares frames with the head motion removed).
void apply_rigid_entries(const FaceModel& model, const FapFrame& frame, std::span<glm::vec3> pos,
                         bool head_faps = true);

// Reference evaluation of one frame (docs/fat.md):
//   1. p = neutral; rigid entries rotate their ranges about their pivots (ascending FAP order);
//   2. p += sum over masked FAPs with a table of the FaceDefMesh displacements;
//   3. p = R_head (p - pivot7.1) + pivot7.1 (FAPs 48-50), then + head_translation if given.
// FAPs absent from the mask count as 0 here. `out` must have mesh.vertex_count() elements.
// Allocates nothing. This is the slow, obviously-correct version the decoder's job is
// tested against.
void deform_reference(const FaceModel& model, const FapFrame& frame,
                      const glm::vec3* head_translation, std::span<glm::vec3> out);

// Model folder written by `encoder --extract DIR` and read by `--model DIR`:
// DIR/model.obj, DIR/face.fdp, DIR/face.fat. FAPUs are recomputed from the FDPs.
FaceModel load_model_dir(const std::string& dir);
void save_model_dir(const std::string& dir, const FaceModel& model);

}  // namespace fapstream
