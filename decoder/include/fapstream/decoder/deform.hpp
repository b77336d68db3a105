// Fast FAT deformation: FAP frames -> vertex positions and normals, in the "job" style
// (immutable per-model plan + caller-owned context sized once; no allocation per frame).
//
// The result equals deform_reference() (common/face_model.hpp, rules in docs/fat.md) within
// 1e-5 relative: neutral, rigid FaceDefTransform entries (ascending FAP order), + FaceDefMesh
// displacements of every masked FAP, head rotation (FAPs 48-50) about FDP 7.1, + head
// translation. FaceAnimator adds the decoder's missing-FAP rules (docs/decoder.md) on top.
#pragma once
#include <cstdint>
#include <span>
#include <vector>

#include <glm/vec3.hpp>

#include "fapstream/common/face_model.hpp"
#include "fapstream/common/fap_frame.hpp"

namespace fapstream {

// Everything about a model the per-frame job needs, flattened once: neutral positions,
// per FAP table the FAPU, the interval borders and the displacements rearranged interval-major
// (so one interval's vectors are contiguous), vertex indices split into runs of consecutive
// vertices (dense, vectorisable loops) and the rest (indexed loops), rigid entries, and the
// head pivot. Build it from a validated model (validate_face_model); the model can be
// discarded afterwards. Throws Error when the model is inconsistent (bad indices).
class DeformPlan {
 public:
  explicit DeformPlan(const FaceModel& model);

  std::size_t vertex_count() const { return neutral_.size() / 3; }
  std::size_t max_intervals() const { return max_intervals_; }
  // Number of FaceDefMesh vertex slots of FAP `fap` (the "updates" that FAP costs per frame
  // when it is non-zero and its value lies in one interval). 0 when it has no table.
  std::size_t mesh_slots(int fap) const;

  struct Run {  // vertices [first, first + count) take slots [slot, slot+count)
    std::uint32_t first, count, slot;
  };
  struct MeshEntry {
    std::vector<std::int32_t> borders;  // N + 1
    std::uint32_t slots = 0;            // M
    std::vector<Run> runs;              // consecutive-vertex runs of length >= kMinRun
    std::vector<std::uint32_t> scattered_slots, scattered_vertices;  // the rest
    std::vector<float> d;  // N x M x 3 floats: d[(k * M + m) * 3 + c]
  };
  struct Rigid {
    std::uint32_t first, count;
    glm::vec3 pivot, axis;
    float angle_per_unit;
  };
  struct Table {
    int fap = 0;
    float fapu = 0;  // model units (or radians) per FAP value step
    std::vector<MeshEntry> meshes;
    std::vector<Rigid> rigids;
  };
  static constexpr std::uint32_t kMinRun = 8;

  const std::vector<Table>& tables() const { return tables_; }
  const std::vector<float>& neutral() const { return neutral_; }  // 3 floats per vertex
  glm::vec3 head_pivot() const { return head_pivot_; }
  bool has_head_pivot() const { return has_head_pivot_; }

 private:
  std::vector<float> neutral_;
  std::vector<Table> tables_;
  std::size_t max_intervals_ = 1;
  glm::vec3 head_pivot_{0.f};
  bool has_head_pivot_ = false;
};

// Caller-owned scratch of one job, sized once from a plan.
struct DeformContext {
  explicit DeformContext(const DeformPlan& plan);
  std::vector<float> weights;  // max_intervals()
};

// One frame of deformation. Set the fields, then run(). FAPs absent from frame.mask count
// as 0 (apply FapHold first for the decoder's missing-FAP rules). Non-finite FAP values
// count as 0. normals may be empty (not computed); otherwise it must have vertex_count()
// elements and receives area-weighted unit normals (compute_normals of common/mesh.hpp).
// Allocates nothing.
struct DeformJob {
  const DeformPlan* plan = nullptr;
  const FapFrame* frame = nullptr;
  const glm::vec3* head_translation = nullptr;  // model units, or null
  DeformContext* context = nullptr;
  std::span<glm::vec3> positions;  // out: vertex_count() elements
  const Mesh* mesh = nullptr;      // topology for normals (needed with normals)
  std::span<glm::vec3> normals;    // out, optional

  // True when every pointer is set and the sizes match the plan.
  bool validate() const;
  // Runs the job; false (and nothing written) when validate() fails.
  bool run() const;
};

// The decoder's rules for FAPs missing from a frame's mask (docs/decoder.md):
//   1. a FAP whose left/right twin (fap_info(n).twin) is in this frame's mask takes the
//      twin's value of this frame;
//   2. otherwise it keeps its last value (received or filled; 0 before the first one),
//      like MPEG-4 mask type 1.
// Non-finite received values are treated as missing. FAPs 1 and 2 (viseme, expression) are
// carried over unchanged.
class FapHold {
 public:
  // Returns the completed frame (valid until the next call): mask = every FAP that has had
  // a value so far.
  const FapFrame& apply(const FapFrame& received);
  const FapFrame& current() const { return state_; }
  void reset() { state_ = FapFrame{}; }

 private:
  FapFrame state_;
};

// Plan + context + hold + output buffers for one model: the one object a frame producer
// (file player, network client) needs. Sized once in the constructor; update() allocates
// nothing.
class FaceAnimator {
 public:
  // Keeps a reference to `model` (for its mesh topology): it must outlive the animator.
  explicit FaceAnimator(const FaceModel& model);

  // Applies the missing-FAP rules to `received`, deforms, recomputes normals.
  // head_translation: model units, or null for none.
  void update(const FapFrame& received, const glm::vec3* head_translation = nullptr);
  void reset();  // back to the neutral face and an empty hold state

  std::span<const glm::vec3> positions() const { return positions_; }
  std::span<const glm::vec3> normals() const { return normals_; }
  const FapFrame& effective_frame() const { return hold_.current(); }
  const DeformPlan& plan() const { return plan_; }

 private:
  const FaceModel& model_;
  DeformPlan plan_;
  DeformContext context_;
  FapHold hold_;
  std::vector<glm::vec3> positions_, normals_;
};

}  // namespace fapstream
