// Face Cap head FDP map tool (docs/facecap.md).
//   bench_facecap_fdp_tool pick GLB OUT.fdp     choose the FDPs from the geometry and the morph
//                                              targets, print why, write the map
//   bench_facecap_fdp_tool render GLB FDP OUT.png   neutral head, front + profile, FDPs marked
//   bench_facecap_fdp_tool shapes GLB [N]       top-N displaced head vertices of every target
// Not a benchmark: a reproducible record of how examples/facecap/facecap.fdp was made.
#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <functional>
#include <map>
#include <set>
#include <string>
#include <vector>

#include <glm/geometric.hpp>
#include <glm/vec3.hpp>

#include "fapstream/common/error.hpp"
#include "fapstream/common/fdp_map.hpp"
#include "fapstream/common/files.hpp"
#include "fapstream/common/mesh.hpp"
#include "fapstream/encoder/livelink.hpp"

#include "soft_raster.hpp"

namespace fapstream {
namespace {

const std::vector<std::string> kTargets = {
    "browInnerUp",      "browDown_L",       "browDown_R",     "browOuterUp_L",  "browOuterUp_R",
    "eyeLookUp_L",      "eyeLookUp_R",      "eyeLookDown_L",  "eyeLookDown_R",  "eyeLookIn_L",
    "eyeLookIn_R",      "eyeLookOut_L",     "eyeLookOut_R",   "eyeBlink_L",     "eyeBlink_R",
    "eyeSquint_L",      "eyeSquint_R",      "eyeWide_L",      "eyeWide_R",      "cheekPuff",
    "cheekSquint_L",    "cheekSquint_R",    "noseSneer_L",    "noseSneer_R",    "jawOpen",
    "jawForward",       "jawLeft",          "jawRight",       "mouthFunnel",    "mouthPucker",
    "mouthLeft",        "mouthRight",       "mouthRollUpper", "mouthRollLower", "mouthShrugUpper",
    "mouthShrugLower",  "mouthClose",       "mouthSmile_L",   "mouthSmile_R",   "mouthFrown_L",
    "mouthFrown_R",     "mouthDimple_L",    "mouthDimple_R",  "mouthUpperUp_L", "mouthUpperUp_R",
    "mouthLowerDown_L", "mouthLowerDown_R", "mouthPress_L",   "mouthPress_R",   "mouthStretch_L",
    "mouthStretch_R",   "tongueOut"};

// Frame 0 = neutral, frame 1 + k = target k alone at weight 1.
AnimatedMesh load_shapes(const std::string& glb) {
  MorphDrive d;
  d.targets = kTargets;
  d.weights.assign((kTargets.size() + 1) * kTargets.size(), 0.f);
  for (std::size_t k = 0; k < kTargets.size(); ++k) d.weights[(k + 1) * kTargets.size() + k] = 1.f;
  return import_gltf_driven(glb, d);
}

struct Rig {
  AnimatedMesh a;
  const SubMesh* head = nullptr;
  int eye_l = -1, eye_r = -1;  // sub-mesh on the face's left (+x) / right
  float scale = 1;             // head width, for relative thresholds
  std::vector<glm::vec3> n() const { return {a.frame(0).begin(), a.frame(0).end()}; }
  glm::vec3 p(std::uint32_t v) const { return a.frame(0)[v]; }
  glm::vec3 d(const std::string& t, std::uint32_t v) const {
    const auto k =
        static_cast<std::size_t>(std::find(kTargets.begin(), kTargets.end(), t) - kTargets.begin());
    return a.frame(k + 1)[v] - a.frame(0)[v];
  }
};

Rig load_rig(const std::string& glb) {
  Rig r;
  r.a = load_shapes(glb);
  const int h = r.a.mesh.find_submesh("head");
  if (h < 0) throw Error(glb + ": no sub-mesh 'head'");
  r.head = &r.a.mesh.submeshes[static_cast<std::size_t>(h)];
  float lo = 1e30f, hi = -1e30f;
  for (std::uint32_t v = r.head->first_vertex; v < r.head->first_vertex + r.head->vertex_count;
       ++v) {
    lo = std::min(lo, r.p(v).x);
    hi = std::max(hi, r.p(v).x);
  }
  r.scale = hi - lo;
  double cx[2] = {0, 0};
  const int e[2] = {r.a.mesh.find_submesh("eyeLeft"), r.a.mesh.find_submesh("eyeRight")};
  for (int i = 0; i < 2; ++i) {
    const SubMesh& s = r.a.mesh.submeshes[static_cast<std::size_t>(e[i])];
    for (std::uint32_t v = s.first_vertex; v < s.first_vertex + s.vertex_count; ++v)
      cx[i] += r.p(v).x;
  }
  r.eye_l = cx[0] > cx[1] ? e[0] : e[1];
  r.eye_r = cx[0] > cx[1] ? e[1] : e[0];
  return r;
}

// argmax of score over the head vertices passing keep; throws when none passes.
std::uint32_t best(const Rig& r, const std::function<bool(std::uint32_t)>& keep,
                   const std::function<double(std::uint32_t)>& score, const char* what) {
  double bs = -1e300;
  std::int64_t bv = -1;
  for (std::uint32_t v = r.head->first_vertex; v < r.head->first_vertex + r.head->vertex_count;
       ++v) {
    if (!keep(v)) continue;
    const double s = score(v);
    if (s > bs) {
      bs = s;
      bv = v;
    }
  }
  if (bv < 0) throw Error(std::string("no candidate for ") + what);
  return static_cast<std::uint32_t>(bv);
}

std::uint32_t best_in(const Rig& r, const SubMesh& s,
                      const std::function<double(std::uint32_t)>& score) {
  double bs = -1e300;
  std::uint32_t bv = s.first_vertex;
  for (std::uint32_t v = s.first_vertex; v < s.first_vertex + s.vertex_count; ++v)
    if (score(v) > bs) {
      bs = score(v);
      bv = v;
    }
  (void)r;
  return bv;
}

// Vertices on boundary edges of the head (edges used by one triangle), grouped into loops.
std::vector<std::vector<std::uint32_t>> boundary_loops(const Rig& r) {
  std::map<std::pair<std::uint32_t, std::uint32_t>, int> count;
  const SubMesh& h = *r.head;
  for (std::uint32_t t = h.first_triangle; t < h.first_triangle + h.triangle_count; ++t)
    for (int k = 0; k < 3; ++k) {
      std::uint32_t a = r.a.mesh.triangles[t][static_cast<std::size_t>(k)],
                    b = r.a.mesh.triangles[t][static_cast<std::size_t>((k + 1) % 3)];
      count[{std::min(a, b), std::max(a, b)}]++;
    }
  std::map<std::uint32_t, std::vector<std::uint32_t>> adj;
  for (const auto& [e, c] : count)
    if (c == 1) {
      adj[e.first].push_back(e.second);
      adj[e.second].push_back(e.first);
    }
  std::set<std::uint32_t> seen;
  std::vector<std::vector<std::uint32_t>> loops;
  for (const auto& [v, nb] : adj) {
    if (seen.count(v)) continue;
    std::vector<std::uint32_t> loop, stack{v};
    while (!stack.empty()) {
      const std::uint32_t u = stack.back();
      stack.pop_back();
      if (!seen.insert(u).second) continue;
      loop.push_back(u);
      for (std::uint32_t w : adj[u]) stack.push_back(w);
    }
    loops.push_back(loop);
  }
  return loops;
}

void print_v(const Rig& r, const char* id, std::uint32_t v, const std::string& why) {
  const glm::vec3 p = r.p(v);
  std::printf("%-5s %5u  (%8.3f %8.3f %8.3f)  %s\n", id, v, p.x, p.y, p.z, why.c_str());
}

struct Pick {
  std::string id;
  std::uint32_t v;
  std::string why;
};

std::vector<Pick> pick(const Rig& r) {
  std::vector<Pick> out;
  std::map<std::string, std::uint32_t> at;
  auto put = [&](const std::string& id, std::uint32_t v, const std::string& why) {
    out.push_back({id, v, why});
    at[id] = v;
  };
  const float s = r.scale;
  auto len = [&](const std::string& t, std::uint32_t v) {
    return static_cast<double>(glm::length(r.d(t, v)));
  };
  auto all = [](std::uint32_t) { return true; };
  auto mid = [&](std::uint32_t v) { return std::abs(r.p(v).x) < 0.01f * s; };

  // Eyes: pupil = front-most vertex of each eyeball.
  const SubMesh& el = r.a.mesh.submeshes[static_cast<std::size_t>(r.eye_l)];
  const SubMesh& er = r.a.mesh.submeshes[static_cast<std::size_t>(r.eye_r)];
  put("3.5", best_in(r, el, [&](std::uint32_t v) { return r.p(v).z; }),
      "front-most vertex of the +x eyeball (node " + el.name + ")");
  put("3.6", best_in(r, er, [&](std::uint32_t v) { return r.p(v).z; }),
      "front-most vertex of the -x eyeball (node " + er.name + ")");

  // Eyelids and corners from the eye-opening boundary loops (the head mesh has a hole at
  // each eye): the loop nearest each pupil. 3.1/3.2 = its vertex of largest eyeBlink
  // displacement, 3.3/3.4 = the lower-lid loop vertex (eyeBlink moves it < 20% of 3.1) nearest
  // the closed upper lid, corners = its extreme-x vertices.
  const std::vector<std::vector<std::uint32_t>> loops = boundary_loops(r);
  for (const auto& [pupil, up, lo, outer, inner, blink, sign] :
       {std::tuple{"3.5", "3.1", "3.3", "3.7", "3.11", "eyeBlink_L", 1.f},
        std::tuple{"3.6", "3.2", "3.4", "3.12", "3.8", "eyeBlink_R", -1.f}}) {
    const std::vector<std::uint32_t>* eye = nullptr;
    float bd = 1e30f;
    for (const auto& l : loops) {
      if (l.size() < 8) continue;
      glm::vec3 c(0.f);
      for (std::uint32_t v : l) c += r.p(v);
      c /= static_cast<float>(l.size());
      const float dist = glm::length(c - r.p(at[pupil]));
      if (dist < bd) {
        bd = dist;
        eye = &l;
      }
    }
    auto on = [&](std::uint32_t v) { return std::find(eye->begin(), eye->end(), v) != eye->end(); };
    const std::uint32_t u = best(
        r, on, [&](std::uint32_t v) { return len(blink, v); }, up);
    put(up, u, std::string("eye-opening loop vertex of largest ") + blink + " displacement");
    float yc = 0;
    for (std::uint32_t v : *eye) yc += r.p(v).y / static_cast<float>(eye->size());
    put(lo,
        best(
            r, [&](std::uint32_t v) { return on(v) && r.p(v).y < yc; },
            [&](std::uint32_t v) { return -std::abs(r.p(v).x - r.p(u).x); }, lo),
        "lower-lid loop vertex (below the loop's mean height) nearest the upper lid's x");
    put(outer,
        best(
            r, on, [&, sign = sign](std::uint32_t v) { return r.p(v).x * sign; }, outer),
        "eye-opening loop: outermost x");
    put(inner,
        best(
            r, on, [&, sign = sign](std::uint32_t v) { return -r.p(v).x * sign; }, inner),
        "eye-opening loop: innermost x");
  }
  // The vertex a morph target moves most, anywhere on the head.
  auto put_largest = [&](const char* id, const char* shape) {
    put(id,
        best(
            r, all, [&](std::uint32_t v) { return len(shape, v); }, id),
        std::string("largest ") + shape + " displacement");
  };
  // Brows.
  put("4.1",
      best(
          r, [&](std::uint32_t v) { return r.p(v).x > 0; },
          [&](std::uint32_t v) { return len("browInnerUp", v); }, "4.1"),
      "largest browInnerUp displacement, x > 0");
  put("4.2",
      best(
          r, [&](std::uint32_t v) { return r.p(v).x < 0; },
          [&](std::uint32_t v) { return len("browInnerUp", v); }, "4.2"),
      "largest browInnerUp displacement, x < 0");
  put_largest("4.5", "browOuterUp_L");
  put_largest("4.6", "browOuterUp_R");
  for (const auto& [id, a, b, down] : {std::tuple{"4.3", "4.1", "4.5", "browDown_L"},
                                       std::tuple{"4.4", "4.2", "4.6", "browDown_R"}}) {
    const double mx = 0.5 * (r.p(at[a]).x + r.p(at[b]).x),
                 half = 0.1 * std::abs(r.p(at[b]).x - r.p(at[a]).x);
    put(id,
        best(
            r, [&](std::uint32_t v) { return std::abs(r.p(v).x - mx) < half; },
            [&, down = down](std::uint32_t v) { return len(down, v); }, id),
        std::string("largest ") + down +
            " displacement within 10% of the brow length of the midpoint of " + a + "-" + b);
  }
  // Cheeks.
  put_largest("5.3", "cheekSquint_L");
  put_largest("5.4", "cheekSquint_R");
  // Nose.
  put("9.3",
      best(
          r, mid, [&](std::uint32_t v) { return r.p(v).z; }, "9.3"),
      "front-most midline vertex");
  put_largest("9.1", "noseSneer_L");
  put_largest("9.2", "noseSneer_R");

  // Mouth: the inner lip contour is the boundary loop around the mouth opening (the loop
  // that jawOpen moves most, on average).
  const std::vector<std::uint32_t>* mouth = nullptr;
  double bm = -1;
  for (const auto& l : loops) {
    double lmax = 0;
    glm::vec3 c(0.f);
    for (std::uint32_t v : l) {
      lmax = std::max(lmax, len("jawOpen", v));
      c += r.p(v);
    }
    c /= static_cast<float>(l.size());
    std::size_t still = 0;
    for (std::uint32_t v : l) still += len("jawOpen", v) < 0.2 * lmax;
    const double frac = static_cast<double>(still) / static_cast<double>(l.size());
    std::printf(
        "# boundary loop: %zu vertices, centre (%.3f %.3f %.3f), max jawOpen %.4f, %.0f%% still\n",
        l.size(), c.x, c.y, c.z, lmax, 100 * frac);
    // The mouth: a loop on the midline whose upper half stays while jawOpen drags the lower.
    if (l.size() >= 16 && std::abs(c.x) < 0.02f * s && frac > 0.25 && frac < 0.75 && lmax > bm) {
      bm = lmax;
      mouth = &l;
    }
  }
  if (!mouth) throw Error("no mouth loop");
  // Lower lip = the half of the loop that jawOpen moves more than half its loop maximum.
  double jmax = 0;
  for (std::uint32_t v : *mouth) jmax = std::max(jmax, len("jawOpen", v));
  auto in_loop = [&](std::uint32_t v) {
    return std::find(mouth->begin(), mouth->end(), v) != mouth->end();
  };
  auto lower = [&](std::uint32_t v) { return len("jawOpen", v) > 0.5 * jmax; };
  put("2.4",
      best(
          r, in_loop, [&](std::uint32_t v) { return r.p(v).x; }, "2.4"),
      "inner lip contour (mouth boundary loop): max x");
  put("2.5",
      best(
          r, in_loop, [&](std::uint32_t v) { return -r.p(v).x; }, "2.5"),
      "inner lip contour: min x");
  put("2.2",
      best(
          r, [&](std::uint32_t v) { return in_loop(v) && !lower(v); },
          [&](std::uint32_t v) { return -std::abs(r.p(v).x); }, "2.2"),
      "inner contour, upper lip (jawOpen < 50%), nearest x = 0");
  put("2.3",
      best(
          r, [&](std::uint32_t v) { return in_loop(v) && lower(v); },
          [&](std::uint32_t v) { return -std::abs(r.p(v).x); }, "2.3"),
      "inner contour, lower lip (jawOpen > 50%), nearest x = 0");
  for (const auto& [id, corner, upper] :
       {std::tuple{"2.6", "2.4", true}, std::tuple{"2.7", "2.5", true},
        std::tuple{"2.8", "2.4", false}, std::tuple{"2.9", "2.5", false}}) {
    const double x = 0.5 * r.p(at[corner]).x;
    put(id,
        best(
            r, [&, upper = upper](std::uint32_t v) { return in_loop(v) && lower(v) != upper; },
            [&](std::uint32_t v) { return -std::abs(r.p(v).x - x); }, id),
        std::string("inner contour, ") + (upper ? "upper" : "lower") + " lip, x halfway to " +
            corner);
  }
  // Outer lip: corners = largest mouthSmile displacement; midline points = front-most
  // midline vertices of each lip (between the inner contour and the nose / chin).
  put("8.3",
      best(
          r, [&](std::uint32_t v) { return !in_loop(v); },
          [&](std::uint32_t v) { return len("mouthSmile_L", v); }, "8.3"),
      "largest mouthSmile_L displacement (off the inner contour)");
  put("8.4",
      best(
          r, [&](std::uint32_t v) { return !in_loop(v); },
          [&](std::uint32_t v) { return len("mouthSmile_R", v); }, "8.4"),
      "largest mouthSmile_R displacement (off the inner contour)");
  const float y22 = r.p(at["2.2"]).y, y23 = r.p(at["2.3"]).y, y93 = r.p(at["9.3"]).y;
  put("8.1",
      best(
          r,
          [&](std::uint32_t v) {
            return mid(v) && r.p(v).y > y22 && r.p(v).y < 0.5f * (y22 + y93);
          },
          [&](std::uint32_t v) { return r.p(v).z; }, "8.1"),
      "front-most midline vertex of the upper lip (above 2.2, below halfway to the nose tip)");
  const float mouth_h = y22 - r.p(at["8.1"]).y;  // negative: 8.1 above 2.2
  put("8.2",
      best(
          r,
          [&](std::uint32_t v) {
            return mid(v) && r.p(v).y < y23 && r.p(v).y > y23 + 3.f * mouth_h && lower(v);
          },
          [&](std::uint32_t v) { return r.p(v).z; }, "8.2"),
      "front-most midline vertex of the lower lip (below 2.3, within 3 upper-lip heights)");
  for (const auto& [id, a, b, upper] :
       {std::tuple{"8.5", "8.1", "8.3", true}, std::tuple{"8.6", "8.1", "8.4", true},
        std::tuple{"8.7", "8.2", "8.3", false}, std::tuple{"8.8", "8.2", "8.4", false}}) {
    const glm::vec3 m = 0.5f * (r.p(at[a]) + r.p(at[b]));
    const float yin = r.p(at[upper ? (std::string(b) == "8.3" ? "2.6" : "2.7")
                                   : (std::string(b) == "8.3" ? "2.8" : "2.9")])
                          .y;
    put(id,
        best(
            r,
            [&, upper = upper](std::uint32_t v) {
              return !in_loop(v) && (upper ? r.p(v).y > yin : r.p(v).y < yin) &&
                     std::abs(r.p(v).x - m.x) < 0.02f * s;
            },
            [&](std::uint32_t v) {
              return -std::abs(r.p(v).y - m.y) - 0.3 * std::abs(r.p(v).z - m.z);
            },
            id),
        std::string("outer contour: vertex at x of the midpoint of ") + a + "-" + b +
            ", nearest its height, " + (upper ? "above" : "below") + " the inner contour");
  }
  // Cheek centres: cheekPuff peaks at the lip corners on this rig, so search lateral to them
  // (|x| > 1.4 |x(8.3)|), between the chin and the nostrils.
  for (const auto& [id, corner, sign] :
       {std::tuple{"5.1", "8.3", 1.f}, std::tuple{"5.2", "8.4", -1.f}}) {
    const float xc = std::abs(r.p(at[corner]).x), ytop = r.p(at["9.1"]).y, ybot = r.p(at["8.2"]).y;
    put(id,
        best(
            r,
            [&, sign = sign](std::uint32_t v) {
              return r.p(v).x * sign > 1.4f * xc && r.p(v).y < ytop && r.p(v).y > ybot &&
                     r.p(v).z > 0;
            },
            [&](std::uint32_t v) { return len("cheekPuff", v); }, id),
        std::string("largest cheekPuff displacement lateral to ") + corner + " (|x| > 1.4 |x(" +
            corner + ")|), between 8.2 and 9.1");
  }
  // Nose-lip junction: the midline point deepest below the chord nose tip -> 8.1.
  {
    const glm::vec3 a = r.p(at["9.3"]), b = r.p(at["8.1"]);
    const glm::vec3 dir = glm::normalize(b - a);
    // On the outer surface: no midline vertex at about the same height lies further forward
    // (the mouth's inside is also on the midline).
    auto front = [&](std::uint32_t v) {
      for (std::uint32_t w = r.head->first_vertex; w < r.head->first_vertex + r.head->vertex_count;
           ++w)
        if (mid(w) && std::abs(r.p(w).y - r.p(v).y) < 0.01f * s && r.p(w).z > r.p(v).z + 0.01f * s)
          return false;
      return true;
    };
    put("9.15",
        best(
            r,
            [&](std::uint32_t v) { return mid(v) && r.p(v).y < a.y && r.p(v).y > b.y && front(v); },
            [&](std::uint32_t v) {
              const glm::vec3 q = r.p(v) - a;
              return glm::length(q - glm::dot(q, dir) * dir) *
                     (r.p(v).z < a.z + glm::dot(q, dir) * dir.z ? 1.0 : -1.0);
            },
            "9.15"),
        "midline vertex deepest behind the chord 9.3 -> 8.1 (subnasale)");
  }
  // Chin: 2.1 = lowest midline vertex that jawOpen moves >= 80% of its maximum; 2.10 = the
  // front-most midline vertex between 8.2 and 2.1.
  {
    double jm = 0;
    for (std::uint32_t v = r.head->first_vertex; v < r.head->first_vertex + r.head->vertex_count;
         ++v)
      jm = std::max(jm, len("jawOpen", v));
    put("2.1",
        best(
            r, [&](std::uint32_t v) { return mid(v) && len("jawOpen", v) > 0.8 * jm; },
            [&](std::uint32_t v) { return -r.p(v).y; }, "2.1"),
        "lowest midline vertex moved >= 80% of the largest jawOpen displacement");
    const float y82 = r.p(at["8.2"]).y, y21 = r.p(at["2.1"]).y;
    put("2.10",
        best(
            r, [&](std::uint32_t v) { return mid(v) && r.p(v).y < y82 && r.p(v).y > y21; },
            [&](std::uint32_t v) {
              return r.p(v).z - 0.3 * std::abs(r.p(v).y - 0.5 * (y82 + y21));
            },
            "2.10"),
        "front-most midline vertex between 8.2 and 2.1 (chin boss)");
  }
  // Skull: 11.4 = highest vertex near the midline; 7.1 = back-most midline vertex at the
  // height of the nose-lip junction (the skull base is not modelled: see docs/facecap.md).
  put("11.4",
      best(
          r, [&](std::uint32_t v) { return std::abs(r.p(v).x) < 0.05f * s; },
          [&](std::uint32_t v) { return r.p(v).y; }, "11.4"),
      "highest vertex within 5% of the head width of x = 0");
  {
    const float y = r.p(at["9.15"]).y;
    put("7.1",
        best(
            r,
            [&](std::uint32_t v) {
              return std::abs(r.p(v).x) < 0.05f * s && std::abs(r.p(v).y - y) < 0.1f * s;
            },
            [&](std::uint32_t v) { return -r.p(v).z; }, "7.1"),
        "back-most vertex within 5% of x = 0 and 10% of the head width of the height of 9.15");
  }
  return out;
}

// --- Picture ------------------------------------------------------------------------------

using Image = bench::Canvas;

// Orthographic view: u = right on screen, v = up, depth toward the viewer.
struct Viewport {
  int x0, y0, w, h;
};

void draw(Image& img, const Mesh& mesh, std::span<const glm::vec3> pos, Viewport vp,
          glm::vec3 right, glm::vec3 up, glm::vec3 toward, const FdpMap& fdps, glm::vec3 lo,
          glm::vec3 hi) {
  const glm::vec3 c = 0.5f * (lo + hi);
  const float extent =
      std::max(std::abs(glm::dot(hi - lo, right)), std::abs(glm::dot(hi - lo, up))) * 0.55f;
  const float k = static_cast<float>(std::min(vp.w, vp.h)) / (2 * extent);
  auto proj = [&](glm::vec3 p) {
    const glm::vec3 q = p - c;
    return glm::vec3(
        static_cast<float>(vp.x0) + static_cast<float>(vp.w) / 2 + glm::dot(q, right) * k,
        static_cast<float>(vp.y0) + static_cast<float>(vp.h) / 2 - glm::dot(q, up) * k,
        glm::dot(q, toward));
  };
  auto inside = [&](int x, int y) {
    return x >= vp.x0 && y >= vp.y0 && x < vp.x0 + vp.w && y < vp.y0 + vp.h;
  };
  std::vector<glm::vec3> normals(pos.size());
  compute_normals(mesh, pos, normals);
  const glm::vec3 light = glm::normalize(toward + 0.5f * up + 0.3f * right);
  for (std::size_t si = 0; si < mesh.submeshes.size(); ++si) {
    const SubMesh& sm = mesh.submeshes[si];
    const bool eye = sm.name.rfind("eye", 0) == 0;
    for (std::uint32_t t = sm.first_triangle; t < sm.first_triangle + sm.triangle_count; ++t) {
      const Triangle& tr = mesh.triangles[t];
      const glm::vec3 a = proj(pos[tr[0]]), b = proj(pos[tr[1]]), d = proj(pos[tr[2]]);
      const glm::vec3 nrm = glm::normalize(normals[tr[0]] + normals[tr[1]] + normals[tr[2]]);
      const float shade = 0.25f + 0.75f * std::max(0.f, glm::dot(nrm, light));
      const std::array<float, 3> base =
          eye ? std::array<float, 3>{200, 210, 235} : std::array<float, 3>{235, 200, 175};
      // Truncated to whole levels first, as the picture has always been made.
      const glm::vec3 rgb(std::floor(base[0] * shade), std::floor(base[1] * shade),
                          std::floor(base[2] * shade));
      bench::raster_triangle(a, b, d, vp.x0, vp.y0, vp.x0 + vp.w, vp.y0 + vp.h, img.z.data(),
                             static_cast<std::size_t>(img.w),
                             [&](int x, int y, float, float, float) { img.px(x, y, rgb); });
    }
  }
  // Markers: colour by group; hidden points (behind the surface) drawn hollow.
  const std::map<int, glm::vec3> colours = {
      {2, {220, 0, 0}},   {3, {0, 90, 255}},  {4, {150, 0, 200}},
      {5, {0, 160, 0}},   {6, {255, 120, 0}}, {7, {0, 0, 0}},
      {8, {255, 0, 150}}, {9, {0, 170, 170}}, {11, {90, 60, 0}}};  // RGB 0..255
  for (const auto& [id, v] : fdps.points) {
    const glm::vec3 p = proj(pos[v]);
    const int px = static_cast<int>(p.x), py = static_cast<int>(p.y);
    if (!inside(px, py)) continue;
    const bool visible = p.z >= img.z[static_cast<std::size_t>(py * img.w + px)] - 0.02f * extent;
    const glm::vec3 col = colours.count(id.group) ? colours.at(id.group) : glm::vec3(0.f);
    for (int dy = -4; dy <= 4; ++dy)
      for (int dx = -4; dx <= 4; ++dx) {
        const int rr = dx * dx + dy * dy;
        if (rr <= 16 && (visible || rr >= 9) && inside(px + dx, py + dy))
          img.px(px + dx, py + dy, col);
      }
    img.text(px + 6, py - 5, id.str(), 2, col);
  }
}

int render(const std::string& glb, const std::string& fdp_path, const std::string& png) {
  const Rig r = load_rig(glb);
  const FdpMap fdps = read_fdp_map(fdp_path, r.a.vertex_count());
  const std::vector<glm::vec3> pos = r.n();
  glm::vec3 lo(1e30f), hi(-1e30f);
  for (const glm::vec3& p : pos) {
    lo = glm::min(lo, p);
    hi = glm::max(hi, p);
  }
  Image img(1600, 1600);
  // Top: front view (the face looks along +z, its left (+x) on the viewer's right) and the
  // right profile (viewer at -x, the face toward the image's right). Bottom: front close-ups
  // of the eyes and the mouth. Hidden points are drawn as rings.
  const glm::vec3 X(1, 0, 0), Y(0, 1, 0), Z(0, 0, 1);
  draw(img, r.a.mesh, pos, {0, 0, 800, 800}, X, Y, Z, fdps, lo, hi);
  draw(img, r.a.mesh, pos, {800, 0, 800, 800}, Z, Y, -X, fdps, lo, hi);
  auto box = [&](std::initializer_list<const char*> ids, float pad) {
    glm::vec3 a(1e30f), b(-1e30f);
    for (const char* id : ids) {
      const glm::vec3 p = pos[*fdps.vertex(id)];
      a = glm::min(a, p);
      b = glm::max(b, p);
    }
    const glm::vec3 m(pad);
    return std::pair{a - m, b + m};
  };
  const auto [elo, ehi] = box({"3.7", "3.12", "4.3", "3.3"}, 0.05f);
  draw(img, r.a.mesh, pos, {0, 800, 800, 800}, X, Y, Z, fdps, glm::vec3(elo.x, elo.y, elo.z),
       glm::vec3(ehi.x, ehi.y, elo.z));
  const auto [mlo, mhi] = box({"2.4", "2.5", "8.1", "8.2", "9.1", "9.2"}, 0.04f);
  draw(img, r.a.mesh, pos, {800, 800, 800, 800}, X, Y, Z, fdps, glm::vec3(mlo.x, mlo.y, mlo.z),
       glm::vec3(mhi.x, mhi.y, mlo.z));
  const std::vector<std::uint8_t> bytes = img.png();
  if (bytes.empty()) throw Error("PNG encoding failed");
  write_file_atomic(png, bytes);
  std::printf("wrote %s (%zu FDPs)\n", png.c_str(), fdps.points.size());
  return 0;
}

int run(int argc, char** argv) {
  const std::string cmd = argc > 1 ? argv[1] : "";
  if (cmd == "pick" && argc == 4) {
    const Rig r = load_rig(argv[2]);
    std::printf("# head width %.4f; eyes: +x %s, -x %s\n", r.scale,
                r.a.mesh.submeshes[static_cast<std::size_t>(r.eye_l)].name.c_str(),
                r.a.mesh.submeshes[static_cast<std::size_t>(r.eye_r)].name.c_str());
    FdpMap map;
    std::string text;
    for (const Pick& p : pick(r)) {
      print_v(r, p.id.c_str(), p.v, p.why);
      map.set(*FdpId::parse(p.id), p.v);
      text += "# " + p.id + ": " + p.why + "\n";
    }
    write_file_atomic(argv[3], text + format_fdp_map(map));
    return 0;
  }
  if (cmd == "render" && argc == 5) return render(argv[2], argv[3], argv[4]);
  if (cmd == "shapes" && argc >= 3) {
    const Rig r = load_rig(argv[2]);
    const int n = argc > 3 ? std::atoi(argv[3]) : 3;
    for (const std::string& t : kTargets) {
      std::vector<std::pair<double, std::uint32_t>> d;
      for (std::uint32_t v = r.head->first_vertex; v < r.head->first_vertex + r.head->vertex_count;
           ++v)
        d.push_back({glm::length(r.d(t, v)), v});
      std::sort(d.rbegin(), d.rend());
      std::printf("%-18s", t.c_str());
      for (int i = 0; i < n; ++i) {
        const glm::vec3 p = r.p(d[static_cast<std::size_t>(i)].second);
        std::printf("  %u %.3f (%.2f %.2f %.2f)", d[static_cast<std::size_t>(i)].second,
                    d[static_cast<std::size_t>(i)].first, p.x, p.y, p.z);
      }
      std::printf("\n");
    }
    return 0;
  }
  std::fprintf(stderr, "usage: %s pick GLB OUT.fdp | render GLB FDP OUT.png | shapes GLB [N]\n",
               argv[0]);
  return 2;
}

}  // namespace
}  // namespace fapstream

int main(int argc, char** argv) {
  try {
    return fapstream::run(argc, argv);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "error: %s\n", e.what());
    return 1;
  }
}
