// Importers: every supported animated-face input becomes one AnimatedMesh (docs/extraction.md).
#pragma once
#include <cstdint>
#include <span>
#include <string>
#include <vector>

#include "fapstream/common/builtin_face.hpp"
#include "fapstream/encoder/animated_mesh.hpp"

namespace tinygltf {
class Model;
}

namespace fapstream {

struct MorphDrive;  // livelink.hpp

// glTF 2.0 (.gltf or .glb). Every mesh primitive reachable from the default scene (scene 0
// when none is set) is merged into one vertex array in node traversal order: the scene's root
// nodes in order, each node depth-first pre-order (node, then its children in order), each
// node's primitives in order; a mesh used by two nodes appears twice. Sub-mesh names are the
// node name ("node/1" for the second primitive of a node). Positions are in WORLD space:
// morph targets (animated weights), linear-blend skins and node TRS animation (LINEAR, STEP,
// CUBICSPLINE; slerp for rotations) are evaluated at t0 + i / fps for every sample between
// the first and last key of all animations together. `fps` <= 0 picks the animation's own
// key rate when its keys are regularly spaced, else 30. A file without animation gives one
// frame. A skinned full-body avatar with ARKit-named morph targets on some meshes imports only
// those (its face: Ready Player Me's head, teeth and eyes), in bind pose with the skin applied.
// EXT_meshopt_compression and KHR_draco_mesh_compression GLBs are decoded first (bounded).
// Only triangle primitives (mode 4) are accepted. Throws Error("<path>: <reason>")
// for unreadable files, required extensions we do not implement (named, e.g.
// EXT_mesh_gpu_instancing), corrupt compressed data, and malformed accessors.
// `meshes` (--meshes): import only the nodes whose mesh or node name is listed, instead of the
// automatic choice; a name the file does not have is an Error listing the names it has.
// `weights` (optional): the morph weights of every sampled frame, targets named as the first
// mesh with extras.targetNames names them (that mesh's first node's weights; empty when no
// mesh names its targets): the drive that makes the file's own animation, head and eye
// angles left empty (they are node motion, in the frames).
AnimatedMesh import_gltf(const std::string& path, double fps = 0,
                         const std::vector<std::string>& meshes = {},
                         MorphDrive* weights = nullptr);

// The two halves of import_gltf, for callers that replace the animation (import_gltf_driven,
// livelink.hpp): load_gltf_model reads the file (images not decoded; same errors, and refuses
// unsupported required extensions); import_gltf_model merges and samples a loaded model.
void load_gltf_model(const std::string& path, tinygltf::Model& out,
                     const std::vector<std::string>& meshes = {});
AnimatedMesh import_gltf_model(const tinygltf::Model& model, const std::string& path,
                               double fps = 0, MorphDrive* weights = nullptr);

// import_gltf on bytes in memory (.glb when they start with "glTF", else .gltf JSON); `name`
// stands for the path in errors. External buffer/image URIs are refused (data: URIs work), so
// no file is read. Same errors as import_gltf. Used by the fuzz target tests/fuzz/gltf.cpp.
AnimatedMesh import_gltf_memory(std::span<const std::uint8_t> bytes, const std::string& name,
                                double fps = 0);

// OBJ rest pose + point cache (.pc2 little-endian, .mdd big-endian; by extension). The cache
// must have the OBJ's vertex count (Error naming both counts otherwise). fps <= 0: for MDD
// the rate of its time stamps when regular, else 30. Every cache sample becomes a frame
// (for Blender MDD files that includes the rest pose frame it writes first).
AnimatedMesh import_obj_cache(const std::string& obj_path, const std::string& cache_path,
                              double fps = 0);

// OBJ sequence: `pattern` is "dir/name*.obj" ('*' and '?' in the file name part only). Files
// are sorted naturally (frame_2 before frame_10). Every file must have the first file's
// topology: throws Error("<file>:<line>: <reason>") at the first line that differs, and an
// Error naming the pattern when nothing matches. fps <= 0 means 30.
AnimatedMesh import_obj_sequence(const std::string& pattern, double fps = 0);

// Picks the importer from `input` (.gltf/.glb, .obj + cache, pattern with '*' or '?').
AnimatedMesh import_animated(const std::string& input, const std::string& cache, double fps,
                             const std::vector<std::string>& meshes = {});

// The built-in face playing `performance`, placed in the world as files written by
// --synth-out are (pose_builtin_face + to_world). mesh.positions = the neutral mesh in world.
AnimatedMesh builtin_animated(const BuiltinFace& face, const FapSequence& performance);

}  // namespace fapstream
