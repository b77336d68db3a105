// Automatic FDPs from a glTF file (fdp_auto.hpp): the shapes probed one at a time, then the
// rules of place_shapes.cpp; and the map's text.
#include <algorithm>
#include <string>
#include <vector>

#include <glm/geometric.hpp>

#include "fapstream/common/error.hpp"
#include "fapstream/encoder/arkit.hpp"
#include "fapstream/encoder/fdp_auto.hpp"
#include "fapstream/encoder/livelink.hpp"

namespace fapstream {

ArkitHead load_arkit_head(const std::string& path, const std::vector<std::string>& meshes) {
  const GltfRig rig = inspect_gltf_rig(path, meshes);
  bool any = false;
  for (const std::string& t : rig.targets) any = any || match_arkit_name(t).shape >= 0;
  if (!any)
    throw Error(path +
                ": the named-shape FDP placement needs ARKit-named morph targets (jawOpen, "
                "eyeBlinkLeft, ... in any spelling); this file has none (the encoder places such "
                "a head from its animation: place_fdps_from_motion)");
  // Frame 0 the rest pose, frame 1 + k ARKit shape k alone at weight 1 (in the file's own
  // spelling, the halves of a split shape together: import_gltf_driven matches the names).
  MorphDrive probe;
  for (int k = 0; k < kArkitShapeCount; ++k) probe.targets.emplace_back(arkit_shape_name(k));
  const std::size_t nt = probe.targets.size();
  probe.weights.assign((nt + 1) * nt, 0.f);
  for (std::size_t t = 0; t < nt; ++t) probe.weights[(t + 1) * nt + t] = 1.f;
  const AnimatedMesh a = import_gltf_driven(path, probe, meshes);
  const std::size_t nv = a.vertex_count();
  const auto rest = a.frame(0);
  glm::vec3 lo(1e30f), hi(-1e30f);
  for (const glm::vec3& p : rest) {
    lo = glm::min(lo, p);
    hi = glm::max(hi, p);
  }
  // Below 1e-5 of the size a displacement is the importer's float noise (training.cpp too).
  const float noise = 1e-5f * glm::length(hi - lo);
  ArkitHead head;
  std::vector<ArkitShapeDelta>& shapes = head.shapes;
  for (int k = 0; k < kArkitShapeCount; ++k) {
    ArkitShapeDelta sd;
    sd.shape = k;
    sd.delta.resize(nv);
    const auto p = a.frame(static_cast<std::size_t>(k) + 1);
    bool moves = false;
    for (std::size_t v = 0; v < nv; ++v) {
      const glm::vec3 d = p[v] - rest[v];
      if (glm::length(d) > noise) {
        sd.delta[v] = d;
        moves = true;
      }
    }
    if (moves) shapes.push_back(std::move(sd));
  }
  head.rest = a.mesh;
  head.rest.positions.assign(rest.begin(), rest.end());
  // Stand-ins for the three shapes the face frame needs (VRoid's jawOpen is empty).
  const std::pair<const char*, std::vector<std::string>> stand_ins[] = {
      {"JawOpen", {"mouthOpen", "Fcl_MTH_A"}},
      {"EyeBlinkLeft", {"Fcl_EYE_Close_L"}},
      {"EyeBlinkRight", {"Fcl_EYE_Close_R"}}};
  for (const auto& [arkit, names] : stand_ins) {
    const int k = match_arkit_name(arkit).shape;
    bool have = false;
    for (const ArkitShapeDelta& sd : shapes) have = have || sd.shape == k;
    if (have) continue;
    for (const std::string& n : names) {
      if (std::find(rig.targets.begin(), rig.targets.end(), n) == rig.targets.end()) continue;
      MorphDrive one;
      one.targets = {n};
      one.weights = {0.f, 1.f};
      const AnimatedMesh b = import_gltf_driven(path, one, meshes);
      if (b.vertex_count() != nv) continue;
      ArkitShapeDelta sd;
      sd.shape = k;
      sd.delta.resize(nv);
      bool moves = false;
      for (std::size_t v = 0; v < nv; ++v) {
        const glm::vec3 d = b.frame(1)[v] - b.frame(0)[v];
        if (glm::length(d) > noise) {
          sd.delta[v] = d;
          moves = true;
        }
      }
      if (!moves) continue;
      shapes.push_back(std::move(sd));
      head.notes.push_back(std::string(arkit) + " is empty: " + n + " stands in");
      break;
    }
  }
  return head;
}

bool has_arkit_targets(const std::string& path, const std::vector<std::string>& meshes) {
  for (const std::string& t : inspect_gltf_rig(path, meshes).targets)
    if (match_arkit_name(t).shape >= 0) return true;
  return false;
}

FdpPlacement place_fdps_auto(const std::string& path, const std::vector<std::string>& meshes) {
  const ArkitHead head = load_arkit_head(path, meshes);
  try {
    FdpPlacement pl = place_fdps_from_shapes(head.rest, head.shapes);
    pl.notes = head.notes;
    return pl;
  } catch (const Error& e) {
    throw Error(path + ": " + e.what());
  }
}

std::string format_placement(const FdpPlacement& pl, const std::string& source) {
  std::string s = "# FDP map placed by `encoder --fdp auto` from " + source +
                  " (docs/extraction.md, \"Automatic FDPs\").\n"
                  "# Correct a line and rerun with --fdp THIS_FILE. Rule per point "
                  "(from, confidence):\n";
  for (const PlacedFdp& p : pl.points) {
    char conf[16];
    std::snprintf(conf, sizeof conf, "%.2f", p.confidence);
    s += "#   " + p.id.str() + ": " + p.why + " (" + p.from + ", " + conf + ")\n";
  }
  for (const std::string& n : pl.notes) s += "# Note: " + n + "\n";
  if (!pl.missing.empty()) s += "# Not placed (the FAPs that move them are left out of the FAT):\n";
  for (const MissingFdp& m : pl.missing) s += "#   " + m.id.str() + ": " + m.why + "\n";
  return s + format_fdp_map(pl.map);
}

}  // namespace fapstream
