// Analysis: animated face in world space -> neutral model in the MPEG-4 head frame, FAPUs,
// per-frame FAPs (incl. head rotation 48-50 and the head-translation channel) and a FAT.
// Method and measurements: docs/extraction.md.
#pragma once
#include <array>
#include <cstdint>
#include <functional>
#include <span>
#include <string>
#include <utility>
#include <vector>

#include <glm/mat3x3.hpp>
#include <glm/vec3.hpp>

#include "fapstream/common/face_model.hpp"
#include "fapstream/common/fap_frame.hpp"
#include "fapstream/common/fdp_map.hpp"
#include "fapstream/encoder/animated_mesh.hpp"
#include "fapstream/encoder/fdp_auto.hpp"

namespace fapstream {

// kNone: the input has no head motion by construction (a training drive of the rig's own
// shapes): every frame gets the identity, so no rigid part of an expression is taken for it.
enum class HeadMotionMethod : std::uint8_t { kThreePoint, kLeastSquares, kNone };
enum class FatFitMethod : std::uint8_t { kPaper, kLeastSquares };

struct AnalysisOptions {
  int neutral_frame = 0;
  HeadMotionMethod head_motion = HeadMotionMethod::kLeastSquares;
  FatFitMethod fat_fit = FatFitMethod::kLeastSquares;
  int threads = 2;             // worker threads for the per-frame / per-vertex stages
  int intervals_per_side = 3;  // FAT intervals on each side of 0 (quantile borders)
  // lsq fit: a (vertex, FAP) pair stays in the FAT when its fitted motion at the FAP's extreme
  // values is at least this % of ES0. 0.35 keeps the reconstruction of real captures (Face Cap:
  // 8.8% ES0 rms vs 10.3% at 0.5); 0.5 is the built-in face's support definition and gives
  // precision/recall >= 0.93 there (docs/extraction.md).
  double fat_keep_pct_es0 = 0.35;
  // FAT stage 1: a vertex is a candidate of a FAP when it is displaced in at least this share
  // of the frames where the FAP is active.
  double fat_coverage = 0.8;
  // FAT supports are patches around the FAP's FDP (stage 2 and the fit's pruning); false lets
  // any stage-1 vertex of the mesh depend on the FAP.
  bool fat_locality = true;
  // lsq fit: ridge added to each column's own Gram diagonal, relative.
  double fat_ridge = 1e-4;
  // lsq fit: extra relative ridge on each vertex's "foreign" FAP-column directions only (the
  // eigen-directions of its diagonal-normalised Gram block whose eigenvalue is below
  // fat_foreign_below x the largest: motion the head's training hardly has); 0 = off.
  // --fat-ridge-foreign (docs/retargeting.md).
  double fat_foreign_ridge = 0;
  // The foreign directions' threshold, relative to the largest eigenvalue (> 0; above 1 makes
  // every direction foreign, a uniform ridge X): 1e-1 with X = 1e-1 brings every pair of Face
  // Cap, ICT and RPM to R <= 0.3 (the earlier 1e-3 left the pairs played on ICT at 0.34 and
  // 0.28 even with X = 1; docs/retargeting.md). Only read when fat_foreign_ridge > 0.
  double fat_foreign_below = 1e-1;
  // Eyeball rotation frames: fitted per eye (fit_eye_axes; best for the head's own stream) or,
  // false, the head's axes (the frame other heads' streams and capture angles use).
  bool fit_eye_axes = true;
  // analyse_shapes with a clip (`both`, encoder --eye-axes clip): the eye axes are refitted on
  // the clip where that halves its eyes' residual (extract_faps' refit_axes) and the drive's
  // eye angles read again in them: a clip that turns its eyes in another order than the drive
  // (Face Cap's own animation) then plays its eyes at their best, captures' eyes worse.
  bool eye_axes_from_clip = false;
  // The clip's FAPs fitted through the FAT in mesh space (FapMeshFit, refine_faps_in_mesh; the
  // encoder's --fap-fit mesh) after they are read at the FDPs; false = the FDP readings alone
  // (--fap-fit fdp). Applied by extract.hpp's analyse_animation / analyse_shapes / play_clip to
  // the stream's FAPs only: the FAT is always fitted on the FDP readings.
  bool fap_fit_mesh = true;
  double fap_fit_prior = 30;  // FapRefineOptions::prior
  bool progress = true;       // progress line on a terminal (stderr)
};

// World -> head frame: head = rotation * (world - origin). origin = FDP 7.1 of the neutral
// frame, so the neutral model has 7.1 at (0,0,0) (the head-rotation pivot).
struct NeutralPose {
  glm::mat3 rotation{1.f};
  glm::vec3 origin{0.f};
  glm::vec3 apply(glm::vec3 world) const { return rotation * (world - origin); }
};

// Finds the pose from one frame's world positions. x (the face's left) is the sum of the
// left-minus-right vectors of every mapped symmetric FDP pair (at least two pairs; else the
// normal of the plane through 2.1, 11.4, 7.1, the paper's choice), y is the eyelid direction
// 3.1-3.3 (+ 3.2-3.4) made orthogonal to x ("eyelids vertical", the paper), checked against the
// line from the inner-lip midpoints (2.2, 2.3) to the inner eyebrows (4.1, 4.2) turned 6.3
// degrees forward: that line replaces the lids when they are not mapped or disagree with it by
// more than 12 degrees (a misplaced lid). z = x cross y. Throws Error naming the missing FDPs
// (7.1; 3.1/3.3 when neither the lids nor the brow and lip points are mapped; 2.1/11.4 when
// fewer than two pairs are mapped).
NeutralPose find_neutral_pose(std::span<const glm::vec3> world, const FdpMap& fdps);

// Head motion of one frame in the neutral head frame: posed = rotation * neutral + translation
// (7.1 is the origin, so this is "rotate about 7.1, then translate").
struct RigidMotion {
  glm::mat3 rotation{1.f};
  glm::vec3 translation{0.f};
};

// Weighted least-squares rigid fit (Kabsch/Horn): minimises sum w_i |R a_i + t - b_i|^2.
// `w` empty = all 1. Needs >= 3 points with positive weight (else identity).
RigidMotion fit_rigid(std::span<const glm::vec3> a, std::span<const glm::vec3> b,
                      std::span<const float> w = {});

// Euler angles of R = Ry(yaw) Rx(pitch) Rz(roll) (head_rotation() in fat.hpp), radians.
glm::vec3 head_angles(const glm::mat3& r);  // returns (pitch, yaw, roll)

// Head motion of every frame of `anim` (already in the head frame) relative to `neutral`.
// kThreePoint: the paper, from 7.1, 11.4 and 9.15 (Error naming missing ones). kLeastSquares:
// robust fit over points whose motion is rigid: a first IRLS fit per frame over a sample of
// non-eye vertices, then the most stable 30% of them (smallest mean residual over all frames)
// refitted with IRLS. `eye_submeshes` are excluded.
std::vector<RigidMotion> estimate_head_motion(const AnimatedMesh& anim,
                                              std::span<const glm::vec3> neutral,
                                              const FdpMap& fdps, HeadMotionMethod method,
                                              std::span<const int> eye_submeshes, int threads);

struct StageSeconds {
  double import = 0, neutral = 0, head_motion = 0, faps = 0, fat_stage1 = 0, fat_stage2 = 0,
         fat_fit = 0, reconstruction = 0, total = 0;
};

// Runs fn(begin, end) over [0, n) split into `threads` contiguous chunks (inline when 1).
void parallel_for(std::size_t n, int threads,
                  const std::function<void(std::size_t, std::size_t)>& fn);

// A rigid eyeball: the sub-mesh holding a pupil FDP (3.5 left, 3.6 right) when it is not the
// sub-mesh holding FDP 7.1. centre = its rotation centre in the neutral head frame (least-
// squares fixed point of its per-frame rigid motions, pulled toward the sub-mesh centroid).
// axes = the eye's rotation frame in the head frame (columns: pitch axis, yaw axis, gaze): the
// head's x, y, z unless the eye's motion is clearly better explained by a tilted frame
// (fit_eye_axes); the FAT turns the eye about these axes.
struct EyeInfo {
  int submesh = -1;
  std::uint32_t pupil = 0;         // vertex
  int yaw_fap = 0, pitch_fap = 0;  // 23/25 (left) or 24/26 (right)
  glm::vec3 centre{0.f};
  glm::mat3 axes{1.f};
};

// The rotation frame T (orthonormal, columns x', y', z') that best explains the eye rotations
// `r` (one per frame, head frame) as R = T Rx(pitch) Ry(yaw) T^T, the FAT's order (yaw about
// y' first): T minimises the summed squared angle of what that model leaves over (roll about
// the gaze, and tilted axes show up there). Starts at the identity and searches tilts about x
// and y up to about 30 degrees, never a roll about the gaze (z: to first order any roll fits,
// so a rig that turns in another order, Ry Rx, would pull it to the limit), over the frames
// that turn by 1 mrad-0.3 rad (every frame when fewer than 4 do); returns the identity when the
// motion is tiny (rms residual below 1 mrad) or the best frame removes less than 20% of the
// squared residual. At most 4,000 frames are used (evenly spaced).
glm::mat3 fit_eye_axes(std::span<const glm::mat3> r);
// Yaw and pitch (radians) of R = Rx(pitch) Ry(yaw), the rest (roll) dropped.
glm::vec2 eye_yaw_pitch(const glm::mat3& r);
std::vector<EyeInfo> find_eyes(const Mesh& mesh, const FdpMap& fdps);

// Per-frame FAP values from `frames` (head frame, head motion removed) against `neutral`:
// translation FAPs by the paper's eq. 1, FAP = dot(FDP displacement, direction) / FAPU, for
// every FAP whose FDP is mapped; eyeball yaw/pitch (23-26, AU) from the rigid fit of each
// eye sub-mesh (R = T Rx(pitch) Ry(yaw) T^T, the FAT's order, T = EyeInfo::axes from
// fit_eye_axes), which also sets EyeInfo::centre;
// head FAPs 48-50 (AU) from `head` and head_translation from its translations. Values keep
// their fractions (FAP units, not rounded): the stream carries them where its codec can
// (transform coding, 1/256 unit); the FAT is fitted on them rounded (build_fat).
// fit_eyes false: `eyes` are kept as given (centre and axes of a model built before) and the
// eye angles are read in those axes. fit_axes false (with fit_eyes): EyeInfo::axes = the head's
// axes (identity) instead of fit_eye_axes. refit_axes (with fit_eyes false): each eye's axes
// are refitted on these frames (fit_eye_axes) and replace the given ones when they leave at most
// half of their residual (rms angle the FAT's order leaves over, on fit_eye_axes' frames) and the
// given axes leave more than 1 mrad, the centre kept; the angles are read in the axes
// kept.
FapSequence extract_faps(const AnimatedMesh& frames, std::span<const glm::vec3> neutral,
                         const FdpMap& fdps, const FapuValues& fapu,
                         std::span<const RigidMotion> head, std::vector<EyeInfo>& eyes, int threads,
                         bool fit_eyes = true, bool fit_axes = true, bool refit_axes = false);

// FAT from the head-removed frames and the FAPs (docs/extraction.md): stage 1 (a vertex
// depends on a FAP when it is displaced by > 0.1% ES0 in >= 90% of the frames where the FAP
// is above 30% of its peak), stage 2 (grown over mesh edges from the FAP's FDP through
// stage-1 vertices; disconnected sub-meshes that are >= 90% stage-1 join whole), interval
// borders at 0 and quantiles of the values on each side, displacements by the paper's
// extreme-frame method or the joint least-squares fit (then (vertex, FAP) pairs whose fitted
// peak motion is < options.fat_keep_pct_es0 % of ES0, or that are cut off from the FAP's FDP,
// are dropped and the rest refitted, in rounds), and rigid entries for the eyeballs. Stage
// times are added to `seconds`.
// `faps` may carry fractions: the fit uses them rounded to whole units (whole_units), so the
// FAT holds for a whole-unit stream (MPEG-4's, the scalar codec's) as well as for exact
// values (docs/extraction.md, "Fractional FAP values").
Fat build_fat(const AnimatedMesh& frames, std::span<const glm::vec3> neutral, const Mesh& mesh,
              const FdpMap& fdps, const FapuValues& fapu, const FapSequence& faps,
              std::span<const EyeInfo> eyes, const AnalysisOptions& options, StageSeconds& seconds);

// FAP values fitted through the FAT (docs/extraction.md, "FAPs fitted through the FAT"): the
// encoder knows the table the decoder applies, so each frame's FAPs can be the values whose
// deformation is nearest the source rather than the FDP readings alone. Per frame, Gauss-Newton
// on the squared mesh error of neutral + FAT(FAPs) over every FAP with mesh entries but the
// eyeballs' (23-26, the rigid fit's gaze) and the head's (48-50), from the measured values,
// each kept inside its table's fitted range (fat_range) or no further out than its reading,
// plus a prior on the FDP motion; a step is kept only when it lowers the frame's error, so the
// error never rises.
struct FapRefineOptions {
  int iterations = 2;   // Gauss-Newton steps per frame (each with a halving line search)
  double ridge = 1e-6;  // relative, on the normal equations' diagonal
  // Weight of sum over FAPs of ((P - P_measured) x FAPU)^2 against the summed squared vertex
  // error (model units^2): 0 = none; n holds each FDP's motion as firmly as n vertices' error.
  double prior = 30;
  int threads = 1;
};

// The fit's core, in the FAT's column space (one column per table, mesh entry and interval:
// the mesh is linear in the interval weights a, so the squared error is a^T G a - 2 a^T b +
// |y|^2 with G the columns' Gram matrix over the vertices and b = columns^T y). Built once per
// model; refine() is const and thread-safe. An adapter supplies b and |y|^2 per frame: from a
// mesh (refine_faps_in_mesh) or from shape weights (the live path).
class FapMeshFit {
 public:
  FapMeshFit(const FaceModel& model, const FapRefineOptions& options);
  std::size_t columns() const { return columns_; }
  std::size_t free_faps() const { return free_; }
  // Per vertex: (column, displacement in model units per unit interval weight).
  const std::vector<std::vector<std::pair<std::uint32_t, glm::vec3>>>& by_vertex() const {
    return by_vertex_;
  }
  // True for a vertex a rigid entry turns (an eyeball): its y needs the rotation.
  bool rigid(std::size_t v) const { return rigid_[v] != 0; }
  struct Result {
    double before = 0, after = 0;   // squared error (+ prior), model units^2
    double shift2 = 0, value2 = 0;  // sums of ((P - P_measured) FAPU)^2 and (P_measured FAPU)^2
    std::size_t values = 0;         // free FAP values in the frame
  };
  // Moves the free FAPs of `fr` (present ones only) given b (columns() long) and |y|^2, y the
  // frame's motion after the rigid entries (source - neutral turned by the eyeball FAPs).
  Result refine(FapFrame& fr, std::span<const double> b, double yy) const;

