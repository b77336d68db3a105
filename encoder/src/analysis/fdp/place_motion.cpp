// The motion path of automatic FDP placement (fdp_auto.hpp): a head that comes with an animation
// but no blendshape names. The animation is turned into pseudo-shapes (for each ARKit shape the
// rules of place_shapes.cpp read, the frame of the clip where that region moves most in that
// shape's direction, masked to the region) and the named-shape rules run on them unchanged, so
// there is one copy of the rules. The regions come from a coarse face frame found from geometry
// and motion alone: the eyeballs (the pair of small, alike, sphere-like parts), the lids' closing
// motion (down) and the lids lying in front of the eyeballs (forward). Every length is a fraction
// of the distance between the eyeball centres, so no rule depends on the file's axes, units or
// vertex order.
#include <algorithm>
#include <cctype>
#include <chrono>
#include <cmath>
#include <functional>
#include <map>
#include <string>
#include <vector>

#include <glm/geometric.hpp>
#include <glm/matrix.hpp>

#include "fapstream/common/error.hpp"
#include "fapstream/encoder/analysis.hpp"
#include "fapstream/encoder/arkit.hpp"
#include "fapstream/encoder/fdp_auto.hpp"

#include "fdp_geometry.hpp"

namespace fapstream {

using fdp_detail::Ball;
using fdp_detail::fit_ball;

FdpPlacement place_fdps_from_motion(const AnimatedMesh& anim) {
  const auto t0 = std::chrono::steady_clock::now();
  const Mesh& mesh = anim.mesh;
  const std::size_t nv = mesh.positions.size();
  if (nv < 100 || mesh.triangles.size() < 100)
    throw Error("not a face: " + std::to_string(nv) + " vertices, " +
                std::to_string(mesh.triangles.size()) + " triangles (automatic FDPs need a head)");
  const std::size_t nf_in = anim.frame_count();
  if (nf_in < 2)
    throw Error("not a face that moves: " + std::to_string(nf_in) +
                " frame (automatic FDPs without blendshape names read the animation: give "
                "--fdp MAP)");
  glm::dvec3 lo(1e300), hi(-1e300);
  for (const glm::vec3& p : mesh.positions) {
    lo = glm::min(lo, glm::dvec3(p));
    hi = glm::max(hi, glm::dvec3(p));
  }
  const double diag = glm::length(hi - lo);

  // Eyeballs: the pair of small sphere-like parts (rms misfit under 30% of the radius: Ready
  // Player Me's eyes are caps) of radius 2-15% of the bounding-box diagonal (single teeth are
  // smaller), alike in radius and vertex count, two to eight radii apart, with the most
  // vertices. A part is a connected component; its sub-mesh when that is no wider than 0.9 eye
  // distances (one node per eye, made of several shells).
  const std::vector<std::uint32_t> comp = fdp_detail::components(mesh);
  std::map<std::uint32_t, std::vector<std::uint32_t>> parts;
  for (std::uint32_t v = 0; v < nv; ++v) parts[comp[v]].push_back(v);
  std::vector<Ball> balls;
  for (auto& [cid, vs] : parts) {
    if (vs.size() < 8 || vs.size() > nv / 3) continue;
    Ball b = fit_ball(mesh, vs);
    if (b.misfit < 0.3 && b.radius > 0.02 * diag && b.radius < 0.15 * diag)
      balls.push_back(std::move(b));
  }
  int ea = -1, eb = -1;
  double best = 1e300;
  for (std::size_t i = 0; i < balls.size(); ++i)
    for (std::size_t j = i + 1; j < balls.size(); ++j) {
      const Ball &a = balls[i], &b = balls[j];
      const double r = 0.5 * (a.radius + b.radius);
      const double d = glm::length(a.centre - b.centre);
      const double dr = std::abs(a.radius - b.radius) / r;
      const double dn =
          std::abs(static_cast<double>(a.verts.size()) - static_cast<double>(b.verts.size())) /
          static_cast<double>(std::max(a.verts.size(), b.verts.size()));
      if (d < 2 * r || d > 8 * r || dr > 0.2 || dn > 0.3) continue;
      // Among alike pairs the one with the most vertices: eyelash or cornea pieces are alike
      // too, but smaller than the eyeballs.
      const double score = -static_cast<double>(a.verts.size() + b.verts.size()) + dr + dn;
      if (score < best) {
        best = score;
        ea = static_cast<int>(i);
        eb = static_cast<int>(j);
      }
    }
  if (ea < 0)
    throw Error(
        "not a face: no pair of eyeballs (two alike, separate, sphere-like parts); automatic "
        "FDPs from an animation need them: give --fdp MAP");
  Ball eye[2] = {balls[static_cast<std::size_t>(ea)], balls[static_cast<std::size_t>(eb)]};
  const double E = glm::length(eye[0].centre - eye[1].centre);
  std::vector<char> is_eye(nv, 0);
  std::vector<int> eye_submeshes;
  for (Ball& b : eye) {
    for (std::size_t s = 0; s < mesh.submeshes.size(); ++s) {
      const SubMesh& sm = mesh.submeshes[s];
      if (b.verts[0] < sm.first_vertex || b.verts[0] >= sm.first_vertex + sm.vertex_count) continue;
      glm::dvec3 a(1e300), c(-1e300);
      for (std::uint32_t v = sm.first_vertex; v < sm.first_vertex + sm.vertex_count; ++v) {
        a = glm::min(a, glm::dvec3(mesh.positions[v]));
        c = glm::max(c, glm::dvec3(mesh.positions[v]));
      }
      if (glm::length(c - a) > 0.9 * E) break;
      std::vector<std::uint32_t> all(sm.vertex_count);
      for (std::uint32_t k = 0; k < sm.vertex_count; ++k) all[k] = sm.first_vertex + k;
      const double r = b.radius;
      b = fit_ball(mesh, all);
      b.radius = std::max(b.radius, r);
      eye_submeshes.push_back(static_cast<int>(s));
    }
    for (std::uint32_t v : b.verts) is_eye[v] = 1;
  }

  // The expression alone: each frame brought back onto the rest pose by the robust head-motion
  // fit of the analysis (eyeballs excluded), minus the rest.
  // At most kFrames evenly spaced frames (time and memory bounded for long captures: a blink
  // of 150 ms still has a frame near its peak at 60 fps and a 34 s clip).
  constexpr std::size_t kFrames = 400;
  const std::size_t stride = (nf_in + kFrames - 1) / kFrames;
  AnimatedMesh sampled;
  if (stride > 1) {
    sampled.mesh = mesh;
    sampled.fps = anim.fps / static_cast<double>(stride);
    for (std::size_t t = 0; t < nf_in; t += stride)
      sampled.frames.insert(sampled.frames.end(), anim.frame(t).begin(), anim.frame(t).end());
  }
  const AnimatedMesh& clip = stride > 1 ? sampled : anim;
  const std::size_t nf = clip.frame_count();
  const std::vector<RigidMotion> head = estimate_head_motion(
      clip, mesh.positions, FdpMap{}, HeadMotionMethod::kLeastSquares, eye_submeshes, 2);
  std::vector<glm::vec3> disp(nf * nv);
  for (std::size_t t = 0; t < nf; ++t) {
    const glm::mat3 rt = glm::transpose(head[t].rotation);
    const auto p = clip.frame(t);
    for (std::size_t v = 0; v < nv; ++v)
      disp[t * nv + v] = rt * (p[v] - head[t].translation) - mesh.positions[v];
  }
  auto D = [&](std::size_t t, std::uint32_t v) { return disp[t * nv + v]; };
  // The skin: the sub-mesh of the vertex that moves most (not an eyeball).
  std::uint32_t vmax = 0;
  double emax = -1;
  std::vector<double> env(nv, 0.0);  // each vertex's largest displacement over the clip
  for (std::uint32_t v = 0; v < nv; ++v) {
    if (is_eye[v]) continue;
    for (std::size_t t = 0; t < nf; ++t) env[v] = std::max(env[v], double(glm::length(D(t, v))));
    if (env[v] > emax) {
      emax = env[v];
      vmax = v;
    }
  }
  if (!(emax > 1e-3 * E))
    throw Error("not a face that moves: the animation moves the surface by at most " +
                std::to_string(emax / E) +
                " eye distances beyond a rigid motion (automatic FDPs without blendshape names "
                "read the expression's motion: give --fdp MAP)");
  std::vector<char> skin(nv, 0);
  bool in_sm = false;
  for (const SubMesh& sm : mesh.submeshes)
    if (vmax >= sm.first_vertex && vmax < sm.first_vertex + sm.vertex_count) {
      for (std::uint32_t v = sm.first_vertex; v < sm.first_vertex + sm.vertex_count; ++v)
        skin[v] = !is_eye[v];
      in_sm = true;
    }
  if (!in_sm)
    for (std::uint32_t v = 0; v < nv; ++v) skin[v] = !is_eye[v];

  // Coarse face frame. The lids: skin within 1.7 eyeball radii of an eyeball's centre; the
  // eye whose lids move most shows the closing direction (down) in its strongest frame.
  auto near_eye = [&](int e, std::uint32_t v, double radii) {
    return glm::length(glm::dvec3(mesh.positions[v]) - eye[e].centre) < radii * eye[e].radius;
  };
  std::vector<std::uint32_t> lids[2];
  for (int e = 0; e < 2; ++e)
    for (std::uint32_t v = 0; v < nv; ++v)
      if (skin[v] && near_eye(e, v, 1.7)) lids[e].push_back(v);
  if (lids[0].empty() || lids[1].empty())
    throw Error("not a face: no skin around the eyeballs (no eyelids)");
  auto lid_frame = [&](int e, const std::function<double(glm::vec3)>& score) {
    std::size_t bt = 0;
    double bs = -1e300;
    for (std::size_t t = 0; t < nf; ++t) {
      double s = 0;
      for (std::uint32_t v : lids[e]) s += score(D(t, v));
      if (s > bs) {
        bs = s;
        bt = t;
      }
    }
    return std::pair{bt, bs / static_cast<double>(lids[e].size())};
  };
  const auto mag = [](glm::vec3 d) { return static_cast<double>(glm::length(d)); };
  const auto [ta, sa] = lid_frame(0, mag);
  const auto [tb, sb] = lid_frame(1, mag);
  const int strong = sa >= sb ? 0 : 1;
  const std::size_t ts = strong == 0 ? ta : tb;
  glm::dvec3 ex = glm::normalize(eye[1].centre - eye[0].centre);
  glm::dvec3 down(0.0), lidc(0.0);
  double lw = 0;
  for (std::uint32_t v : lids[strong]) {
    down += glm::dvec3(D(ts, v));
    lidc += glm::length(glm::dvec3(D(ts, v))) * glm::dvec3(mesh.positions[v]);
    lw += glm::length(glm::dvec3(D(ts, v)));
  }
  // The strongest lid motion may be a widening, not a closing: down is the side of the eyes
  // most of the motion (the jaw and lips) is on.
  glm::dvec3 moving(0.0);  // the centroid of the motion off the lids, weighted by how far
  double msum = 0;
  for (std::uint32_t v = 0; v < nv; ++v)
    if (skin[v] && !near_eye(0, v, 1.7) && !near_eye(1, v, 1.7)) {
      moving += env[v] * glm::dvec3(mesh.positions[v]);
      msum += env[v];
    }
  if (msum > 0 && glm::dot(down, moving / msum - 0.5 * (eye[0].centre + eye[1].centre)) < 0)
    down = -down;
  glm::dvec3 up = -(down - glm::dot(down, ex) * ex);
  if (!(glm::length(up) > 0) || !(lw > 0))
    throw Error("not a face: the lids around the eyeballs do not move");
  up = glm::normalize(up);
  lidc /= lw;
  // The lids lie in front of the eyeball.
  glm::dvec3 fwd = glm::cross(ex, up);
  if (glm::dot(lidc - eye[strong].centre, fwd) < 0) fwd = -fwd;
  glm::dvec3 x = glm::cross(up, fwd);  // the face's left
  if (glm::dot(eye[0].centre - eye[1].centre, x) < 0) {
    std::swap(eye[0], eye[1]);
    std::swap(lids[0], lids[1]);
  }
  const glm::dvec3 mid = 0.5 * (eye[0].centre + eye[1].centre);
  std::vector<glm::dvec3> h(nv);  // head coordinates in eye distances, origin between the eyes
  auto to_head = [&] {
    for (std::uint32_t v = 0; v < nv; ++v) {
      const glm::dvec3 w = glm::dvec3(mesh.positions[v]) - mid;
      h[v] = glm::dvec3(glm::dot(w, x), glm::dot(w, up), glm::dot(w, fwd)) / E;
    }
  };
  to_head();
  auto not_lid = [&](std::uint32_t v) { return !near_eye(0, v, 1.7) && !near_eye(1, v, 1.7); };

  // Two passes: the regions in the coarse frame (the lids' closing motion is 11-18 degrees off
  // the face's vertical), then again in the face frame the rules measured from the first
  // pass's pseudo-shapes.
  FdpPlacement pl;
  std::vector<std::string> notes;
  for (int pass = 0; pass < 2; ++pass) {
    if (pass == 1) {
      x = glm::dvec3(pl.axes[0]);
      up = glm::dvec3(pl.axes[1]);
      fwd = glm::dvec3(pl.axes[2]);
      to_head();
    }
    std::vector<ArkitShapeDelta> shapes;
    notes.clear();
    // A pseudo-shape: the frame where a region vertex moves furthest along `dir`, that frame's
    // displacements on the mask (0 elsewhere).
    // `spread` > 0 (eye distances) fades the frame's displacements with the distance from the
    // winning vertex (and its mirror image), so that what else moves in that frame does not win
    // the rules' "largest displacement": a clip mixes expressions, a blendshape does not.
    auto pseudo = [&](const char* name, const std::function<bool(std::uint32_t)>& region,
                      const std::function<glm::dvec3(std::uint32_t)>& dir,
                      const std::function<bool(std::uint32_t)>& mask, const char* what,
                      double spread = 0.15, double blend = 0) {
      double bs = 0;
      std::size_t bt = 0;
      std::uint32_t bv = 0;
      std::string what_frames;
      for (std::uint32_t v = 0; v < nv; ++v) {
        if (!skin[v] || !region(v)) continue;
        const glm::dvec3 d = dir(v);
        for (std::size_t t = 0; t < nf; ++t) {
          const double s = glm::dot(glm::dvec3(D(t, v)), d);
          if (s > bs) {
            bs = s;
            bt = t;
            bv = v;
          }
        }
      }
      if (!(bs > 1e-3 * E)) return;
      ArkitShapeDelta sd{match_arkit_name(name).shape, std::vector<glm::vec3>(nv, glm::vec3(0.f))};
      const glm::dvec3 c = h[bv], cm(-c.x, c.y, c.z);
      for (std::uint32_t v = 0; v < nv; ++v) {
        if (!skin[v] || !mask(v)) continue;
        double w = 1;
        if (spread > 0) {
          const double r = std::min(glm::length(h[v] - c), glm::length(h[v] - cm)) / spread;
          w = std::exp(-0.5 * r * r);
        }
        sd.delta[v] = static_cast<float>(w) * D(bt, v);
      }
      if (blend > 0) {
        // The mean of every frame where the winner moves at least (1 - blend) of its peak,
        // weighted by how far: what the other expressions add at the peak frame averages out.
        const glm::dvec3 d = dir(bv);
        std::vector<glm::dvec3> acc(nv, glm::dvec3(0.0));
        double wsum = 0;
        std::size_t used = 0;
        for (std::size_t t = 0; t < nf; ++t) {
          const double a = glm::dot(glm::dvec3(D(t, bv)), d);
          if (a < (1 - blend) * bs) continue;
          ++used;
          wsum += a;
          for (std::uint32_t v = 0; v < nv; ++v)
            if (sd.delta[v] != glm::vec3(0.f)) acc[v] += a * glm::dvec3(D(t, v));
        }
        // Scaled back so that the winner moves as far as at its peak.
        const double at_winner = glm::dot(acc[bv], d) / wsum;
        const double k = at_winner > 0 ? bs / (at_winner * wsum) : 0.0;
        for (std::uint32_t v = 0; v < nv; ++v)
          if (sd.delta[v] != glm::vec3(0.f)) sd.delta[v] = glm::vec3(k * acc[v]);
        what_frames = std::to_string(used) + " frames around ";
      }
      shapes.push_back(std::move(sd));
      notes.push_back(std::string(name) + " <- " + what_frames + "frame " +
                      std::to_string(bt * stride) + " of the animation (" + what + ")");
    };
    auto along = [](glm::dvec3 d) { return [d](std::uint32_t) { return d; }; };
    const glm::dvec3 dn = -up;
    for (int e = 0; e < 2; ++e) {
      const std::vector<std::uint32_t>& l = lids[e];
      std::vector<char> on(nv, 0);
      for (std::uint32_t v : l) on[v] = 1;
      pseudo(
          e == 0 ? "EyeBlinkLeft" : "EyeBlinkRight", [&](std::uint32_t v) { return on[v] != 0; },
          along(dn), [&, e](std::uint32_t v) { return near_eye(e, v, 2.2); },
          "largest downward motion of the lids", 0);
    }
    pseudo(
        "JawOpen", [&](std::uint32_t v) { return h[v].y < -1.3 && std::abs(h[v].x) < 0.3; },
        along(dn), [&](std::uint32_t v) { return h[v].y < -0.35; },
        "largest downward motion of the lower face", 0, 0.3);
    pseudo(
        "BrowInnerUp",
        [&](std::uint32_t v) {
          return h[v].y > 0.1 && h[v].y < 0.45 && std::abs(h[v].x) < 0.45 && not_lid(v);
        },
        along(up),
        [&](std::uint32_t v) { return h[v].y > 0.15 && std::abs(h[v].x) < 0.6 && not_lid(v); },
        "largest upward motion above the eyes, between them");
    // Sided shapes: region (x to the side, y) in eye distances; the mask is the region with a
    // margin of 0.1, so the rules' "largest displacement" stays where the shape acts.
    for (const auto& [l, r, dir, ylo, yhi, xlo, xhi, what] :
         {std::tuple{"BrowOuterUpLeft", "BrowOuterUpRight", 1.0, 0.1, 0.55, 0.65, 1.1,
                     "largest upward motion above the outer eye"},
          std::tuple{"BrowDownLeft", "BrowDownRight", -1.0, 0.1, 0.5, 0.15, 0.8,
                     "largest downward motion of the brow"},
          std::tuple{"CheekSquintLeft", "CheekSquintRight", 1.0, -0.5, -0.15, 0.7, 1.1,
                     "largest upward motion of the cheek below the eye"},
          std::tuple{"NoseSneerLeft", "NoseSneerRight", 1.0, -0.75, -0.4, 0.1, 0.4,
                     "largest upward motion beside the nose"}}) {
      for (int side : {1, -1}) {
        const double ylo_ = ylo, yhi_ = yhi, xlo_ = xlo, xhi_ = xhi;
        auto in = [&, side](std::uint32_t v, double m) {
          const double sx = side * h[v].x;
          return h[v].y > ylo_ - m && h[v].y < yhi_ + m && sx > xlo_ - m && sx < xhi_ + m &&
                 not_lid(v);
        };
        pseudo(
            side > 0 ? l : r, [&](std::uint32_t v) { return in(v, 0); }, along(dir * up),
            [&](std::uint32_t v) { return in(v, 0.1); }, what);
      }
    }
    for (int side : {1, -1})
      pseudo(
          side > 0 ? "MouthSmileLeft" : "MouthSmileRight",
          [&, side](std::uint32_t v) {
            return h[v].y > -1.4 && h[v].y < -0.8 && side * h[v].x > 0.2 && side * h[v].x < 0.8;
          },
          along(glm::normalize(static_cast<double>(side) * x + up)),
          [&, side](std::uint32_t v) { return h[v].y < -0.5 && side * h[v].x > 0.05; },
          "largest outward and upward motion of the mouth's side");
    pseudo(
        "CheekPuff",
        [&](std::uint32_t v) {
          return h[v].y > -1.4 && h[v].y < -0.9 && std::abs(h[v].x) > 0.45 &&
                 std::abs(h[v].x) < 1.0;
        },
        [&](std::uint32_t v) { return h[v].x > 0 ? x : -x; },
        [&](std::uint32_t v) { return h[v].y < -0.4 && h[v].y > -2.0 && std::abs(h[v].x) > 0.3; },
        "largest outward motion of the cheeks beside the mouth");

    try {
      pl = place_fdps_from_shapes(mesh, shapes);
    } catch (const Error& e) {
      throw Error(std::string("not a face: the motion around the eyeballs does not make one (") +
                  e.what() + ")");
    }
  }
  // A point a pseudo-shape decided came from the motion; the rules' texts name the ARKit shape
  // whose stand-in it was.
  auto lower = [](std::string t) {
    for (char& c : t) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
    return t;
  };
  for (PlacedFdp& p : pl.points) {
    if (p.from != "shapes") continue;
    p.from = "motion";
    // The pseudo-shape the rule read, and its frame (face.fdp carries the rules, not notes).
    std::string which = "a pseudo-shape from the animation";
    for (const std::string& n : notes)
      if (lower(p.why).find(lower(n.substr(0, n.find(' ')))) != std::string::npos) which = n;
    p.why += " [" + which + "]";
  }
  for (MissingFdp& m : pl.missing)
    if (m.why.find("is missing or moves nothing") != std::string::npos)
      m.why += " (no such motion in the animation)";
  pl.notes = std::move(notes);
  pl.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return pl;
}

}  // namespace fapstream
