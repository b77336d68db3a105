// The Facial Animation Table (FAT) and its evaluation. Exact rules: docs/fat.md.
#pragma once
#include <array>
#include <cstdint>
#include <span>
#include <utility>
#include <vector>

#include <glm/mat3x3.hpp>
#include <glm/vec3.hpp>

#include "fapstream/common/fap_frame.hpp"
#include "fapstream/common/fapu.hpp"

namespace fapstream {

// FaceDefMesh: piecewise-linear displacement of some vertices as a function of one FAP.
struct FatMeshEntry {
  // Interval borders I_0 < ... < I_N in FAP units; exactly one equals 0; N >= 1.
  std::vector<std::int32_t> borders;
  // M global vertex indices (into FaceModel::mesh.positions), unique.
  std::vector<std::uint32_t> vertices;
  // M x N vectors, vertex-major: D(m, k) = displacements[m * N + k]. Units: model units per
  // (FAP value x FAPU), i.e. V' = V + FAPU * sum_k w_k(P) * D(m, k).
  std::vector<glm::vec3> displacements;
  std::size_t intervals() const { return borders.empty() ? 0 : borders.size() - 1; }
};

// FaceDefTransform (rotation): a vertex range (normally a whole sub-mesh, e.g. an eyeball)
// turns rigidly about `pivot` by angle = angle_per_unit * P * FAPU radians about `axis`.
struct FatRigidEntry {
  std::uint32_t first_vertex = 0;
  std::uint32_t vertex_count = 0;
  glm::vec3 pivot{0.f};           // model units, neutral head frame
  glm::vec3 axis{0.f, 1.f, 0.f};  // unit
  float angle_per_unit = 1.f;     // multiplies P * FAPU (for AU FAPs: 1 => P x 1e-5 rad)
};

struct FatTable {
  int fap = 0;  // 3..68
  std::vector<FatMeshEntry> meshes;
  std::vector<FatRigidEntry> rigids;
};

struct Fat {
  std::vector<FatTable> tables;  // ascending fap, at most one per FAP
  const FatTable* find(int fap) const;
  FatTable& get_or_add(int fap);  // keeps `tables` sorted
};

// Throws Error when borders are not ascending / lack exactly one 0, sizes disagree, a vertex
// index >= vertex_count, a rigid range exceeds vertex_count, a FAP number is out of 3..68 or
// repeated, or a value is not finite.
void validate_fat(const Fat& fat, std::size_t vertex_count, std::string_view source);

// Interval weights of the standard's piecewise rule for value P: fills w (size N) so that
// delta = sum_k w[k] * D_k. Intervals between 0 and P count fully, the one holding P partly;
// outside [I_0, I_N] the end interval extrapolates linearly. `w.size()` must be borders.size()-1.
void fat_interval_weights(std::span<const std::int32_t> borders, float value, std::span<float> w);

// Displacement (model units) of slot m of `entry` at FAP value P with unit `fapu_unit`.
glm::vec3 fat_eval(const FatMeshEntry& entry, std::size_t m, float value, double fapu_unit);

// The FAP range a table covers without extrapolation: [lowest, highest] interval border over
// its mesh entries (the encoder's outermost borders are the extreme values of the motion the
// FAT was fitted on, so a side never seen ends at 0). A table without mesh entries (rigid
// only) has no range: `covered` false. Values outside the range are extrapolated linearly.
// The encoder fits on whole units (build_fat), so a fractional value is inside when it rounds
// into the range.
struct FatRange {
  int fap = 0;
  bool covered = false;
  std::int32_t lo = 0, hi = 0;
  bool contains(float value) const {
    return !covered || (value >= float(lo) - 0.5f && value <= float(hi) + 0.5f);
  }
};
FatRange fat_range(const FatTable& table);

// Counts FAP frames in which a FAP (present in the frame) leaves its table's fat_range(): what
// the FAT extrapolates. The decoder reports it as frames_outside_fat_range.
class FatRangeCounter {
 public:
  explicit FatRangeCounter(const Fat& fat);
  bool add(const FapFrame& frame);  // true when `frame` is outside; counts it
  std::uint64_t frames_outside() const { return frames_outside_; }
  // The FAP outside its range in the most frames, and in how many (0, 0 when none).
  std::pair<int, std::uint64_t> most_often() const;

 private:
  std::vector<FatRange> ranges_;
  std::vector<std::uint64_t> count_;  // per ranges_ entry
  std::uint64_t frames_outside_ = 0;
};

// Retargeting by fitted ranges (docs/retargeting.md): a FAP stream made on head A, played on
// head B, with each FAP side scaled from A's fitted FAT range to B's (v * hi_B / hi_A for
// v > 0, v * lo_B / lo_A for v < 0), so that A's extreme of a FAP becomes B's extreme (full
// jaw opening on A is full jaw opening on B) where FAPU scaling alone leaves the rigs'
// differences. A FAP side that either FAT has not fitted (range end 0, or no table) passes
// unchanged, and so do the eyeball angles 23-26 (AU: the same gaze means the same angle on
// every head).
class FapRangeMap {
 public:
  FapRangeMap(const Fat& source, const Fat& target);
  void apply(FapFrame& frame) const;         // scales the FAPs present in `frame`, in place
  float gain(int fap, bool positive) const;  // the factor of one side (1 = unchanged)

 private:
  std::array<float, kNumFaps> pos_{}, neg_{};  // per FAP 1..68, index fap - 1
};

// Head rotation from FAPs 48 (pitch, about +x), 49 (yaw, +y), 50 (roll, +z), all in AU:
// R = Ry(yaw) * Rx(pitch) * Rz(roll). Missing FAPs count as 0.
glm::mat3 head_rotation(float pitch_au, float yaw_au, float roll_au);

// Rotation matrix for `angle` radians about unit `axis` (right-handed).
glm::mat3 axis_angle(glm::vec3 axis, float angle);

}  // namespace fapstream