 private:
  struct Entry {
    std::size_t first = 0;  // its first column
    std::vector<std::int32_t> borders;
  };
  struct Table {
    int fap = 0;
    double unit = 0;
    bool free = false, covered = false;
    float lo = 0, hi = 0;
    std::vector<Entry> entries;
  };
  void weights(const FapFrame& fr, std::vector<double>& a, std::vector<float>& w) const;
  FapRefineOptions options_;
  std::uint64_t id_ = 0;  // names this fit's factors in a thread's cache
  std::vector<Table> tables_;
  std::size_t columns_ = 0, free_ = 0;
  std::vector<std::vector<std::pair<std::uint32_t, glm::vec3>>> by_vertex_;
  std::vector<char> rigid_;
  std::vector<double> gram_;  // columns() x columns(), column-major
};

struct FapRefineStats {
  // RMS over all vertices and frames (model units) of the error where the FAT moves vertices.
  double rms_before = 0, rms_after = 0;
  std::size_t frames_moved = 0;
  // RMS over the free FAP values of (P - P_measured) x FAPU and of P_measured x FAPU (model
  // units): how far the FDPs' motion moved.
  double shift_rms = 0, value_rms = 0;
};
// The file adapter: every frame of `faps` refined against `frames` (head frame, head motion
// removed, as reconstruction_error compares them), in place.
FapRefineStats refine_faps_in_mesh(const FaceModel& model, FapSequence& faps,
                                   const AnimatedMesh& frames, const FapRefineOptions& options);

struct AnalysisResult {
  FaceModel model;   // neutral mesh (head frame, vertex order kept), FDPs, FAPUs, FAT
  FapSequence faps;  // per frame; 48-50 and head_translation carry the head motion
  NeutralPose pose;
  std::vector<RigidMotion> head_motion;
  std::vector<int> active_faps;  // FAPs that move (peak FDP motion >= 0.1% ES0 / >= 0.1 deg)
  std::vector<EyeInfo> eyes;     // rigid eyeballs: centre and rotation axes (head frame)
  double recon_rms_pct_es0 = 0;  // neutral + FAT(FAPs) vs head-removed source, % of ES0
  double recon_max_pct_es0 = 0;
  StageSeconds seconds;
  std::size_t face_lost_frames =
      0;                      // Live Link input (--weights): face-lost rows held (set by extract())
  bool neutral_rest = false;  // the neutral was the input's rest pose (set by extract())
  // Where the FAT was fitted (set by extract()): "animation" = on the clip itself; "shapes" =
  // on a training drive of the head's own morph targets (training.hpp), and faps, head_motion,
  // active_faps and the reconstruction error are the clip's, played on that FAT.
  std::string fat_source = "animation";
  std::size_t training_frames = 0;           // frames of the motion the FAT was fitted on
  double fat_ridge = 0;                      // the FAT fit's relative ridge (AnalysisOptions)
  std::vector<std::string> empty_targets;    // shapes source: morph targets that move nothing
  std::size_t frames_outside_fat_range = 0;  // clip frames with a FAP outside fat_range()
  // How the stream's FAPs were made (set by extract.hpp's functions): "fdp" (read at the FDPs)
  // or "mesh" (then fitted through the FAT, AnalysisOptions::fap_fit_mesh), and what that did.
  std::string fap_fit = "fdp";
  FapRefineStats fap_refine;
  // Where the eyeball FAPs came from (set by extract(); set_capture_eye_faps): [0] the left eye
  // (23, 25), [1] the right (24, 26): "mesh" (the eyeball sub-mesh's rotation), "capture" (the
  // --weights capture's eye angles) or "none" (no eyeball and no capture angles).
  std::array<std::string, 2> eye_fap_source{"none", "none"};
  // The FDPs (set by extract()): "file" (--fdp MAP, or the built-in face's own) or "auto"
  // (fdp_auto.hpp: placed, with each point's rule, and the needed points it could not place).
  std::string fdp_method = "file";
  std::vector<PlacedFdp> fdp_points;
  std::vector<MissingFdp> fdp_missing;
  double fdp_seconds = 0;  // wall time of the automatic placement
};

// Runs the whole analysis. `anim` is transformed IN PLACE into the neutral head frame with
// the head motion removed (the memory budget allows no second copy of the frames).
// Throws Error for a bad neutral frame, missing FDPs (named), FDP indices out of range.
AnalysisResult analyse(AnimatedMesh& anim, const FdpMap& fdps, const AnalysisOptions& options);

// FAPs of a new clip on a model analysed before (the model's FAT was fitted on other motion:
// a shapes training drive, another capture). `anim` (world space, same vertex order as the
// model) is transformed IN PLACE with `pose` into the head frame and its head motion against
// model.mesh.positions (the neutral) is removed; FAPs by eq. 1 with the model's FDPs and
// FAPUs, eye angles in the model's eye axes (`eyes`, not refitted). `head_motion`, when not
// null, receives the per-frame head motion. `clip_eyes`, when not null: the eye axes are
// refitted on the clip where that halves their residual (extract_faps' refit_axes), the angles
// read in them, and the eyes (centres kept) written there. Throws Error like analyse() for FDPs
// out of range or a vertex count that differs from the model's.
FapSequence analyse_clip(AnimatedMesh& anim, const FaceModel& model, const NeutralPose& pose,
                         std::span<const EyeInfo> eyes, const AnalysisOptions& options,
                         std::vector<RigidMotion>* head_motion = nullptr,
                         std::vector<EyeInfo>* clip_eyes = nullptr);

// FAPs of `faps` that move: peak |value| x FAPU >= 0.1% of ES0 (translations) or >= 0.1
// degree (rotations), ascending.
std::vector<int> moving_faps(const FapSequence& faps, const FapuValues& fapu);

// RMS over all vertices and frames of |frames - neutral| (model units): the motion a clip has
// once head motion is removed, the denominator of the generalisation ratio R.
double motion_rms(std::span<const glm::vec3> neutral, const AnimatedMesh& frames);

// Reconstruction error of `model` driven by `faps` (head rotation and translation zeroed)
// against `frames` (head frame, head motion removed): {rms, max} in model units.
std::pair<double, double> reconstruction_error(const FaceModel& model, const FapSequence& faps,
                                               const AnimatedMesh& frames, int threads);

}  // namespace fapstream
