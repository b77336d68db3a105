// The shapes training drive: what the rig can reach, sampled so the FAT fit sees every target
// on its own (no two FAPs that only ever moved together) and the mixtures a capture makes.
#include "fapstream/encoder/training.hpp"

#include <algorithm>
#include <cctype>
#include <cmath>
#include <iterator>
#include <span>

#include <glm/geometric.hpp>

#include "fapstream/common/error.hpp"
#include "fapstream/encoder/livelink.hpp"

namespace fapstream {
namespace {

// splitmix64: a fixed, portable sequence (std:: distributions differ between libraries).
struct Rng {
  std::uint64_t s;
  std::uint64_t next() {
    std::uint64_t z = (s += 0x9E3779B97F4A7C15ull);
    z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
    z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
    return z ^ (z >> 31);
  }
  double uniform() { return static_cast<double>(next() >> 11) * 0x1.0p-53; }  // [0, 1)
};

// An ARKit-style target name in one spelling: lower case, no '_', "_L"/"_R" as "left"/
// "right" ("eyeLookOut_L", "eyeLookOutLeft" and "EyeLookOutLeft" all -> "eyelookoutleft").
std::string canonical(std::string n) {
  if (n.size() > 2 && n[n.size() - 2] == '_' && (n.back() == 'L' || n.back() == 'R'))
    n = n.substr(0, n.size() - 2) + (n.back() == 'L' ? "left" : "right");
  std::string out;
  for (const char c : n)
    if (c != '_') out += static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return out;
}

// The gaze shapes follow the eye angles: ARKit sets eyeLook* with the eye rotation. Gains
// fitted on the four Live Link Face captures in shared/data (weight against angle in radians,
// r^2 1.00 for up/down, 0.5-0.97 for in/out; docs/extraction.md). Positive yaw turns both
// eyes to the performer's right, positive pitch looks down.
struct Gaze {
  const char* name;
  bool left;      // the performer's left eye
  int angle;      // 0 yaw, 1 pitch
  float gain;     // weight per radian on the side where it acts
  bool positive;  // acts for positive angles
};
constexpr Gaze kGaze[] = {
    {"eyelookoutleft", true, 0, 1.1f, false},  {"eyelookinleft", true, 0, 2.2f, true},
    {"eyelookupleft", true, 1, 2.2f, false},   {"eyelookdownleft", true, 1, 1.63f, true},
    {"eyelookoutright", false, 0, 1.1f, true}, {"eyelookinright", false, 0, 2.2f, false},
    {"eyelookupright", false, 1, 2.2f, false}, {"eyelookdownright", false, 1, 1.63f, true}};

// LeftEyeYaw - RightEyeYaw in every Live Link capture in shared/data: -0.063 rad, sd 0.002-0.005
// (ARKit's eyes converge by a fixed angle); their pitches are equal.
constexpr double kVergence = 0.063;

}  // namespace

ShapeTraining make_shape_training(const std::string& path, const FdpMap& fdps,
                                  const ShapeTrainingOptions& o) {
  const GltfRig rig = inspect_gltf_rig(path, o.meshes);
  const std::size_t nt = rig.targets.size();
  if (nt == 0) throw Error(path + ": no named morph targets to build a shapes FAT from");

  // Probe: the rest pose and every target alone at 1, to see what each one moves.
  MorphDrive probe;
  probe.targets = rig.targets;
  probe.weights.assign((nt + 1) * nt, 0.f);
  for (std::size_t t = 0; t < nt; ++t) probe.weights[(t + 1) * nt + t] = 1.f;
  const AnimatedMesh shapes = import_gltf_driven(path, probe, o.meshes);
  const std::size_t nv = shapes.vertex_count();
  const auto rest = shapes.frame(0);
  double diag = 0;
  {
    glm::vec3 lo(1e30f), hi(-1e30f);
    for (const glm::vec3& p : rest) {
      lo = glm::min(lo, p);
      hi = glm::max(hi, p);
    }
    diag = glm::length(hi - lo);
  }
  // A target is empty below 1e-5 of the head's size (float noise of the importer).
  const double empty_below = 1e-5 * diag;
  std::vector<std::uint32_t> fdp_vertices;
  for (const auto& [id, v] : fdps.points)
    if (v < nv) fdp_vertices.push_back(v);

  ShapeTraining out;
  std::vector<std::size_t> live;                  // non-empty targets
  std::vector<std::vector<std::uint32_t>> moved;  // per live target: vertices >= 10% of peak
  std::vector<std::vector<std::uint32_t>> fdp_moved;
  for (std::size_t t = 0; t < nt; ++t) {
    const auto p = shapes.frame(t + 1);
    double peak = 0;
    for (std::size_t v = 0; v < nv; ++v) peak = std::max<double>(peak, glm::length(p[v] - rest[v]));
    if (!(peak > empty_below)) {
      out.empty.push_back(rig.targets[t]);
      continue;
    }
    live.push_back(t);
    MorphTarget field;
    for (std::size_t v = 0; v < nv; ++v)
      if (glm::length(p[v] - rest[v]) > empty_below) {
        field.vertices.push_back(static_cast<std::uint32_t>(v));
        field.offsets.push_back(p[v] - rest[v]);
      }
    out.targets.push_back(std::move(field));
    out.target_index.push_back(t);
    std::vector<std::uint32_t> m;
    for (std::size_t v = 0; v < nv; ++v)
      if (glm::length(p[v] - rest[v]) >= 0.1 * peak) m.push_back(static_cast<std::uint32_t>(v));
    moved.push_back(std::move(m));
    std::vector<std::uint32_t> f;
    for (std::uint32_t v : fdp_vertices)
      if (glm::length(p[v] - rest[v]) >= std::max(0.1 * peak, 1e-3 * diag)) f.push_back(v);
    std::sort(f.begin(), f.end());
    fdp_moved.push_back(std::move(f));
  }
  if (live.empty()) throw Error(path + ": every morph target is empty");
  // With eye nodes the gaze shapes are driven by the eye angles only: set on their own they
  // would be skin motion that no FAP carries (the eye FAPs stay 0).
  const bool eyes = o.eyes && rig.eye_nodes;
  std::vector<int> gaze_target(std::size(kGaze), -1);
  if (eyes) {
    for (std::size_t g = 0; g < std::size(kGaze); ++g)
      for (std::size_t t = 0; t < nt; ++t)
        if (canonical(rig.targets[t]) == kGaze[g].name) gaze_target[g] = static_cast<int>(t);
    std::vector<std::size_t> kept;
    std::vector<std::vector<std::uint32_t>> kept_moved, kept_fdp;
    for (std::size_t i = 0; i < live.size(); ++i)
      if (std::find(gaze_target.begin(), gaze_target.end(), static_cast<int>(live[i])) ==
          gaze_target.end()) {
        kept.push_back(live[i]);
        kept_moved.push_back(std::move(moved[i]));
        kept_fdp.push_back(std::move(fdp_moved[i]));
      }
    live = std::move(kept);
    moved = std::move(kept_moved);
    fdp_moved = std::move(kept_fdp);
  }

  MorphDrive& d = out.drive;
  d.fps = 30.0;
  d.targets = rig.targets;
  // A new frame at rest; with eyes, each eye's gaze (yaw, pitch) in radians, its gaze shapes
  // set from its own angles.
  auto verged_frame = [&](float yaw, float pitch, float yaw_r, float pitch_r) -> std::span<float> {
    d.weights.resize(d.weights.size() + nt, 0.f);
    const std::span<float> w{d.weights.data() + d.weights.size() - nt, nt};
    if (eyes) {
      // With the roll Live Link reports for that gaze (its eyes turn yaw first, then pitch,
      // as the FAT's rigid entries do): the eye axes fitted on this drive then hold for the
      // captures.
      d.left_eye.push_back(livelink_eye_angles(yaw, pitch));
      d.right_eye.push_back(livelink_eye_angles(yaw_r, pitch_r));
      for (std::size_t g = 0; g < std::size(kGaze); ++g) {
        if (gaze_target[g] < 0) continue;
        const float a =
            kGaze[g].angle == 0 ? (kGaze[g].left ? yaw : yaw_r) : (kGaze[g].left ? pitch : pitch_r);
        const float on = kGaze[g].positive ? std::max(a, 0.f) : std::max(-a, 0.f);
        w[static_cast<std::size_t>(gaze_target[g])] = std::min(1.f, kGaze[g].gain * on);
      }
    }
    return w;
  };
  // Both eyes alike.
  auto frame = [&](float yaw = 0.f, float pitch = 0.f) {
    return verged_frame(yaw, pitch, yaw, pitch);
  };
  frame();  // rest
  const int steps = std::max(o.single_steps, 1);
  for (std::size_t t : live)
    for (int k = 1; k <= steps; ++k) {
      frame()[t] = static_cast<float>(k) / static_cast<float>(steps);
      ++out.singles;
    }
  if (o.pairs) {
    auto shares = [](const std::vector<std::uint32_t>& a, const std::vector<std::uint32_t>& b) {
      for (std::size_t i = 0, j = 0; i < a.size() && j < b.size();) {
        if (a[i] == b[j]) return true;
        a[i] < b[j] ? ++i : ++j;
      }
      return false;
    };
    for (std::size_t a = 0; a < live.size(); ++a)
      for (std::size_t b = a + 1; b < live.size(); ++b) {
        if (!shares(fdp_moved[a], fdp_moved[b]) && !shares(moved[a], moved[b])) continue;
        for (const auto& [wa, wb] : {std::pair{1.f, 1.f}, {1.f, 0.5f}, {0.5f, 1.f}}) {
          const std::span<float> w = frame();
          w[live[a]] = wa;
          w[live[b]] = wb;
          ++out.pairs;
        }
      }
  }
  Rng rng{o.seed};
  const std::size_t n_random =
      static_cast<std::size_t>(std::max(o.random_per_target, 0)) * live.size();
  const double p_on = std::min(1.0, o.random_active / static_cast<double>(live.size()));
  for (std::size_t r = 0; r < n_random; ++r) {
    // Half of the mixtures look somewhere (yaw +-0.5, pitch +-0.4 rad), as a face does, the
    // right eye turned in by ARKit's vergence +-0.03 rad and pitched +-0.01 apart: with both
    // eyes always alike their FAPs are collinear, and a clip fitted with the drive then split
    // the lid skin between them by its own small vergence (docs/extraction.md item 9).
    float yaw = 0.f, pitch = 0.f, yaw_r = 0.f, pitch_r = 0.f;
    if (eyes && rng.uniform() < 0.5) {
      yaw = static_cast<float>(rng.uniform() - 0.5);
      pitch = static_cast<float>(0.8 * (rng.uniform() - 0.5));
      yaw_r = yaw + static_cast<float>(kVergence + 0.06 * (rng.uniform() - 0.5));
      pitch_r = pitch + static_cast<float>(0.02 * (rng.uniform() - 0.5));
    }
    const std::span<float> w = verged_frame(yaw, pitch, yaw_r, pitch_r);
    for (std::size_t t : live)
      if (rng.uniform() < p_on) w[t] = static_cast<float>(1.0 - rng.uniform());  // (0, 1]
    ++out.random;
  }
  if (eyes)
    for (int yi = -2; yi <= 2; ++yi)
      for (int pi = -2; pi <= 2; ++pi) {
        if (yi == 0 && pi == 0) continue;
        frame(0.25f * static_cast<float>(yi), 0.2f * static_cast<float>(pi));
        ++out.eye_frames;
      }
  return out;
}

}  // namespace fapstream
