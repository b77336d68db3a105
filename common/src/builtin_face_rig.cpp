// The built-in face's ground-truth rig (anatomical, not a FAT) and the FAT sampled from it.
#include <algorithm>
#include <array>
#include <cmath>
#include <string>
#include <vector>

#include <glm/geometric.hpp>

#include "builtin_face_internal.hpp"
#include "fapstream/common/builtin_face.hpp"
#include "fapstream/common/error.hpp"
#include "fapstream/common/fat.hpp"

namespace fapstream {
namespace builtin_detail {
namespace {

using Kind = BuiltinRig::Kind;

enum class Side : std::uint8_t { kAny, kUpperLip, kLowerLip, kBrow, kCheek };

struct Spec {
  int fap;
  Kind kind;
  float min, max;    // sane range, FAP units
  float rx, ry, rz;  // falloff radii (m)
  Side side;
  float growth;
};

// Ranges stay inside the table's (I range x quant step) and where the rig looks sane. The lower-lip
// FAPs and depress_chin reach further down than up: the jaw no longer carries their FDPs, so they
// follow open_jaw in speech (the lower lip drops about 1.1-1.5 x the chin).
constexpr Spec kSpecs[] = {
    {3, Kind::kJaw, 0, 1200, 0, 0, 0, Side::kAny, 0},
    {4, Kind::kFalloff, -400, 400, 0.014f, 0.009f, 0.012f, Side::kUpperLip, 0.3f},
    {5, Kind::kFalloff, -800, 400, 0.014f, 0.011f, 0.012f, Side::kLowerLip, 0.3f},
    {6, Kind::kFalloff, -200, 200, 0.014f, 0.012f, 0.014f, Side::kAny, 0.3f},
    {7, Kind::kFalloff, -200, 200, 0.014f, 0.012f, 0.014f, Side::kAny, 0.3f},
    {8, Kind::kFalloff, -400, 400, 0.010f, 0.009f, 0.012f, Side::kUpperLip, 0.3f},
    {9, Kind::kFalloff, -400, 400, 0.010f, 0.009f, 0.012f, Side::kUpperLip, 0.3f},
    {10, Kind::kFalloff, -800, 400, 0.010f, 0.011f, 0.012f, Side::kLowerLip, 0.3f},
    {11, Kind::kFalloff, -800, 400, 0.010f, 0.011f, 0.012f, Side::kLowerLip, 0.3f},
    {12, Kind::kFalloff, -300, 300, 0.014f, 0.012f, 0.014f, Side::kAny, 0.3f},
    {13, Kind::kFalloff, -300, 300, 0.014f, 0.012f, 0.014f, Side::kAny, 0.3f},
    {14, Kind::kJawShift, 0, 300, 0, 0, 0, Side::kAny, 0},
    {15, Kind::kJawShift, -200, 200, 0, 0, 0, Side::kAny, 0},
    {16, Kind::kFalloff, -400, 400, 0.016f, 0.012f, 0.012f, Side::kLowerLip, 0.2f},
    {17, Kind::kFalloff, -400, 400, 0.016f, 0.010f, 0.012f, Side::kUpperLip, 0.2f},
    {18, Kind::kFalloff, -420, 300, 0.016f, 0.012f, 0.015f, Side::kLowerLip, 0.2f},
    {19, Kind::kLid, -300, 1080, 0, 0, 0, Side::kAny, 0},
    {20, Kind::kLid, -300, 1080, 0, 0, 0, Side::kAny, 0},
    {21, Kind::kLid, -300, 600, 0, 0, 0, Side::kAny, 0},
    {22, Kind::kLid, -300, 600, 0, 0, 0, Side::kAny, 0},
    {23, Kind::kEyeball, -35000, 35000, 0, 0, 0, Side::kAny, 0},
    {24, Kind::kEyeball, -35000, 35000, 0, 0, 0, Side::kAny, 0},
    {25, Kind::kEyeball, -25000, 25000, 0, 0, 0, Side::kAny, 0},
    {26, Kind::kEyeball, -25000, 25000, 0, 0, 0, Side::kAny, 0},
    {31, Kind::kFalloff, -250, 250, 0.014f, 0.014f, 0.015f, Side::kBrow, 0.2f},
    {32, Kind::kFalloff, -250, 250, 0.014f, 0.014f, 0.015f, Side::kBrow, 0.2f},
    {33, Kind::kFalloff, -250, 250, 0.014f, 0.014f, 0.015f, Side::kBrow, 0.2f},
    {34, Kind::kFalloff, -250, 250, 0.014f, 0.014f, 0.015f, Side::kBrow, 0.2f},
    {35, Kind::kFalloff, -250, 250, 0.014f, 0.014f, 0.015f, Side::kBrow, 0.2f},
    {36, Kind::kFalloff, -250, 250, 0.014f, 0.014f, 0.015f, Side::kBrow, 0.2f},
    {37, Kind::kFalloff, -150, 150, 0.016f, 0.012f, 0.015f, Side::kBrow, 0.2f},
    {38, Kind::kFalloff, -150, 150, 0.016f, 0.012f, 0.015f, Side::kBrow, 0.2f},
    {39, Kind::kFalloff, -150, 150, 0.022f, 0.020f, 0.025f, Side::kCheek, 0.2f},
    {40, Kind::kFalloff, -150, 150, 0.022f, 0.020f, 0.025f, Side::kCheek, 0.2f},
    {41, Kind::kFalloff, 0, 300, 0.020f, 0.018f, 0.020f, Side::kCheek, 0.2f},
    {42, Kind::kFalloff, 0, 300, 0.020f, 0.018f, 0.020f, Side::kCheek, 0.2f},
    {48, Kind::kHead, -35000, 35000, 0, 0, 0, Side::kAny, 0},
    {49, Kind::kHead, -35000, 35000, 0, 0, 0, Side::kAny, 0},
    {50, Kind::kHead, -35000, 35000, 0, 0, 0, Side::kAny, 0},
    {51, Kind::kFalloff, -400, 400, 0.014f, 0.010f, 0.012f, Side::kUpperLip, 0.3f},
    {52, Kind::kFalloff, -800, 400, 0.014f, 0.011f, 0.012f, Side::kLowerLip, 0.3f},
    {53, Kind::kFalloff, -200, 200, 0.014f, 0.012f, 0.014f, Side::kAny, 0.3f},
    {54, Kind::kFalloff, -200, 200, 0.014f, 0.012f, 0.014f, Side::kAny, 0.3f},
    {55, Kind::kFalloff, -400, 400, 0.010f, 0.010f, 0.012f, Side::kUpperLip, 0.3f},
    {56, Kind::kFalloff, -400, 400, 0.010f, 0.010f, 0.012f, Side::kUpperLip, 0.3f},
    {57, Kind::kFalloff, -800, 400, 0.010f, 0.011f, 0.012f, Side::kLowerLip, 0.3f},
    {58, Kind::kFalloff, -800, 400, 0.010f, 0.011f, 0.012f, Side::kLowerLip, 0.3f},
    {59, Kind::kFalloff, -300, 300, 0.014f, 0.012f, 0.014f, Side::kAny, 0.3f},
    {60, Kind::kFalloff, -300, 300, 0.014f, 0.012f, 0.014f, Side::kAny, 0.3f},
    {61, Kind::kFalloff, -150, 150, 0.008f, 0.008f, 0.008f, Side::kAny, 0.2f},
    {62, Kind::kFalloff, -150, 150, 0.008f, 0.008f, 0.008f, Side::kAny, 0.2f},
    {63, Kind::kFalloff, -150, 150, 0.012f, 0.012f, 0.012f, Side::kAny, 0.2f},
    {64, Kind::kFalloff, -150, 150, 0.012f, 0.012f, 0.012f, Side::kAny, 0.2f},
    {65, Kind::kFalloff, -150, 150, 0.020f, 0.040f, 0.035f, Side::kAny, 0.1f},
    {66, Kind::kFalloff, -150, 150, 0.020f, 0.040f, 0.035f, Side::kAny, 0.1f},
    {67, Kind::kFalloff, -150, 150, 0.020f, 0.040f, 0.035f, Side::kAny, 0.1f},
    {68, Kind::kFalloff, -150, 150, 0.020f, 0.040f, 0.035f, Side::kAny, 0.1f},
};

// Compact, C1, 1 at t = 0 and 0 from t = 1.
float falloff(float t) {
  if (t >= 1.f) return 0.f;
  const float s = 1.f - t * t;
  return s * s;
}

std::uint32_t fdp_vertex(const FaceModel& m, std::string_view id) {
  const auto v = m.fdps.vertex(id);
  if (!v) throw Error("built-in face: FDP " + std::string(id) + " missing");
  return *v;
}

glm::vec3 fap_dir(int fap) { return fap_direction(fap); }

// The lid's margin height across the eye (u: -1 inner .. 1 outer corner), 1 at the centre.
float lid_taper(float u) {
  const float t = 1.f - u * u;
  return t <= 0.f ? 0.f : std::pow(t, 0.75f);
}

// Jaw: rotation angle and the condyle glide T for chin drop d (model units, > 0 = down).
struct JawPose {
  glm::mat3 R;
  glm::vec3 T;
};
JawPose jaw_pose(const BuiltinFace& f, float value) {
  const BuiltinRig& rig = f.rig;
  const auto& fr = rig.faps[2];
  const glm::vec3 C = f.model.mesh.positions[fr.fdp_vertex];
  const glm::vec3 H = rig.jaw_hinge;
  const double d = double(value) * f.model.fapu.unit_of_fap(3);
  const glm::dvec3 q(C - H);
  const double R = std::sqrt(q.y * q.y + q.z * q.z), phi0 = std::atan2(q.z, q.y);
  // acos makes the angle non-linear in the FAP; the glide T takes the rest of the drop and
  // cancels the backward swing, so the chin itself moves exactly d straight down.
  const double a = std::acos(std::clamp((q.y - rig.jaw_rotation_share * d) / R, -1.0, 1.0)) - phi0;
  JawPose p;
  p.R = axis_angle({1.f, 0.f, 0.f}, float(a));
  const glm::vec3 target = C + glm::vec3(0.f, float(-d), 0.f);
  p.T = target - (H + p.R * (C - H));
  return p;
}

// Lid: rotation about the eye centre (x axis) that moves the FDP by v x IRISD vertically, and
// the z correction of that FDP (applied with the lid weight, so the FDP is exact).
struct LidPose {
  glm::mat3 R;
  glm::vec3 centre;
  float dz;
};
LidPose lid_pose(const BuiltinFace& f, const BuiltinRig::FapRig& fr, int fap, float value) {
  const glm::vec3 c = f.rig.eye_centre[std::size_t(fr.eye)];
  const glm::dvec3 q(f.model.mesh.positions[fr.fdp_vertex] - c);
  const double d = double(value) * f.model.fapu.unit_of_fap(fap) * (fr.upper ? -1.0 : 1.0);
  const double R = std::sqrt(q.y * q.y + q.z * q.z), phi0 = std::atan2(q.z, q.y);
  const double a = std::acos(std::clamp((q.y + d) / R, -1.0, 1.0)) - phi0;
  LidPose p;
  p.R = axis_angle({1.f, 0.f, 0.f}, float(a));
  p.centre = c;
  const glm::vec3 moved = p.R * glm::vec3(q);
  p.dz = float(q.z) - moved.z;
  return p;
}

// MPEG-4 moves each feature point only by the FAPs listed for it (fdp_points.csv moved_by_faps =
// the FAPs whose FDP it is). The guarded points: every FDP of a supported FAP, plus 7.1, 11.4 and
// 9.15 (moved by none). Each FAP's field is multiplied by a smooth notch
// 1 - exp(-|x - p|^2 / r^2) around every foreign guarded point p it reaches, so it vanishes there
// exactly (all three components) and the analysis' eq. 1 reads one FAP per point. r is at most
// kNotchRadius x MW0 and at most half the distance from the FAP's own FDP, whose weight is then
// restored by dividing by the notches' product there (>= 0.98 per notch).
constexpr double kNotchRadius = 0.15;

struct Guard {
  std::uint32_t vertex;
  glm::dvec3 pos;
  std::array<bool, kNumFaps + 1> own{};  // FAPs allowed to move this point
};

std::vector<Guard> make_guards(const BuiltinFace& face) {
  const FaceModel& m = face.model;
  std::vector<Guard> guards;
  auto guard_of = [&](std::string_view id) -> Guard& {
    const std::uint32_t v = fdp_vertex(m, id);
    for (Guard& q : guards)
      if (q.vertex == v) return q;
    guards.push_back({v, glm::dvec3(m.mesh.positions[v]), {}});
    return guards.back();
  };
  for (int fap : face.supported_faps) {
    const std::string_view id = fap_info(fap).fdp;
    if (!id.empty()) guard_of(id).own[std::size_t(fap)] = true;
  }
  for (std::string_view id : {"7.1", "11.4", "9.15"}) guard_of(id);
  return guards;
}

void apply_notches(BuiltinFace& face) {
  const auto& P = face.model.mesh.positions;
  const std::vector<Guard> guards = make_guards(face);
  const double r_max = kNotchRadius * face.model.fapu.MW0;
  std::vector<std::int32_t> slot(P.size(), -1);
  for (int fap : face.supported_faps) {
    BuiltinRig::FapRig& fr = face.rig.faps[std::size_t(fap - 1)];
    // Every field is (per-vertex weight) x (motion); the weight lives in `side` for falloffs.
    std::vector<float>* weight = nullptr;
    if (fr.kind == Kind::kFalloff) weight = &fr.side;
    if (fr.kind == Kind::kJaw || fr.kind == Kind::kJawShift || fr.kind == Kind::kLid)
      weight = &fr.dist;
    if (!weight) continue;
    for (std::size_t k = 0; k < fr.vertices.size(); ++k) slot[fr.vertices[k]] = std::int32_t(k);
    const glm::dvec3 own(P[fr.fdp_vertex]);
    std::vector<double> notch(fr.vertices.size(), 1.0);
    double own_notch = 1.0;
    for (const Guard& q : guards) {
      if (q.own[std::size_t(fap)] || slot[q.vertex] < 0 ||
          (*weight)[std::size_t(slot[q.vertex])] == 0.f)
        continue;
      const double d = glm::length(q.pos - own), r = std::min(r_max, 0.5 * d);
      if (r < 1e-5)
        throw Error("built-in face: FAP " + std::to_string(fap) +
                    " cannot spare an FDP at its own");
      for (std::size_t k = 0; k < fr.vertices.size(); ++k) {
        const glm::dvec3 e = glm::dvec3(P[fr.vertices[k]]) - q.pos;
        notch[k] *= 1.0 - std::exp(-glm::dot(e, e) / (r * r));
      }
      notch[std::size_t(slot[q.vertex])] = 0.0;  // exactly, whatever exp rounds to
      own_notch *= 1.0 - std::exp(-d * d / (r * r));
    }
    for (std::size_t k = 0; k < fr.vertices.size(); ++k) {
      slot[fr.vertices[k]] = -1;
      if (fr.vertices[k] != fr.fdp_vertex)
        (*weight)[k] = float((*weight)[k] * notch[k] / own_notch);
    }
  }
}

}  // namespace

void build_rig(BuiltinFace& face, const Geometry& g) {
  BuiltinRig& rig = face.rig;
  const FaceModel& m = face.model;
  const Mesh& mesh = m.mesh;
  const std::uint32_t n_skin = mesh.submeshes[0].vertex_count;
  const auto pos = [&](std::string_view id) { return mesh.positions[fdp_vertex(m, id)]; };
  rig.jaw_hinge = {0.f, 0.5f * (pos("10.1").y + pos("10.5").y), pos("10.3").z + 0.025f};
  face.supported_faps.clear();
  for (const Spec& s : kSpecs) {
    BuiltinRig::FapRig& fr = rig.faps[std::size_t(s.fap - 1)];
    fr = {};
    fr.kind = s.kind;
    fr.min_value = s.min;
    fr.max_value = s.max;
    fr.growth = s.growth;
    face.supported_faps.push_back(s.fap);
    const FapInfo& info = fap_info(s.fap);
    switch (s.kind) {
      case Kind::kFalloff: {
        fr.fdp_vertex = fdp_vertex(m, info.fdp);
        const glm::vec3 c = mesh.positions[fr.fdp_vertex];
        const glm::vec3 inv_r(1.f / s.rx, 1.f / s.ry, 1.f / s.rz);
        for (std::uint32_t v = 0; v < n_skin; ++v) {
          const glm::vec3 p = mesh.positions[v];
          const float t = glm::length((p - c) * inv_r);
          if (t >= 1.f + s.growth) continue;
          const SkinInfo& si = g.info[v];
          // Across the closed lips the falloff must not leak to the other lip; beyond the
          // corners it may (the skin is continuous there).
          const float beyond = float(smooth01((std::abs(p.x) - g.mouth_inner_x) / 0.006));
          float side = 1.f;
          if (s.side == Side::kUpperLip && si.mouth_lower) side = beyond;
          if (s.side == Side::kLowerLip && !si.mouth_lower) side = beyond;
          if (s.side == Side::kBrow && si.eye >= 0 && !si.eye_upper) side = 0.f;
          if (s.side == Side::kCheek && si.eye >= 0 && si.eye_upper) side = 0.f;
          if (side <= 0.f) continue;
          fr.vertices.push_back(v);
          fr.dist.push_back(t);
          fr.side.push_back(side);
        }
        break;
      }
      case Kind::kJaw:
      case Kind::kJawShift: {
        fr.fdp_vertex = fdp_vertex(m, "2.1");
        const float x_ic = g.mouth_inner_x;
        for (std::uint32_t v = 0; v < n_skin; ++v) {
          const glm::vec3 p = mesh.positions[v];
          const SkinInfo& si = g.info[v];
          if (!si.mouth_lower) continue;
          // The lower lip rides on the jaw; beside the mouth the jaw's pull fades upward
          // over a band that widens toward the cheeks; behind the hinge nothing moves.
          const double lat = std::max(0.0, double(std::abs(p.x)) - x_ic);
          const double delta = 0.002 + 0.8 * lat;
          const double inner = delta * (1 - smooth01(lat / 0.004));
          const double depth = double(g.mouth_y) - p.y;
          const double fv = smooth01((depth + inner) / delta);
          const double fb = smooth01((p.z - (rig.jaw_hinge.z - 0.005)) / 0.03);
          const float w = float(fv * fb);
          if (w <= 0.f) continue;
          fr.vertices.push_back(v);
          fr.dist.push_back(w);
        }
        break;
      }
      case Kind::kLid: {
        fr.eye = (s.fap == 19 || s.fap == 21) ? 0 : 1;
        fr.upper = s.fap <= 20;
        fr.fdp_vertex = fdp_vertex(m, info.fdp);
        const float u_f = g.info[fr.fdp_vertex].eye_u;
        for (std::uint32_t v = 0; v < n_skin; ++v) {
          const SkinInfo& si = g.info[v];
          if (si.eye != fr.eye || si.eye_upper != fr.upper || std::abs(si.eye_u) >= 1.f) continue;
          // Weight 1 along the margin (scaled by its height so the lid closes evenly to the
          // corners), fading to 0 at the lid crease / the cheek.
          const float taper = std::min(1.f, lid_taper(si.eye_u) / lid_taper(u_f));
          const float vm = lid_taper(si.eye_u) / 2.2f;  // |v| of the margin
          const float s01 = (std::abs(si.eye_v) - vm) / std::max(1e-3f, 1.f - vm);
          const float w = taper * (1.f - float(smooth01(s01 / 0.85)));
          if (w <= 0.f) continue;
          fr.vertices.push_back(v);
          fr.dist.push_back(v == fr.fdp_vertex ? 1.f : w);
        }
        break;
      }
      case Kind::kEyeball: {
        fr.eye = (s.fap == 23 || s.fap == 25) ? 0 : 1;
        fr.fdp_vertex = fdp_vertex(m, fr.eye == 0 ? "3.5" : "3.6");
        break;
      }
      case Kind::kHead:
        fr.fdp_vertex = fdp_vertex(m, "7.1");
        break;
      case Kind::kNone:
        break;
    }
  }
  apply_notches(face);
}

// Adds FAP `fap`'s displacement field at `value` to `out` (skin FAPs only).
void add_field(const BuiltinFace& f, int fap, float value, std::span<glm::vec3> out) {
  const BuiltinRig::FapRig& fr = f.rig.faps[std::size_t(fap - 1)];
  const auto& P = f.model.mesh.positions;
  switch (fr.kind) {
    case Kind::kFalloff: {
      const glm::vec3 step = fap_dir(fap) * float(double(value) * f.model.fapu.unit_of_fap(fap));
      const float vmax = std::max(std::abs(fr.min_value), std::abs(fr.max_value));
      // The region widens with the amplitude (non-linear away from the FDP, exact at it).
      const float scale = 1.f / (1.f + fr.growth * std::min(1.f, std::abs(value) / vmax));
      for (std::size_t k = 0; k < fr.vertices.size(); ++k)
        out[fr.vertices[k]] += step * (fr.side[k] * falloff(fr.dist[k] * scale));
      break;
    }
    case Kind::kJaw: {
      const JawPose jp = jaw_pose(f, value);
      const glm::vec3 H = f.rig.jaw_hinge;
      for (std::size_t k = 0; k < fr.vertices.size(); ++k) {
        const glm::vec3 p = P[fr.vertices[k]];
        out[fr.vertices[k]] += fr.dist[k] * (H + jp.R * (p - H) + jp.T - p);
      }
      break;
    }
    case Kind::kJawShift: {
      const glm::vec3 step = fap_dir(fap) * float(double(value) * f.model.fapu.unit_of_fap(fap));
      for (std::size_t k = 0; k < fr.vertices.size(); ++k) out[fr.vertices[k]] += fr.dist[k] * step;
      break;
    }
    case Kind::kLid: {
      const LidPose lp = lid_pose(f, fr, fap, value);
      for (std::size_t k = 0; k < fr.vertices.size(); ++k) {
        const glm::vec3 p = P[fr.vertices[k]];
        const glm::vec3 rot = lp.R * (p - lp.centre) + lp.centre - p;
        out[fr.vertices[k]] += fr.dist[k] * (rot + glm::vec3(0.f, 0.f, lp.dz));
      }
      break;
    }
    default:
      break;
  }
}

namespace {

const SubMesh& eye_submesh(const BuiltinFace& f, int eye) {
  const int s = f.model.mesh.find_submesh(eye == 0 ? "left_eye" : "right_eye");
  return f.model.mesh.submeshes[std::size_t(s)];
}

glm::vec3 eyeball_axis(int fap) {
  return (fap == 23 || fap == 24) ? glm::vec3(0, 1, 0) : glm::vec3(1, 0, 0);
}

}  // namespace

void build_fat(BuiltinFace& face) {
  Fat& fat = face.model.fat;
  fat = {};
  const std::size_t n = face.model.mesh.vertex_count();
  std::vector<glm::vec3> buf(n);
  const float threshold = float(1e-4 * face.model.fapu.ES0);
  for (int fap : face.supported_faps) {
    const BuiltinRig::FapRig& fr = face.rig.faps[std::size_t(fap - 1)];
    if (fr.kind == Kind::kHead) continue;  // applied by the evaluation's head step
    FatTable& t = fat.get_or_add(fap);
    if (fr.kind == Kind::kEyeball) {
      const SubMesh& s = eye_submesh(face, fr.eye);
      FatRigidEntry r;
      r.first_vertex = s.first_vertex;
      r.vertex_count = s.vertex_count;
      r.pivot = face.rig.eye_centre[std::size_t(fr.eye)];
      r.axis = eyeball_axis(fap);
      r.angle_per_unit = 1.f;
      t.rigids.push_back(r);
      continue;
    }
    FatMeshEntry e;
    const auto lo = std::int32_t(std::lround(fr.min_value)),
               hi = std::int32_t(std::lround(fr.max_value));
    if (lo < 0)
      e.borders = {lo, lo / 2, 0, hi / 2, hi};
    else
      e.borders = {0, hi / 2, hi};
    const std::size_t nb = e.borders.size(), ni = nb - 1;
    // Displacement of each region vertex at each border.
    std::vector<glm::vec3> at(fr.vertices.size() * nb);
    for (std::size_t b = 0; b < nb; ++b) {
      std::fill(buf.begin(), buf.end(), glm::vec3(0.f));
      add_field(face, fap, float(e.borders[b]), buf);
      for (std::size_t k = 0; k < fr.vertices.size(); ++k) at[k * nb + b] = buf[fr.vertices[k]];
    }
    const double unit = face.model.fapu.unit_of_fap(fap);
    for (std::size_t k = 0; k < fr.vertices.size(); ++k) {
      bool moves = false;
      for (std::size_t b = 0; b < nb; ++b) moves = moves || glm::length(at[k * nb + b]) > threshold;
      if (!moves) continue;
      e.vertices.push_back(fr.vertices[k]);
      for (std::size_t i = 0; i < ni; ++i) {
        const double w = double(e.borders[i + 1] - e.borders[i]) * unit;
        e.displacements.push_back(glm::vec3(glm::dvec3(at[k * nb + i + 1] - at[k * nb + i]) / w));
      }
    }
    t.meshes.push_back(std::move(e));
  }
  validate_fat(fat, n, "builtin face FAT");
}

}  // namespace builtin_detail

std::array<float, 2> builtin_fap_range(const BuiltinFace& face, int fap) {
  if (fap < 1 || fap > kNumFaps) return {0.f, 0.f};
  const auto& fr = face.rig.faps[std::size_t(fap - 1)];
  if (fr.kind == BuiltinRig::Kind::kNone) return {0.f, 0.f};
  return {fr.min_value, fr.max_value};
}

void builtin_fap_displacement(const BuiltinFace& face, int fap, float value,
                              std::span<glm::vec3> out) {
  using builtin_detail::add_field;
  if (out.size() != face.model.mesh.vertex_count())
    throw Error("builtin_fap_displacement: output size does not match the mesh");
  std::fill(out.begin(), out.end(), glm::vec3(0.f));
  if (fap < 1 || fap > kNumFaps) return;
  const auto& fr = face.rig.faps[std::size_t(fap - 1)];
  if (fr.kind == BuiltinRig::Kind::kEyeball) {
    const SubMesh& s = builtin_detail::eye_submesh(face, fr.eye);
    const glm::vec3 c = face.rig.eye_centre[std::size_t(fr.eye)];
    const glm::mat3 R =
        axis_angle(builtin_detail::eyeball_axis(fap), float(double(value) * kAngleUnit));
    for (std::uint32_t v = s.first_vertex; v < s.first_vertex + s.vertex_count; ++v) {
      const glm::vec3 p = face.model.mesh.positions[v];
      out[v] = R * (p - c) + c - p;
    }
    return;
  }
  add_field(face, fap, value, out);
}

void pose_builtin_face(const BuiltinFace& face, const FapFrame& frame,
                       const glm::vec3* head_translation, std::span<glm::vec3> out) {
  using builtin_detail::add_field;
  const auto& P = face.model.mesh.positions;
  if (out.size() != P.size()) throw Error("pose_builtin_face: output size does not match the mesh");
  std::copy(P.begin(), P.end(), out.begin());
  auto val = [&](int fap) { return frame.has(fap) ? frame.get(fap) : 0.f; };
  // Skin: the FAPs' displacement fields add up.
  for (int fap : face.supported_faps) {
    const auto kind = face.rig.faps[std::size_t(fap - 1)].kind;
    if (kind == BuiltinRig::Kind::kEyeball || kind == BuiltinRig::Kind::kHead) continue;
    const float v = val(fap);
    if (v != 0.f) add_field(face, fap, v, out);
  }
  // Eyeballs: rigid, yaw then pitch (the FAT's ascending FAP order).
  for (int eye = 0; eye < 2; ++eye) {
    const float yaw = val(eye == 0 ? 23 : 24), pitch = val(eye == 0 ? 25 : 26);
    if (yaw == 0.f && pitch == 0.f) continue;
    const glm::mat3 R = axis_angle({1, 0, 0}, float(pitch * kAngleUnit)) *
                        axis_angle({0, 1, 0}, float(yaw * kAngleUnit));
    const SubMesh& s = builtin_detail::eye_submesh(face, eye);
    const glm::vec3 c = face.rig.eye_centre[std::size_t(eye)];
    for (std::uint32_t v = s.first_vertex; v < s.first_vertex + s.vertex_count; ++v)
      out[v] = R * (P[v] - c) + c;
  }
  // Head: rotation about 7.1, then translation.
  const float pitch = val(48), yaw = val(49), roll = val(50);
  const glm::vec3 T = head_translation ? *head_translation : glm::vec3(0.f);
  if (pitch != 0.f || yaw != 0.f || roll != 0.f || T != glm::vec3(0.f)) {
    const glm::mat3 R = head_rotation(pitch, yaw, roll);
    const glm::vec3 pivot = P[face.rig.faps[47].fdp_vertex];
    for (glm::vec3& p : out) p = R * (p - pivot) + pivot + T;
  }
}

std::vector<glm::vec3> pose_builtin_sequence(const BuiltinFace& face, const FapSequence& seq,
                                             bool world) {
  const std::size_t n = face.model.mesh.vertex_count();
  std::vector<glm::vec3> all(n * seq.frames.size());
  for (std::size_t k = 0; k < seq.frames.size(); ++k) {
    const glm::vec3* T = k < seq.head_translation.size() ? &seq.head_translation[k] : nullptr;
    std::span<glm::vec3> out(all.data() + k * n, n);
    pose_builtin_face(face, seq.frames[k], T, out);
    if (world) to_world(face, out);
  }
  return all;
}

}  // namespace fapstream
