// The named-shape path of automatic FDP placement (fdp_auto.hpp). The rules are the ones that
// made examples/facecap/facecap.fdp (once bench/facecap_fdp_tool.cpp), generalised: the face
// frame comes from the shapes (eyeBlink left minus right = +x, the lids' closing motion = down),
// the eyeballs are the small separate parts nearest each blink, and thresholds are fractions of
// the skin's width, so no rule depends on the file's axes, units or vertex order.
#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <functional>
#include <map>
#include <numeric>
#include <optional>
#include <set>
#include <string>
#include <vector>

#include <glm/geometric.hpp>
#include <glm/mat4x4.hpp>
#include <glm/matrix.hpp>

#include "fapstream/common/error.hpp"
#include "fapstream/common/fap_table.hpp"
#include "fapstream/encoder/arkit.hpp"
#include "fapstream/encoder/fdp_auto.hpp"

#include "fdp_geometry.hpp"

namespace fapstream {
namespace {

int shape_index(const char* canonical) { return match_arkit_name(canonical).shape; }

// A rule that cannot place its point throws this; the point goes to `missing` with the text.
struct NotPlaced {
  std::string why;
};

struct Face {
  const Mesh& mesh;
  std::vector<glm::vec3> q;  // face-frame positions (see place())
  std::array<const std::vector<glm::vec3>*, kArkitShapeCount> d{};  // null: absent or empty
  std::vector<std::uint32_t> skin;  // candidate vertices: the skin's sub-mesh
  float s = 1;                      // skin width along x
  glm::vec3 p(std::uint32_t v) const { return q[v]; }
  bool has(int shape) const { return shape >= 0 && d[static_cast<std::size_t>(shape)]; }
  // Displacement length of `shape` at v (input units; rotation-invariant).
  double len(int shape, std::uint32_t v) const {
    return has(shape) ? static_cast<double>(glm::length((*d[static_cast<std::size_t>(shape)])[v]))
                      : 0.0;
  }
  double peak(int shape) const {
    double m = 0;
    for (std::uint32_t v : skin) m = std::max(m, len(shape, v));
    return m;
  }
  void need(int shape) const {
    if (!has(shape))
      throw NotPlaced{std::string(arkit_shape_name(shape)) + " is missing or moves nothing"};
  }
  // argmax of score over the skin vertices passing keep.
  std::uint32_t best(const std::function<bool(std::uint32_t)>& keep,
                     const std::function<double(std::uint32_t)>& score, const char* what) const {
    double bs = -1e300;
    std::int64_t bv = -1;
    for (std::uint32_t v : skin) {
      if (!keep(v)) continue;
      const double sc = score(v);
      // Ties go to the vertex nearer the input's first by position, not by index, so that the
      // vertex order does not decide (exact ties are rare: symmetric meshes).
      if (sc > bs || (sc == bs && bv >= 0 && q[v].x < q[static_cast<std::uint32_t>(bv)].x)) {
        bs = sc;
        bv = v;
      }
    }
    if (bv < 0) throw NotPlaced{std::string("no candidate vertex for ") + what};
    return static_cast<std::uint32_t>(bv);
  }
};

// Vertices on boundary edges of the given triangles (edges used by one triangle), grouped into
// connected boundary sets: the eye and mouth openings of a skin.
std::vector<std::vector<std::uint32_t>> boundary_loops(const Mesh& m, const SubMesh& sm) {
  std::map<std::pair<std::uint32_t, std::uint32_t>, int> count;
  for (std::uint32_t t = sm.first_triangle; t < sm.first_triangle + sm.triangle_count; ++t)
    for (int k = 0; k < 3; ++k) {
      const std::uint32_t a = m.triangles[t][static_cast<std::size_t>(k)],
                          b = m.triangles[t][static_cast<std::size_t>((k + 1) % 3)];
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

// Displacement-weighted centroid of a shape over the skin (input units).
glm::dvec3 centroid(const Mesh& m, const std::vector<glm::vec3>& d,
                    const std::vector<std::uint32_t>& verts) {
  glm::dvec3 c(0.0);
  double w = 0;
  for (std::uint32_t v : verts) {
    const double l = glm::length(d[v]);
    c += l * glm::dvec3(m.positions[v]);
    w += l;
  }
  return w > 0 ? c / w : c;
}

}  // namespace

namespace fdp_detail {

// Union-find over the triangles: the connected parts of the mesh (eyeballs, teeth, skin).
std::vector<std::uint32_t> components(const Mesh& m) {
  std::vector<std::uint32_t> parent(m.positions.size());
  std::iota(parent.begin(), parent.end(), 0u);
  const std::function<std::uint32_t(std::uint32_t)> find = [&](std::uint32_t v) {
    while (parent[v] != v) v = parent[v] = parent[parent[v]];
    return v;
  };
  for (const Triangle& t : m.triangles) {
    const std::uint32_t a = find(t[0]), b = find(t[1]), c = find(t[2]);
    parent[b] = a;
    parent[c] = a;
  }
  for (std::uint32_t v = 0; v < parent.size(); ++v) parent[v] = find(v);
  return parent;
}

// Least-squares sphere centre of the vertices (|p|^2 = 2 c.p + k, linear in c and k): the
// eyeball's centre whatever its vertex density.
glm::dvec3 sphere_centre(const Mesh& m, const std::vector<std::uint32_t>& verts) {
  glm::dvec3 mean(0.0);
  for (std::uint32_t v : verts) mean += glm::dvec3(m.positions[v]);
  mean /= static_cast<double>(verts.size());
  glm::dmat4 a(0.0);
  glm::dvec4 b(0.0);
  for (std::uint32_t v : verts) {
    const glm::dvec3 p = glm::dvec3(m.positions[v]) - mean;
    const glm::dvec4 row(2 * p.x, 2 * p.y, 2 * p.z, 1.0);
    const double rhs = glm::dot(p, p);
    for (int i = 0; i < 4; ++i) {
      for (int j = 0; j < 4; ++j) a[j][i] += row[i] * row[j];
      b[i] += row[i] * rhs;
    }
  }
  if (std::abs(glm::determinant(a)) < 1e-30) return mean;
  const glm::dvec4 c = glm::inverse(a) * b;
  return mean + glm::dvec3(c);
}

Ball fit_ball(const Mesh& m, std::vector<std::uint32_t> verts) {
  Ball b;
  b.centre = sphere_centre(m, verts);
  double s = 0, s2 = 0;
  for (std::uint32_t v : verts) {
    const double d = glm::length(glm::dvec3(m.positions[v]) - b.centre);
    s += d;
    s2 += d * d;
  }
  const double n = static_cast<double>(verts.size());
  b.radius = s / n;
  b.misfit = b.radius > 0 ? std::sqrt(std::max(0.0, s2 / n - b.radius * b.radius)) / b.radius : 1;
  b.verts = std::move(verts);
  return b;
}

}  // namespace fdp_detail

using fdp_detail::components;
using fdp_detail::fit_ball;
using fdp_detail::sphere_centre;

std::vector<FdpId> fdps_needed() {
  std::set<FdpId> s;
  for (const FapInfo& f : fap_table()) {
    if (f.motion != FapMotion::kTranslation || f.fdp.empty()) continue;
    if (const auto id = FdpId::parse(f.fdp)) s.insert(*id);
  }
  for (const char* id : {"3.5", "3.6", "3.1", "3.3", "9.15", "2.2", "8.3", "8.4", "7.1"})
    s.insert(*FdpId::parse(id));
  return {s.begin(), s.end()};
}

FdpPlacement place_fdps_from_shapes(const Mesh& rest, std::span<const ArkitShapeDelta> shapes) {
  const auto t0 = std::chrono::steady_clock::now();
  const std::size_t nv = rest.positions.size();
  if (nv < 100 || rest.triangles.size() < 100)
    throw Error("not a face: " + std::to_string(nv) + " vertices, " +
                std::to_string(rest.triangles.size()) + " triangles (automatic FDPs need a head)");
  Face f{rest, {}, {}, {}, 1};
  for (const ArkitShapeDelta& sd : shapes) {
    if (sd.shape < 0 || sd.shape >= kArkitShapeCount) continue;
    if (sd.delta.size() != nv)
      throw Error("ARKit shape " + std::string(arkit_shape_name(sd.shape)) + ": " +
                  std::to_string(sd.delta.size()) + " displacements for " + std::to_string(nv) +
                  " vertices");
    bool moves = false;
    for (const glm::vec3& v : sd.delta) moves = moves || glm::length(v) > 0;
    if (moves) f.d[static_cast<std::size_t>(sd.shape)] = &sd.delta;
  }
  const int kBlinkL = shape_index("EyeBlinkLeft"), kBlinkR = shape_index("EyeBlinkRight"),
            kJaw = shape_index("JawOpen");
  for (int k : {kBlinkL, kBlinkR, kJaw})
    if (!f.has(k))
      throw Error(std::string("not a face: the ARKit shape ") + std::string(arkit_shape_name(k)) +
                  " is missing or moves nothing (automatic FDPs need eyeBlinkLeft, "
                  "eyeBlinkRight and jawOpen)");

  // The skin: the sub-mesh holding the vertex the left blink moves most.
  std::uint32_t vblink = 0;
  {
    double m = -1;
    for (std::uint32_t v = 0; v < nv; ++v)
      if (f.len(kBlinkL, v) > m) {
        m = f.len(kBlinkL, v);
        vblink = v;
      }
  }
  const SubMesh* skin_sm = nullptr;
  for (const SubMesh& sm : rest.submeshes)
    if (vblink >= sm.first_vertex && vblink < sm.first_vertex + sm.vertex_count) skin_sm = &sm;
  SubMesh whole{"", 0, static_cast<std::uint32_t>(nv), 0,
                static_cast<std::uint32_t>(rest.triangles.size())};
  if (!skin_sm) skin_sm = &whole;
  // One sub-mesh may hold several parts (ICT-FaceKit is one mesh: skin, lashes, teeth, eye
  // bands, mouth socket; its left blink moves a lash most). When the blink's vertex is on a
  // part narrower than the blinks' distance (measured on the largest part), the skin is the
  // sub-mesh without such parts and the blink's vertex is chosen again on it. Otherwise the
  // whole sub-mesh is the skin (Face Cap's lashes and mouth parts are small parts of its head
  // that its frame and rules were measured with).
  const std::vector<std::uint32_t> comp = components(rest);
  {
    std::map<std::uint32_t, std::vector<std::uint32_t>> sm_parts;
    for (std::uint32_t v = skin_sm->first_vertex; v < skin_sm->first_vertex + skin_sm->vertex_count;
         ++v)
      sm_parts[comp[v]].push_back(v);
    const std::vector<std::uint32_t>* largest_part = &sm_parts.begin()->second;
    for (const auto& [cid, vs] : sm_parts)
      if (vs.size() > largest_part->size()) largest_part = &vs;
    const double blinks_apart =
        glm::length(centroid(rest, *f.d[static_cast<std::size_t>(kBlinkL)], *largest_part) -
                    centroid(rest, *f.d[static_cast<std::size_t>(kBlinkR)], *largest_part));
    auto wide = [&](const std::vector<std::uint32_t>& vs) {
      glm::vec3 a(1e30f), b(-1e30f);
      for (std::uint32_t v : vs) {
        a = glm::min(a, rest.positions[v]);
        b = glm::max(b, rest.positions[v]);
      }
      return &vs == largest_part || static_cast<double>(glm::length(b - a)) > blinks_apart;
    };
    const bool on_small_part = !wide(sm_parts[comp[vblink]]);
    for (const auto& [cid, vs] : sm_parts)
      if (!on_small_part || wide(vs)) f.skin.insert(f.skin.end(), vs.begin(), vs.end());
    std::sort(f.skin.begin(), f.skin.end());
    double m = -1;
    for (std::uint32_t v : f.skin)
      if (f.len(kBlinkL, v) > m) {
        m = f.len(kBlinkL, v);
        vblink = v;
      }
  }

  // Face frame. Eyes first, in input coordinates (distances and extents only): the eyeball of
  // each side is the small separate part (not the skin's) nearest that side's blink; its
  // sub-mesh when that sub-mesh is eyeball-sized (one node per eye), else the component alone.
  const glm::dvec3 cl = centroid(rest, *f.d[static_cast<std::size_t>(kBlinkL)], f.skin),
                   cr = centroid(rest, *f.d[static_cast<std::size_t>(kBlinkR)], f.skin);
  const double eye_dist = glm::length(cl - cr);
  if (!(eye_dist > 0))
    throw Error("not a face: eyeBlinkLeft and eyeBlinkRight move the same place");
  std::map<std::uint32_t, std::vector<std::uint32_t>> parts;
  for (std::uint32_t v = 0; v < nv; ++v)
    if (comp[v] != comp[vblink]) parts[comp[v]].push_back(v);
  auto extent = [&](const std::vector<std::uint32_t>& vs) {
    glm::vec3 a(1e30f), b(-1e30f);
    for (std::uint32_t v : vs) {
      a = glm::min(a, rest.positions[v]);
      b = glm::max(b, rest.positions[v]);
    }
    return static_cast<double>(glm::length(b - a));
  };
  auto mean_in = [&](const std::vector<std::uint32_t>& vs) {
    glm::dvec3 c(0.0);
    for (std::uint32_t v : vs) c += glm::dvec3(rest.positions[v]);
    return c / static_cast<double>(vs.size());
  };
  std::vector<std::uint32_t> eyeball[2];
  std::string eye_why[2];
  for (int side = 0; side < 2; ++side) {
    const glm::dvec3 c = side == 0 ? cl : cr;
    const std::vector<std::uint32_t>* eye = nullptr;
    double bd = 0.6 * eye_dist;
    for (const auto& [cid, vs] : parts) {
      // Eyeball-sized: a ball or a cap (Ready Player Me's eyes are front halves) no wider
      // than the distance between the eyes, and sphere-like with an eyeball's radius (ICT's
      // lashes and lid bands are separate parts near the blink too).
      if (vs.size() < 8 || extent(vs) > eye_dist) continue;
      const fdp_detail::Ball ball = fit_ball(rest, vs);
      if (ball.misfit > 0.3 || ball.radius < 0.08 * eye_dist || ball.radius > 0.4 * eye_dist)
        continue;
      const double dd = glm::length(mean_in(vs) - c);
      if (dd < bd) {
        bd = dd;
        eye = &vs;
      }
    }
    if (!eye) {
      eye_why[side] = "no eyeball: no separate part near the eye";
      continue;
    }
    eyeball[side] = *eye;
    for (const SubMesh& sm : rest.submeshes) {
      if ((*eye)[0] < sm.first_vertex || (*eye)[0] >= sm.first_vertex + sm.vertex_count) continue;
      if (&sm == skin_sm) break;
      std::vector<std::uint32_t> all_sm(sm.vertex_count);
      std::iota(all_sm.begin(), all_sm.end(), sm.first_vertex);
      if (extent(all_sm) <= eye_dist) eyeball[side] = all_sm;
    }
  }
  // x: from the right side to the left (performer's sides: ARKit's left is the face's left),
  // the mean over every left/right shape pair the head has and the eyeball centres (sphere
  // fits: a vertex mean would follow the mesh's density). One pair alone is often asymmetric
  // (Face Cap's blinks differ in height by 2 degrees); the origin is the mean midpoint.
  glm::dvec3 xsum(0.0), osum(0.0);
  int npairs = 0;
  auto add_pair = [&](glm::dvec3 l, glm::dvec3 r) {
    if (!(glm::length(l - r) > 0.05 * eye_dist)) return;
    xsum += glm::normalize(l - r);
    osum += 0.5 * (l + r);
    ++npairs;
  };
  for (const char* stem : {"EyeBlink", "EyeSquint", "EyeWide", "BrowDown", "BrowOuterUp",
                           "CheekSquint", "NoseSneer", "MouthSmile", "MouthFrown", "MouthDimple",
                           "MouthStretch", "MouthPress", "MouthUpperUp", "MouthLowerDown"}) {
    const int l = shape_index((std::string(stem) + "Left").c_str()),
              r = shape_index((std::string(stem) + "Right").c_str());
    if (f.has(l) && f.has(r))
      add_pair(centroid(rest, *f.d[static_cast<std::size_t>(l)], f.skin),
               centroid(rest, *f.d[static_cast<std::size_t>(r)], f.skin));
  }
  const bool eyeballs = !eyeball[0].empty() && !eyeball[1].empty();
  if (eyeballs) add_pair(sphere_centre(rest, eyeball[0]), sphere_centre(rest, eyeball[1]));
  const glm::dvec3 x = glm::normalize(xsum);
  const glm::dvec3 o = osum / static_cast<double>(npairs);
  // Up: from the jaw (jawOpen's centroid) to the forehead (browInnerUp's; else the blinks').
  // On the three ARKit heads measured (Face Cap, ICT, RPM) that line leans 6.5-7.7 degrees
  // forward of the artists' vertical, so it is turned back by 7 degrees about x.
  const int kBrowInner = shape_index("BrowInnerUp");
  const glm::dvec3 cj = centroid(rest, *f.d[static_cast<std::size_t>(kJaw)], f.skin);
  const glm::dvec3 top = f.has(kBrowInner)
                             ? centroid(rest, *f.d[static_cast<std::size_t>(kBrowInner)], f.skin)
                             : 0.5 * (cl + cr);
  glm::dvec3 y0 = top - cj;
  y0 -= glm::dot(y0, x) * x;
  if (glm::length(y0) < 1e-6 * eye_dist) throw Error("not a face: jawOpen moves the eyes' height");
  y0 = glm::normalize(y0);
  // The lids close downward: a head whose jaw opens above its eyes is not a face.
  glm::dvec3 down(0.0);
  for (int k : {kBlinkL, kBlinkR})
    for (std::uint32_t v : f.skin) down += glm::dvec3((*f.d[static_cast<std::size_t>(k)])[v]);
  if (glm::dot(0.5 * (cl + cr) - cj, y0) <= 0 || glm::dot(down, y0) >= 0)
    throw Error("not a face: jawOpen does not move a region below the closing eyelids");
  const double lean = 7.0 * 3.14159265358979 / 180.0;
  const glm::dvec3 z0 = glm::cross(x, y0);
  const glm::dvec3 y = std::cos(lean) * y0 - std::sin(lean) * z0;
  const glm::dvec3 z = glm::cross(x, y);
  f.q.resize(nv);
  for (std::uint32_t v = 0; v < nv; ++v) {
    const glm::dvec3 w = glm::dvec3(rest.positions[v]) - o;
    f.q[v] = glm::vec3(glm::dot(w, x), glm::dot(w, y), glm::dot(w, z));
  }
  float lo = 1e30f, hi = -1e30f;
  for (std::uint32_t v : f.skin) {
    lo = std::min(lo, f.q[v].x);
    hi = std::max(hi, f.q[v].x);
  }
  f.s = hi - lo;
  if (!(f.s > 0)) throw Error("not a face: the skin has no width");

  FdpPlacement out;
  out.axes = glm::mat3(glm::vec3(x), glm::vec3(y), glm::vec3(z));
  out.origin = glm::vec3(o);
  out.scale = f.s;
  std::map<std::string, std::uint32_t> at;
  std::map<std::string, std::string> failed;
  // Confidence of a shape rule: full when the deciding shape moves its peak vertex by at least
  // 2% of the skin width (a clear expression), proportionally less below.
  auto shape_conf = [&](int shape) { return std::min(1.0, f.peak(shape) / (0.02 * f.s)); };
  auto put = [&](const std::string& id, const char* from, double conf, const std::string& why,
                 const std::function<std::uint32_t()>& rule) {
    try {
      const std::uint32_t v = rule();
      out.points.push_back({*FdpId::parse(id), v, from, std::clamp(conf, 0.0, 1.0), why});
      out.map.set(*FdpId::parse(id), v);
      at[id] = v;
    } catch (const NotPlaced& e) {
      failed[id] = e.why;
    }
  };
  auto got = [&](const char* id) {
    const auto it = at.find(id);
    if (it == at.end()) throw NotPlaced{std::string("needs ") + id + ", which was not placed"};
    return it->second;
  };
  auto P = [&](const char* id) { return f.p(got(id)); };
  const float s = f.s;
  auto mid = [&](std::uint32_t v) { return std::abs(f.p(v).x) < 0.01f * s; };
  auto mean = [&](const std::vector<std::uint32_t>& vs) {
    glm::dvec3 c(0.0);
    for (std::uint32_t v : vs) c += glm::dvec3(f.q[v]);
    return glm::vec3(c / static_cast<double>(vs.size()));
  };
  // Pupils: the front-most vertex of each eyeball.
  for (int side = 0; side < 2; ++side)
    put(side == 0 ? "3.5" : "3.6", "geometry", 1.0,
        std::string("front-most vertex of the eyeball nearest ") +
            (side == 0 ? "eyeBlinkLeft" : "eyeBlinkRight"),
        [&, side] {
          if (eyeball[side].empty()) throw NotPlaced{eye_why[side]};
          std::uint32_t bv = eyeball[side][0];
          for (std::uint32_t v : eyeball[side])
            if (f.q[v].z > f.q[bv].z) bv = v;
          return bv;
        });
  auto to_q = [&](glm::dvec3 w) {
    w -= o;
    return glm::vec3(glm::dot(w, x), glm::dot(w, y), glm::dot(w, z));
  };
  const glm::vec3 blink_at[2] = {to_q(cl), to_q(cr)};
  float zmin = 1e30f;
  for (std::uint32_t v : f.skin) zmin = std::min(zmin, f.q[v].z);

  const int kBrowIn = shape_index("BrowInnerUp"), kBrowOutL = shape_index("BrowOuterUpLeft"),
            kBrowOutR = shape_index("BrowOuterUpRight"), kBrowDownL = shape_index("BrowDownLeft"),
            kBrowDownR = shape_index("BrowDownRight"), kSquintL = shape_index("CheekSquintLeft"),
            kSquintR = shape_index("CheekSquintRight"), kSneerL = shape_index("NoseSneerLeft"),
            kSneerR = shape_index("NoseSneerRight"), kSmileL = shape_index("MouthSmileLeft"),
            kSmileR = shape_index("MouthSmileRight"), kPuff = shape_index("CheekPuff");

  // Eyelids and eye corners from the eye openings (boundary loops of the skin nearest each
  // pupil, or each blink without eyeballs).
  // Only the skin's openings: a lash strip's rim is a boundary loop of the sub-mesh too.
  std::vector<std::vector<std::uint32_t>> loops = boundary_loops(rest, *skin_sm);
  {
    const std::set<std::uint32_t> skin_parts = [&] {
      std::set<std::uint32_t> sp;
      for (std::uint32_t v : f.skin) sp.insert(comp[v]);
      return sp;
    }();
    std::erase_if(loops, [&](const std::vector<std::uint32_t>& l) {
      return l.empty() || !skin_parts.count(comp[l[0]]);
    });
  }
  for (const auto& [pupil, up, low, outer, inner, blink, sign] :
       {std::tuple{"3.5", "3.1", "3.3", "3.7", "3.11", kBlinkL, 1.f},
        std::tuple{"3.6", "3.2", "3.4", "3.12", "3.8", kBlinkR, -1.f}}) {
    const glm::vec3 centre = at.count(pupil) ? f.p(at[pupil]) : blink_at[sign > 0 ? 0 : 1];
    const std::vector<std::uint32_t>* eye = nullptr;
    float bd = 0.3f * static_cast<float>(eye_dist);
    for (const auto& l : loops) {
      if (l.size() < 8) continue;
      const float dist = glm::length(mean(l) - centre);
      if (dist < bd) {
        bd = dist;
        eye = &l;
      }
    }
    const std::set<std::uint32_t> on_set =
        eye ? std::set<std::uint32_t>(eye->begin(), eye->end()) : std::set<std::uint32_t>{};
    auto on = [&](std::uint32_t v) { return on_set.count(v) > 0; };
    const std::string bname(arkit_shape_name(blink));
    if (eye) {
      put(up, "shapes", shape_conf(blink), "eye-opening loop vertex of largest " + bname,
          [&, blink = blink, up = up] {
            return f.best(
                on, [&](std::uint32_t v) { return f.len(blink, v); }, up);
          });
      float yc = 0;
      for (std::uint32_t v : *eye) yc += f.p(v).y / static_cast<float>(eye->size());
      put(low, "geometry", 0.8,
          "lower-lid loop vertex (below the loop's mean height) nearest the upper lid's x",
          [&, up = up, low = low] {
            const float ux = P(up).x;
            return f.best([&](std::uint32_t v) { return on(v) && f.p(v).y < yc; },
                          [&](std::uint32_t v) { return -std::abs(f.p(v).x - ux); }, low);
          });
      put(outer, "geometry", 0.9, "eye-opening loop: outermost x", [&, sign = sign, outer = outer] {
        return f.best(
            on, [&](std::uint32_t v) { return f.p(v).x * sign; }, outer);
      });
      put(inner, "geometry", 0.9, "eye-opening loop: innermost x", [&, sign = sign, inner = inner] {
        return f.best(
            on, [&](std::uint32_t v) { return -f.p(v).x * sign; }, inner);
      });
    } else {
      // No opening (closed lids modelled, or one welded surface): the upper lid is where the
      // blink moves most; the lower lid the nearly still vertex nearest the closed upper lid.
      put(up, "shapes", 0.6 * shape_conf(blink), "largest " + bname + " (no eye-opening loop)",
          [&, blink = blink, sign = sign, up = up] {
            return f.best([&](std::uint32_t v) { return f.p(v).x * sign > 0; },
                          [&](std::uint32_t v) { return f.len(blink, v); }, up);
          });
      put(low, "shapes", 0.5 * shape_conf(blink),
          "vertex nearest the closed upper lid that " + bname + " moves < 20% of its peak",
          [&, blink = blink, up = up, low = low] {
            const std::uint32_t u = got(up);
            const glm::vec3 closed = rest.positions[u] + (*f.d[static_cast<std::size_t>(blink)])[u];
            const double pk = f.len(blink, u);
            return f.best([&](std::uint32_t v) { return f.len(blink, v) < 0.2 * pk; },
                          [&](std::uint32_t v) {
                            return -static_cast<double>(glm::length(rest.positions[v] - closed));
                          },
                          low);
          });
      failed[outer] = "no eye-opening boundary loop near the eye";
      failed[inner] = "no eye-opening boundary loop near the eye";
    }
  }

  // The vertex a shape moves most on the skin (optionally one side of the midline).
  auto largest = [&](const char* id, int shape, float side = 0) {
    const std::string n(arkit_shape_name(shape));
    put(id, "shapes", f.has(shape) ? shape_conf(shape) : 0,
        "largest " + n + " displacement" +
            (side > 0   ? ", x > 0"
             : side < 0 ? ", x < 0"
                        : ""),
        [&, shape, side, id] {
          f.need(shape);
          return f.best([&](std::uint32_t v) { return side == 0 || f.p(v).x * side > 0; },
                        [&](std::uint32_t v) { return f.len(shape, v); }, id);
        });
  };
  // Brows.
  largest("4.1", kBrowIn, 1);
  largest("4.2", kBrowIn, -1);
  largest("4.5", kBrowOutL);
  largest("4.6", kBrowOutR);
  for (const auto& [id, a, b, down] :
       {std::tuple{"4.3", "4.1", "4.5", kBrowDownL}, std::tuple{"4.4", "4.2", "4.6", kBrowDownR}}) {
    put(id, "shapes", f.has(down) ? shape_conf(down) : 0,
        std::string("largest ") + std::string(arkit_shape_name(down)) +
            " displacement within 10% of the brow length of the midpoint of " + a + "-" + b,
        [&, id = id, a = a, b = b, down = down] {
          f.need(down);
          const double mx = 0.5 * (P(a).x + P(b).x), half = 0.1 * std::abs(P(b).x - P(a).x);
          return f.best([&](std::uint32_t v) { return std::abs(f.p(v).x - mx) < half; },
                        [&](std::uint32_t v) { return f.len(down, v); }, id);
        });
  }
  // Cheeks.
  largest("5.3", kSquintL);
  largest("5.4", kSquintR);
  // Nose.
  put("9.3", "geometry", 0.9, "front-most midline vertex", [&] {
    return f.best(
        mid, [&](std::uint32_t v) { return f.p(v).z; }, "9.3");
  });
  largest("9.1", kSneerL);
  largest("9.2", kSneerR);

  // Mouth: the inner lip contour is the midline boundary loop whose lower part jawOpen drags
  // while the upper part stays.
  // The loop must sit between the mouth corners (mouthSmile's centroids) and on the front half of
  // the head: ICT-FaceKit's one mesh also has a mouth socket, whose rim is a boundary far behind
  // closed lips.
  const int kSmileL0 = shape_index("MouthSmileLeft"), kSmileR0 = shape_index("MouthSmileRight");
  const bool smiles = f.has(kSmileL0) && f.has(kSmileR0);
  const glm::vec3 smile_l =
      smiles ? to_q(centroid(rest, *f.d[static_cast<std::size_t>(kSmileL0)], f.skin))
             : glm::vec3(0.f);
  const glm::vec3 smile_r =
      smiles ? to_q(centroid(rest, *f.d[static_cast<std::size_t>(kSmileR0)], f.skin))
             : glm::vec3(0.f);
  const glm::vec3 mouth_c = 0.5f * (smile_l + smile_r);
  const float mouth_w = glm::length(smile_l - smile_r);
  const std::vector<std::uint32_t>* mouth = nullptr;
  {
    double bm = -1;
    for (const auto& l : loops) {
      double lmax = 0;
      for (std::uint32_t v : l) lmax = std::max(lmax, f.len(kJaw, v));
      const glm::vec3 c = mean(l);
      std::size_t still = 0;
      for (std::uint32_t v : l) still += f.len(kJaw, v) < 0.2 * lmax;
      const double frac = static_cast<double>(still) / static_cast<double>(l.size());
      const bool placed_ok = !smiles || (glm::length(c - mouth_c) < 0.5f * mouth_w &&
                                         c.z > mouth_c.z - 0.2f * mouth_w);
      if (l.size() >= 16 && std::abs(c.x) < 0.02f * s && frac > 0.25 && frac < 0.75 && placed_ok &&
          lmax > bm) {
        bm = lmax;
        mouth = &l;
      }
    }
  }
  const std::set<std::uint32_t> mouth_set =
      mouth ? std::set<std::uint32_t>(mouth->begin(), mouth->end()) : std::set<std::uint32_t>{};
  auto in_loop = [&](std::uint32_t v) { return mouth_set.count(v) > 0; };
  double jmax = 0;
  for (std::uint32_t v : mouth_set) jmax = std::max(jmax, f.len(kJaw, v));
  auto lower = [&](std::uint32_t v) { return f.len(kJaw, v) > 0.5 * jmax; };
  const double jaw_conf = shape_conf(kJaw);
  if (mouth) {
    put("2.4", "geometry", 0.9, "inner lip contour (mouth boundary loop): max x", [&] {
      return f.best(
          in_loop, [&](std::uint32_t v) { return f.p(v).x; }, "2.4");
    });
    put("2.5", "geometry", 0.9, "inner lip contour: min x", [&] {
      return f.best(
          in_loop, [&](std::uint32_t v) { return -f.p(v).x; }, "2.5");
    });
    put("2.2", "shapes", jaw_conf, "inner contour, upper lip (jawOpen < 50%), nearest x = 0", [&] {
      return f.best([&](std::uint32_t v) { return in_loop(v) && !lower(v); },
                    [&](std::uint32_t v) { return -std::abs(f.p(v).x); }, "2.2");
    });
    put("2.3", "shapes", jaw_conf, "inner contour, lower lip (jawOpen > 50%), nearest x = 0", [&] {
      return f.best([&](std::uint32_t v) { return in_loop(v) && lower(v); },
                    [&](std::uint32_t v) { return -std::abs(f.p(v).x); }, "2.3");
    });
    for (const auto& [id, corner, upper] :
         {std::tuple{"2.6", "2.4", true}, std::tuple{"2.7", "2.5", true},
          std::tuple{"2.8", "2.4", false}, std::tuple{"2.9", "2.5", false}})
      put(id, "shapes", jaw_conf,
          std::string("inner contour, ") + (upper ? "upper" : "lower") + " lip, x halfway to " +
              corner,
          [&, id = id, corner = corner, upper = upper] {
            const double xx = 0.5 * P(corner).x;
            return f.best([&](std::uint32_t v) { return in_loop(v) && lower(v) != upper; },
                          [&](std::uint32_t v) { return -std::abs(f.p(v).x - xx); }, id);
          });
  } else if (smiles) {
    // Closed lips (no opening in the skin): the seam between the part jawOpen carries (lower
    // lip) and the part it leaves (upper lip), on the front of the face between the corners.
    for (std::uint32_t v : f.skin)
      if (std::abs(f.p(v).x - mouth_c.x) < 0.6f * mouth_w &&
          std::abs(f.p(v).y - mouth_c.y) < 0.5f * mouth_w)
        jmax = std::max(jmax, f.len(kJaw, v));
    auto front_mouth = [&](std::uint32_t v) {
      // The lips' outer surface: not deeper than a quarter mouth width behind the corners.
      return f.p(v).z > mouth_c.z - 0.25f * mouth_w &&
             std::abs(f.p(v).y - mouth_c.y) < 0.5f * mouth_w;
    };
    const char* seam = "closed lips: ";
    put("2.2", "shapes", 0.5 * jaw_conf,
        std::string(seam) + "lowest front midline vertex jawOpen moves < 50%", [&] {
          return f.best([&](std::uint32_t v) { return mid(v) && front_mouth(v) && !lower(v); },
                        [&](std::uint32_t v) { return -f.p(v).y; }, "2.2");
        });
    put("2.3", "shapes", 0.5 * jaw_conf,
        std::string(seam) +
            "highest front midline vertex below 2.2 that jawOpen moves > 50%, not deeper than "
            "a tenth of the mouth width behind 2.2",
        [&] {
          // The depth limit keeps it on the lip: ICT's mouth socket, inside the welded lips,
          // is skin the jaw drags too.
          const float y22 = P("2.2").y, z22 = P("2.2").z;
          return f.best(
              [&](std::uint32_t v) {
                return mid(v) && front_mouth(v) && lower(v) && f.p(v).y <= y22 &&
                       f.p(v).z > z22 - 0.1f * mouth_w;
              },
              [&](std::uint32_t v) { return f.p(v).y; }, "2.3");
        });
    for (const auto& [id, sign] : {std::tuple{"2.4", 1.f}, std::tuple{"2.5", -1.f}})
      put(id, "geometry", 0.4,
          std::string(seam) + "outermost front vertex at the seam's height within the corners",
          [&, id = id, sign = sign] {
            const float yseam = 0.5f * (P("2.2").y + P("2.3").y),
                        band = std::max(0.25f * std::abs(P("2.2").y - P("2.3").y), 0.01f * s);
            const float xc = (sign > 0 ? smile_l : smile_r).x;
            return f.best(
                [&](std::uint32_t v) {
                  return front_mouth(v) && std::abs(f.p(v).y - yseam) < band &&
                         f.p(v).x * sign < std::abs(xc);
                },
                [&](std::uint32_t v) { return f.p(v).x * sign; }, id);
          });
    for (const auto& [id, corner, upper] :
         {std::tuple{"2.6", "2.4", true}, std::tuple{"2.7", "2.5", true},
          std::tuple{"2.8", "2.4", false}, std::tuple{"2.9", "2.5", false}})
      put(id, "shapes", 0.4 * jaw_conf,
          std::string(seam) + (upper ? "upper" : "lower") + " lip seam vertex at x halfway to " +
              corner,
          [&, id = id, corner = corner, upper = upper] {
            const float xx = 0.5f * P(corner).x, y22 = P("2.2").y;
            return f.best(
                [&](std::uint32_t v) {
                  return front_mouth(v) && std::abs(f.p(v).x - xx) < 0.02f * s &&
                         lower(v) != upper && (upper || f.p(v).y <= y22);
                },
                [&](std::uint32_t v) { return upper ? -f.p(v).y : f.p(v).y; }, id);
          });
  } else {
    for (const char* id : {"2.2", "2.3", "2.4", "2.5", "2.6", "2.7", "2.8", "2.9"})
      failed[id] = "no mouth opening and no mouthSmile shapes to find closed lips";
  }
  // Outer lip corners: largest mouthSmile off the inner contour.
  for (const auto& [id, smile] : {std::tuple{"8.3", kSmileL}, std::tuple{"8.4", kSmileR}})
    put(id, "shapes", f.has(smile) ? shape_conf(smile) : 0,
        "largest " + std::string(arkit_shape_name(smile)) + " displacement (off the inner contour)",
        [&, id = id, smile = smile] {
          f.need(smile);
          return f.best([&](std::uint32_t v) { return !in_loop(v); },
                        [&](std::uint32_t v) { return f.len(smile, v); }, id);
        });
  put("8.1", "geometry", 0.8,
      "front-most midline vertex of the upper lip (above 2.2, below halfway to the nose tip)", [&] {
        const float y22 = P("2.2").y, y93 = P("9.3").y;
        return f.best(
            [&](std::uint32_t v) {
              return mid(v) && f.p(v).y > y22 && f.p(v).y < 0.5f * (y22 + y93);
            },
            [&](std::uint32_t v) { return f.p(v).z; }, "8.1");
      });
  put("8.2", "shapes", jaw_conf,
      "front-most midline vertex of the lower lip (below 2.3, within 3 upper-lip heights)", [&] {
        const float y23 = P("2.3").y, mouth_h = P("2.2").y - P("8.1").y;
        return f.best(
            [&](std::uint32_t v) {
              return mid(v) && f.p(v).y < y23 && f.p(v).y > y23 + 3.f * mouth_h && lower(v);
            },
            [&](std::uint32_t v) { return f.p(v).z; }, "8.2");
      });
  for (const auto& [id, a, b, inner_id, upper] :
       {std::tuple{"8.5", "8.1", "8.3", "2.6", true}, std::tuple{"8.6", "8.1", "8.4", "2.7", true},
        std::tuple{"8.7", "8.2", "8.3", "2.8", false},
        std::tuple{"8.8", "8.2", "8.4", "2.9", false}})
    put(id, "geometry", 0.7,
        std::string("outer contour: vertex at x of the midpoint of ") + a + "-" + b +
            ", nearest its height, " + (upper ? "above" : "below") + " the inner contour",
        [&, id = id, a = a, b = b, inner_id = inner_id, upper = upper] {
          const glm::vec3 m = 0.5f * (P(a) + P(b));
          const float yin = P(inner_id).y;
          return f.best(
              [&](std::uint32_t v) {
                return !in_loop(v) && (upper ? f.p(v).y > yin : f.p(v).y < yin) &&
                       std::abs(f.p(v).x - m.x) < 0.02f * s;
              },
              [&](std::uint32_t v) {
                return -std::abs(f.p(v).y - m.y) - 0.3 * std::abs(f.p(v).z - m.z);
              },
              id);
        });
  // Cheek centres: cheekPuff may peak at the lip corners, so search lateral to them.
  for (const auto& [id, corner, sign] :
       {std::tuple{"5.1", "8.3", 1.f}, std::tuple{"5.2", "8.4", -1.f}})
    put(id, "shapes", f.has(kPuff) ? shape_conf(kPuff) : 0,
        std::string("largest cheekPuff displacement lateral to ") + corner + " (|x| > 1.4 |x(" +
            corner + ")|), between 8.2 and 9.1, front half of the head",
        [&, id = id, corner = corner, sign = sign] {
          f.need(kPuff);
          const float xc = std::abs(P(corner).x), ytop = P(sign > 0 ? "9.1" : "9.2").y,
                      ybot = P("8.2").y, zfront = 0.5f * (zmin + P("9.3").z);
          return f.best(
              [&](std::uint32_t v) {
                return f.p(v).x * sign > 1.4f * xc && f.p(v).y < ytop && f.p(v).y > ybot &&
                       f.p(v).z > zfront;
              },
              [&](std::uint32_t v) { return f.len(kPuff, v); }, id);
        });
  // Nose-lip junction: the front-surface midline point deepest behind the chord 9.3 -> 8.1.
  put("9.15", "geometry", 0.8, "midline vertex deepest behind the chord 9.3 -> 8.1 (subnasale)",
      [&] {
        const glm::vec3 a = P("9.3"), b = P("8.1");
        const glm::vec3 dir = glm::normalize(b - a);
        // On the outer surface: no midline vertex at about the same height lies further
        // forward (the mouth's inside is on the midline too).
        std::vector<std::uint32_t> midv;
        for (std::uint32_t w : f.skin)
          if (mid(w)) midv.push_back(w);
        auto front = [&](std::uint32_t v) {
          for (std::uint32_t w : midv)
            if (std::abs(f.p(w).y - f.p(v).y) < 0.01f * s && f.p(w).z > f.p(v).z + 0.01f * s)
              return false;
          return true;
        };
        return f.best(
            [&](std::uint32_t v) {
              return mid(v) && f.p(v).y < a.y && f.p(v).y > b.y && f.p(v).z > 0.5f * (zmin + a.z) &&
                     front(v);
            },
            [&](std::uint32_t v) {
              const glm::vec3 qq = f.p(v) - a;
              return glm::length(qq - glm::dot(qq, dir) * dir) *
                     (f.p(v).z < a.z + glm::dot(qq, dir) * dir.z ? 1.0 : -1.0);
            },
            "9.15");
      });
  // Chin: 2.1 = the bottom of the chin (below); 2.10 = the front-most midline vertex between
  // 8.2 and 2.1.
  // "Lowest" alone lands on the neck where jawOpen drags the throat as far as the chin (ICT,
  // RPM): when the lowest point lies further behind the lower lip 8.2 than half its drop below
  // it, the bottom of the chin is the midline vertex below 8.2 furthest down and forward (along
  // -y + z, the chin's profile turning from front to under). Face Cap's lowest point (both
  // paths) is on its chin, and its motion path measured best with it.
  put("2.1", "shapes", jaw_conf,
      "lowest midline vertex moved >= 80% of the largest jawOpen; if that is further behind 8.2 "
      "than half its drop (the neck), the one below 8.2 furthest along down + forward",
      [&] {
        const double jm = f.peak(kJaw);
        auto moved = [&](std::uint32_t v) { return mid(v) && f.len(kJaw, v) > 0.8 * jm; };
        const std::uint32_t lowest = f.best(
            moved, [&](std::uint32_t v) { return -f.p(v).y; }, "2.1");
        // Without a lower lip (VRoid's mouth rules place none) the lowest point stays.
        if (!at.count("8.2")) return lowest;
        const glm::vec3 l = P("8.2"), c = f.p(lowest);
        if (l.z - c.z <= 0.5f * (l.y - c.y)) return lowest;
        return f.best([&](std::uint32_t v) { return moved(v) && f.p(v).y < l.y; },
                      [&](std::uint32_t v) { return -f.p(v).y + f.p(v).z; }, "2.1");
      });
  put("2.10", "geometry", 0.8, "front-most midline vertex between 8.2 and 2.1 (chin boss)", [&] {
    const float y82 = P("8.2").y, y21 = P("2.1").y;
    return f.best(
        [&](std::uint32_t v) { return mid(v) && f.p(v).y < y82 && f.p(v).y > y21; },
        [&](std::uint32_t v) { return f.p(v).z - 0.3 * std::abs(f.p(v).y - 0.5 * (y82 + y21)); },
        "2.10");
  });
  // Skull: 11.4 = highest vertex near the midline; 7.1 = back-most midline vertex at the height
  // of the nose-lip junction (the skull base is inside the head; a pivot that moves rigidly with
  // the skull is all the head motion needs).
  put("11.4", "geometry", 0.7, "highest vertex within 5% of the skin width of x = 0", [&] {
    return f.best([&](std::uint32_t v) { return std::abs(f.p(v).x) < 0.05f * s; },
                  [&](std::uint32_t v) { return f.p(v).y; }, "11.4");
  });
  put("7.1", "geometry", 0.6,
      "back-most vertex within 5% of x = 0 and 10% of the skin width of the height of 9.15", [&] {
        const float yy = P("9.15").y;
        return f.best(
            [&](std::uint32_t v) {
              return std::abs(f.p(v).x) < 0.05f * s && std::abs(f.p(v).y - yy) < 0.1f * s;
            },
            [&](std::uint32_t v) { return -f.p(v).z; }, "7.1");
      });

  // What the FAT and the FAPUs need but no rule placed.
  for (const FdpId id : fdps_needed()) {
    if (out.map.vertex(id)) continue;
    const auto it = failed.find(id.str());
    out.missing.push_back(
        {id, it != failed.end()
                 ? it->second
                 : "no rule: no ARKit shape moves it and the surface does not show it"});
  }
  out.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return out;
}

}  // namespace fapstream
