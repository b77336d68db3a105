// Automatic FDP placement (`encoder --fdp auto`, the default for an --input without --fdp;
// docs/extraction.md "Automatic FDPs"): which vertex of a head is each MPEG-4 Face Definition
// Point, found from what the head's ARKit-named blendshapes move (jawOpen drags the chin and the
// lower lip, eyeBlink the upper lids, mouthSmile the lip corners, ...) and from its geometry
// (eyeballs as separate parts, the eye and mouth openings as boundary loops, the nose tip as the
// most protruding midline point). A head without names is placed from its animation: the clip
// becomes pseudo-shapes that the same rules read (place_fdps_from_motion). The placement works
// in a face frame measured from the shapes or the motion themselves, so any rotation, uniform
// scale or vertex order of the input gives the same points.
#pragma once
#include <cstdint>
#include <span>
#include <string>
#include <vector>

#include <glm/mat3x3.hpp>
#include <glm/vec3.hpp>

#include "fapstream/common/fdp_map.hpp"
#include "fapstream/common/mesh.hpp"
#include "fapstream/encoder/animated_mesh.hpp"

namespace fapstream {

// One ARKit blendshape of the head: the displacement of every vertex (model units, same order
// as the mesh) when the shape alone has weight 1. `shape` indexes arkit_shape_name (0..51).
struct ArkitShapeDelta {
  int shape = -1;
  std::vector<glm::vec3> delta;
};

// One placed point. from: "shapes" (a blendshape decided it), "geometry" (the rest surface
// alone), "motion" (a pseudo-shape made from the animation, place_fdps_from_motion). confidence
// in [0, 1]: how clearly the rule's winner stood out (1 = a rigid geometric fact, lower when the
// deciding shape is weak or the runner-up scored nearly as high). why: the rule, for the map's
// comments (for "motion": the pseudo-shape and its frame in brackets).
struct PlacedFdp {
  FdpId id;
  std::uint32_t vertex = 0;
  std::string from;
  double confidence = 0;
  std::string why;
};

// A point the FAT or the FAPUs need that was not placed, and why ("eyeBlinkLeft is empty").
struct MissingFdp {
  FdpId id;
  std::string why;
};

struct FdpPlacement {
  FdpMap map;                       // the placed points (vertex indices of the input)
  std::vector<PlacedFdp> points;    // same points, in placement order, with their rules
  std::vector<MissingFdp> missing;  // needed by a FAP or a FAPU, not placed
  // The face frame the rules ran in (input units): head = axes^T (world - origin) has +x the
  // face's left, +y up, +z out of the face; origin = between the eyes. scale = skin width
  // along x (input units).
  glm::mat3 axes{1.f};
  glm::vec3 origin{0.f};
  float scale = 1;
  double seconds = 0;  // wall time of the placement
  // Non-ARKit targets that stood in for an empty ARKit shape ("JawOpen <- Fcl_MTH_A").
  std::vector<std::string> notes;
};

// The FDPs every FAP with a moved FDP (fap_table) and every FAPU needs, plus 7.1 (the head
// pivot): the points the report counts as missing when they are not placed. Sorted.
std::vector<FdpId> fdps_needed();

// Places the FDPs of a head with ARKit blendshapes. `rest`: the neutral mesh (positions, model
// units; triangles; sub-meshes). `shapes`: its ARKit shapes (any subset, at most one per shape;
// an all-zero delta counts as absent). Needs eyeBlinkLeft, eyeBlinkRight and jawOpen, which fix
// the face frame. Throws Error("... not a face ...") when those are absent or move nothing, or
// when the surface is too small or flat for a face; individual points that cannot be placed are
// listed in `missing`, never thrown.
FdpPlacement place_fdps_from_shapes(const Mesh& rest, std::span<const ArkitShapeDelta> shapes);

// A glTF head as the shapes path sees it: the rest mesh (world space, the extraction's vertex
// order) and each ARKit shape that moves something alone at weight 1 (displacements below 1e-5
// of the bounding-box diagonal are the importer's noise and set to 0). Throws Error naming the
// file when it has no ARKit-named morph targets or cannot be read.
// When jawOpen or an eyeBlink is empty, a target the head's own naming uses for the same motion
// stands in (Ready Player Me's mouthOpen, VRoid's Fcl_MTH_A and Fcl_EYE_Close_L/_R); `notes`
// says which.
struct ArkitHead {
  Mesh rest;
  std::vector<ArkitShapeDelta> shapes;
  std::vector<std::string> notes;
};
ArkitHead load_arkit_head(const std::string& gltf_path, const std::vector<std::string>& meshes);

// Imports the glTF at `gltf_path` (`meshes` as --meshes), drives each ARKit shape alone at weight
// 1 (import_gltf_driven, so the vertex order is the extraction's) and places the FDPs with
// place_fdps_from_shapes. Throws Error naming the file when it has no ARKit-named morph targets
// (such a head goes to place_fdps_from_motion) or is not a face.
FdpPlacement place_fdps_auto(const std::string& gltf_path, const std::vector<std::string>& meshes);

// Places the FDPs of a head that comes with an animation but no blendshape names (OBJ + PC2/MDD,
// an OBJ sequence, a glTF without ARKit-named targets). `anim`: the rest mesh (mesh.positions,
// model units; triangles; sub-meshes) and its frames (same vertex order). Finds the eyeballs
// (two alike, separate, sphere-like parts), removes the head motion (estimate_head_motion),
// takes the face frame from the lids' closing motion and the lids lying in front of the
// eyeballs, turns the clip into pseudo-shapes (per ARKit shape the rules read, the frame where
// its region moves most in its direction, e.g. jawOpen = the largest downward motion of the
// lower face) and runs place_fdps_from_shapes on them. Reads at most 400 evenly spaced frames.
// Points decided by a pseudo-shape are `from: "motion"`, their `why` ends with the pseudo-shape
// and its frame; `notes` lists every pseudo-shape's frame. Throws Error("not a face
// ...") for fewer than 100 vertices or triangles, no eyeball pair, fewer than 2 frames, or an
// animation that moves nothing beyond a rigid motion.
FdpPlacement place_fdps_from_motion(const AnimatedMesh& anim);

// True when the glTF at `gltf_path` (`meshes` as --meshes) has a morph target with an ARKit
// name (any spelling): the shapes path applies; else the motion path. Throws Error naming the
// file when it cannot be read.
bool has_arkit_targets(const std::string& gltf_path, const std::vector<std::string>& meshes);

// The map as the FDP map file format, each point's rule and every missing point as comments, so
// a user can correct a line and rerun with --fdp.
std::string format_placement(const FdpPlacement& placement, const std::string& source);

// A PNG (file bytes) of `mesh` at `positions` (head frame: +x face's left, +y up, +z out of the
// face): front view and right profile side by side, 1600 x 800 pixels, every FDP of `fdps` drawn
// as a disc (a ring when hidden behind the surface) labelled with its number. Throws Error when
// the PNG encoder fails.
std::vector<std::uint8_t> render_fdp_png(const Mesh& mesh, std::span<const glm::vec3> positions,
                                         const FdpMap& fdps);

}  // namespace fapstream
