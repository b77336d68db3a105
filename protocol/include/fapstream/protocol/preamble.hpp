// The v3 higher-mode preamble's Model and Fat payloads (docs/protocol.md §3.5): the neutral mesh
// and the FAT quantised on grids stated in ES0 and coded with the project's adaptive binary
// range coder. Lossy: the decoder reproduces the encoder's reconstruction
// (reconstruct_preamble) bit for bit, and the encoder works with that reconstruction.
#pragma once
#include <cstdint>
#include <span>
#include <string_view>
#include <vector>

#include "fapstream/common/face_model.hpp"
#include "fapstream/common/fapu.hpp"
#include "fapstream/common/fat.hpp"
#include "fapstream/common/mesh.hpp"

namespace fapstream {

// Grid steps of the preamble, in ES0 units (the model's FAPU ES0, as in SessionInfo). A value
// rounded to a grid of step s is off by at most s/2 per coordinate (RMS s/sqrt(12)).
struct PreambleQuant {
  // Defaults: the Face Cap head's own animation decodes within 0.007% of ES0 RMS of the
  // unquantised model, with the animation-fitted FAT within 0.0097% (bench_preamble).
  double position_step_es0 = 5e-5;  // neutral vertex positions
  double fat_step_es0 = 6.5e-5;     // FAT offsets at each interval border (model units)
  // A FAT vertex whose largest grid offset over its entry's borders (Euclidean, model units)
  // is below this is dropped from the entry; empty entries and tables are dropped.
  double fat_prune_es0 = 2e-4;
};

// Most binary decisions one coded byte can carry (the range coder's most probable symbol
// costs at least 0.011 bits). The decoders refuse counts that would need more before they
// allocate, so a payload of n bytes allocates O(n x this) at most.
inline constexpr std::uint64_t kPreambleMaxDecisionsPerByte = 800;

// Model payload v3. `es0` > 0 in model units. Throws Error when the mesh exceeds the protocol
// limits or es0 / the steps are not finite and > 0.
std::vector<std::uint8_t> encode_model(const Mesh& mesh, double es0, const PreambleQuant& q = {});
// Every count is checked against the limits in wire.hpp and against what the payload's size
// can carry before anything is allocated; throws Error("<source>: offset N: <reason>").
Mesh decode_model(std::span<const std::uint8_t> payload, std::string_view source = "Model");

// Fat payload (protocol 5). `fapu` gives each FAP's unit (model units); `triangles` are the
// Model's (a vertex's offsets are predicted from its mesh neighbours'; corners >= vertex_count
// are ignored); validates `fat` first. `targets` (model units, head frame; empty for a head
// without morph targets) are sent first, on the FAT's grid, as a basis the FAT's columns are
// predicted from (references to the basis only): they change the bytes, not the decoded FAT. Throws
// Error when a target's vertices are not ascending and < vertex_count, its offsets not finite, or
// there are > 1024.
std::vector<std::uint8_t> encode_fat_message(const Fat& fat, std::uint32_t vertex_count,
                                             std::span<const Triangle> triangles,
                                             const FapuValues& fapu, const PreambleQuant& q = {},
                                             std::span<const MorphTarget> targets = {});
// The grid (model units) encode_fat_message puts a basis (morph targets) on: the FAT's step
// fat_step_es0 x `es0` (the same grid). A FAT built from targets already on this
// grid is predicted by the payload's basis to well within a step (docs/codec.md, protocol 5).
double basis_step(double es0, const PreambleQuant& q = {});

// The stored vertex count must equal `vertex_count` when that is > 0 (when 0, the stated count
// is charged to the payload's decision budget before the per-vertex arrays are allocated);
// `triangles` must be the ones the encoder was given (the decoded Model's), corners >= the
// stored count are ignored. Bounds as decode_model.
Fat decode_fat_message(std::span<const std::uint8_t> payload, std::uint32_t vertex_count,
                       std::span<const Triangle> triangles, std::string_view source = "Fat");

// What a decoder receives for `model`: decode(encode()) of its mesh and FAT (FDPs and FAPUs
// unchanged). Idempotent: reconstructing a reconstruction returns it unchanged, so an encoder
// that streams its reconstruction sends exactly the model it reports on.
FaceModel reconstruct_preamble(const FaceModel& model, const PreambleQuant& q = {});

// reconstruct_preamble with the two payloads it decoded (the Fat payload with model.targets
// as its basis, or without when that is smaller: both are coded; out.model keeps them): `model` is
// the reconstruction, model_payload / fat_payload are encode_model / encode_fat_message of the
// input, which decode to it. A server frames these (build_preamble) instead of coding the
// reconstruction again.
struct CodedPreamble {
  FaceModel model;
  std::vector<std::uint8_t> model_payload, fat_payload;
};
CodedPreamble code_preamble(const FaceModel& model, const PreambleQuant& q = {});

}  // namespace fapstream
