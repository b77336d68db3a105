// Per-packet analysis of a live face (encoder --livelink): model in, one FapFrame per sample
// out. The model (neutral, FDPs, FAPUs, FAT) is built once at start by whatever builds it
// (today extract() as `--weights` does); this only needs the head's own shapes at the FDPs.
//
// What it computes equals the CSV path (`--weights`: import_gltf_driven + analyse) frame for
// frame within one quantiser step (tests/encoder/live_frame_test.cpp), because it is the same
// arithmetic restricted to the FDP vertices:
//   - translation FAP f at FDP vertex v: dot(Q sum_s w_s delta_s(v), dir_f) / FAPU_f, with
//     delta_s(v) the world-space displacement of v by morph target s at weight 1 (the glTF is
//     linear in the weights), Q the neutral pose's rotation (world -> head frame);
//   - head FAPs 48-50 and the head translation from R = Ry(yaw) Rx(pitch) Rz(roll) about the
//     head group node's origin, seen in the head frame (Q R Q^T), as head-motion removal yields
//     for a rigid head;
//   - eyeball FAPs 23-26 from each eye's angles in its own rotation frame T (the axes of the
//     model's rigid FAT entries): eye_yaw_pitch(T^T Q R_eye Q^T T), as extract_faps reads them;
//     an eye without an eyeball sub-mesh takes T = the head's axes (extract()'s --eye-faps auto).
// Values keep their fractions, as extract_faps does. With a FapRefineOptions (the encoder's
// --fap-fit mesh, the default) the frame is then fitted through the model's FAT as
// refine_faps_in_mesh fits a file's frames: the head's skin at the sample's weights is known
// (the same shapes, every vertex), so its projection on the FAT's columns is a precomputed
// columns x 52 product, and the fit works in column space (FapMeshFit).
#pragma once
#include <bitset>
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include <glm/mat3x3.hpp>
#include <glm/vec3.hpp>

#include "fapstream/common/face_model.hpp"
#include "fapstream/common/fap_frame.hpp"
#include "fapstream/encoder/analysis.hpp"
#include "fapstream/encoder/livelink_packet.hpp"
#include "fapstream/protocol/fap_codec.hpp"

namespace fapstream {

class LiveFrameAnalyser {
 public:
  // `gltf_path`: the head whose ARKit morph targets the samples drive (the Face Cap naming,
  // arkit_to_facecap_name); `model`: its model, built from the same head's rest pose (the
  // default --neutral-frame for a glTF with morph targets). Throws Error when a shape or node
  // is missing (import_gltf_driven's errors) or when the model's neutral does not match the
  // head's rest pose at the FDPs (a model of another head, or one built from frame 0).
  // `fap_fit`: fit each frame through the FAT (FapMeshFit); null = the FDP readings alone.
  LiveFrameAnalyser(const std::string& gltf_path, const FaceModel& model,
                    const std::vector<std::string>& meshes = {},
                    const FapRefineOptions* fap_fit = nullptr);
  ~LiveFrameAnalyser();

  // One sample -> one frame (mask() set, values in FAP units). `head_translation` (optional)
  // receives the head translation, model units, head frame. About 52 x 50 multiply-adds, plus
  // the fit through the FAT when it is on (columns x 52, then a few small solves).
  FapFrame frame(const LiveLinkSample& s, glm::vec3* head_translation = nullptr) const;

  // The FAPs every frame carries (the translation FAPs whose FDP is mapped, the eyeball FAPs
  // 23-26: of the model's eyes, or the phone's angles for an eye without an eyeball, 48-50), as
  // the CSV path's sequence_mask.
  const std::bitset<kNumFaps>& mask() const { return mask_; }

  // Widens params.intra_max / inter_max so that every sample with weights in [0, 1] and angles
  // within +-pi/2 codes unclamped (the bound of each translation FAP is the sum of its
  // positive / negative shape coefficients): a live input has no clip to fit the ranges to.
  // Transformed FAPs (params.transform) get the widest coefficient range, kMaxCoefRange.
  void widen_ranges(CodecParams& params) const;

 private:
  struct Translation {
    int fap = 0;
    std::array<float, kArkitShapes> coeff{};  // FAP units per unit weight, packet order
  };
  struct Eye {
    int yaw_fap = 0, pitch_fap = 0;
    bool left = true;  // the performer's left (FAPs 23/25)
    glm::mat3 axes{1.f};
  };
  std::vector<Translation> tr_;
  std::vector<Eye> eyes_;
  glm::mat3 q_{1.f};      // world -> head frame
  glm::vec3 pivot_{0.f};  // head group origin, head frame
  std::bitset<kNumFaps> mask_;
  // The fit through the FAT: its core, and per column the projection of each shape's skin
  // displacement (head frame) on it, proj_[c * kArkitShapes + s], and the shapes' Gram matrix
  // over the same vertices (for |y|^2).
  std::unique_ptr<const FapMeshFit> fit_;
  std::vector<double> proj_;
  std::vector<double> shape_gram_;
};

}  // namespace fapstream
