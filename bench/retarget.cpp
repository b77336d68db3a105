// bench_retarget: FAPs made on one head, played on another (MPEG-4's model independence).
// For the ARKit heads in data/ (Face Cap, ICT-FaceKit, Ready Player Me; credits in each
// folder's SOURCE.md) and one Live Link Face capture (Alexandre Donciu-Julin, MIT): every head
// is extracted with the capture (`extract()`, --fdp auto, default FAT source), then for every
// ordered pair (A, B) A's FAP stream is played on B's model and compared with B driven directly
// by the same capture, head motion removed:
//   R = RMS(played - direct) / RMS(neutral - direct), over all vertices and frames of B.
// The diagonal (A = B) is each head's own reconstruction. Also per pair: the FAPs whose values
// on A and on B differ by a systematic gain (least-squares g = sum a b / sum a^2, FAP present
// on both and moving), which FAPU scaling alone should make 1.
//
//   bench_retarget [--json] [--data DIR] [--capture NAME] [--heads a,b,c]
//                  [--picture OUT.png] [--gains] [--diag] [--fat-source S] [--frames] [--clamp]
//                  [--fat-ridge R] [--eye-faps auto|mesh|capture] [--eye-axes fitted|head]
//                  [--map-eyes 0|1] [--fat-ridge-foreign X|head=X,...]
//                  [--foreign-below T|head=T,...]
// heads: facecap ict rpm (default all); capture: a CSV in DATA/livelinkface-csv (default
// S07-001); --picture: one frame (the capture's most expressive on Face Cap) on every head,
// top row driven directly, bottom row played from Face Cap's FAPs (through the range map with
// --clamp), each column labelled with that pair's R; --gains prints every FAP's
// gain per pair; --diag the error and motion per sub-mesh of B and the FAPs that hurt most
// (stderr); --fat-source the heads' FAT source (default: the encoder's, auto); --frames only
// places each head's FDPs and prints its head frame against the file's axes (no extraction);
// --clamp also prints R with A's values clamped to B's fitted FAT ranges and scaled from A's
// range to B's; --fat-ridge the heads' shapes/both FAT ridge (encoder --fat-ridge); --eye-faps
// where the heads' eyeball FAPs come from (encoder --eye-faps; default auto); --eye-axes the
// heads' eyeball rotation frames (encoder --eye-axes; default fitted); --map-eyes 0 keeps A's
// eyeball angles 23-26 out of the --clamp range map (they are angles, the same on every head);
// --fat-ridge-foreign the heads' foreign-direction ridge (encoder --fat-ridge-foreign) and
// --foreign-below its eigenvalue threshold (AnalysisOptions::fat_foreign_below), one value for
// every head or per head (e.g. "ict=1e-1,facecap=1e-2"; heads not named keep the default).
// --frames also prints the FAPUs in ES0 and the brow FAPs each brow shape gives at weight 1;
// --shape-faps 22,37 (with --frames) the values of those FAPs per ARKit shape at weight 1.
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <functional>
#include <map>
#include <sstream>
#include <string>
#include <vector>

#include <glm/geometric.hpp>
#include <glm/vec3.hpp>

#include "fapstream/common/builtin_face.hpp"
#include "fapstream/common/error.hpp"
#include "fapstream/common/fapu.hpp"
#include "fapstream/common/files.hpp"
#include "fapstream/decoder/deform.hpp"
#include "fapstream/encoder/analysis.hpp"
#include "fapstream/encoder/arkit.hpp"
#include "fapstream/encoder/extract.hpp"
#include "fapstream/encoder/fdp_auto.hpp"
#include "fapstream/encoder/picture.hpp"

#include "bench_source.hpp"

using namespace fapstream;

namespace {

struct Head {
  std::string name, path;
  EncoderOptions opt;
  AnalysisResult r;
  AnimatedMesh direct;    // driven by the capture, head motion removed (head frame)
  double motion_rms = 0;  // RMS(neutral - direct), model units
  double seconds = 0;
};

struct Cell {
  double r = 0, pct = 0;  // R, RMS error % of B's ES0
};

struct Gain {
  int fap = 0;
  double g = 0;
};

// Least-squares gain of B's FAP values on A's, per FAP that both streams carry and that moves on
// A by at least one unit on average.
std::vector<Gain> fap_gains(const FapSequence& a, const FapSequence& b) {
  std::vector<Gain> out;
  const std::size_t n = std::min(a.frames.size(), b.frames.size());
  for (int fap = 3; fap <= 68; ++fap) {
    if (fap >= 48 && fap <= 50) continue;  // head rotation: removed on both
    double ab = 0, aa = 0;
    std::size_t used = 0;
    for (std::size_t f = 0; f < n; ++f) {
      if (!a.frames[f].has(fap) || !b.frames[f].has(fap)) continue;
      const double x = a.frames[f].get(fap), y = b.frames[f].get(fap);
      ab += x * y;
      aa += x * x;
      ++used;
    }
    if (used == 0 || aa < static_cast<double>(used)) continue;
    out.push_back({fap, ab / aa});
  }
  return out;
}

// "X" (every head) or "head=X,head=Y" (those heads; the others `fallback`): the value for `head`.
double per_head(const std::string& spec, const std::string& head, double fallback) {
  if (spec.empty()) return fallback;
  if (spec.find('=') == std::string::npos) return std::stod(spec);
  std::stringstream ss(spec);
  for (std::string item; std::getline(ss, item, ',');) {
    const auto eq = item.find('=');
    if (eq == std::string::npos) throw Error("'" + item + "' is not head=value");
    if (item.substr(0, eq) == head) return std::stod(item.substr(eq + 1));
  }
  return fallback;
}

// B's model deformed by one FAP frame (head FAPs cleared).
std::vector<glm::vec3> deform_frame(const FaceModel& model, const FapFrame& fr) {
  const DeformPlan plan(model);
  DeformContext ctx(plan);
  std::vector<glm::vec3> pos(plan.vertex_count());
  bench::deform_without_head(plan, ctx, fr, pos);
  return pos;
}

}  // namespace

int main(int argc, char** argv) {
  bool json = false, gains = false, diag = false, frames = false, clamp = false;
  std::string data = FAPSTREAM_DATA_DIR, capture = "S07-001", which = "facecap,ict,rpm", picture;
  std::string fat_source = "auto";  // the encoder's default
  double fat_ridge = 0;             // the encoder's default
  std::string eye_faps = "auto";    // the encoder's default
  std::string eye_axes = "fitted";  // the encoder's default
  bool map_eyes = true;             // --map-eyes 0: the range map leaves FAPs 23-26
  std::string ridge_foreign;        // --fat-ridge-foreign (encoder's): X or head=X,...
  std::string foreign_below;        // --foreign-below: T or head=T,...
  std::vector<int> shape_faps;      // --shape-faps: with --frames, FAP values per shape
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    auto next = [&]() -> std::string {
      if (i + 1 >= argc) {
        std::fprintf(stderr, "bench_retarget: %s needs a value\n", a.c_str());
        std::exit(2);
      }
      return argv[++i];
    };
    if (a == "--json")
      json = true;
    else if (a == "--gains")
      gains = true;
    else if (a == "--diag")
      diag = true;
    else if (a == "--frames")
      frames = true;
    else if (a == "--clamp")
      clamp = true;
    else if (a == "--fat-ridge")
      fat_ridge = std::stod(next());
    else if (a == "--fat-ridge-foreign")
      ridge_foreign = next();
    else if (a == "--foreign-below")
      foreign_below = next();
    else if (a == "--shape-faps") {
      std::stringstream ss(next());
      for (std::string x; std::getline(ss, x, ',');) shape_faps.push_back(std::stoi(x));
    } else if (a == "--map-eyes")
      map_eyes = next() != "0";
    else if (a == "--eye-axes")
      eye_axes = next();
    else if (a == "--eye-faps")
      eye_faps = next();
    else if (a == "--fat-source")
      fat_source = next();
    else if (a == "--data")
      data = next();
    else if (a == "--capture")
      capture = next();
    else if (a == "--heads")
      which = next();
    else if (a == "--picture")
      picture = next();
    else {
      std::fprintf(
          stderr,
          "usage: bench_retarget [--json] [--data DIR] [--capture NAME] "
          "[--heads facecap,ict,rpm] [--picture OUT.png] [--gains] [--diag] [--fat-source S] "
          "[--frames] [--clamp] [--fat-ridge R] [--eye-faps auto|mesh|capture] [--eye-axes "
          "fitted|head] [--map-eyes 0|1] [--fat-ridge-foreign X|head=X,...] [--foreign-below "
          "T|head=T,...] [--shape-faps N,...]\n");
      return 2;
    }
  }
  const std::map<std::string, std::string> known{{"facecap", "threejs-facecap/facecap_decoded.glb"},
                                                 {"ict", "heads/ict-facekit/ict_facekit_53.glb"},
                                                 {"rpm", "heads/rpm-visage-male/male.glb"}};
  std::vector<Head> heads;
  try {
    const std::string csv = data + "/livelinkface-csv/" + capture + ".csv";
    std::stringstream ws(which);
    for (std::string n; std::getline(ws, n, ',');) {
      const auto it = known.find(n);
      if (it == known.end()) throw Error("unknown head '" + n + "' (facecap, ict, rpm)");
      Head h;
      h.name = n;
      h.path = data + "/" + it->second;
      h.opt.input = h.path;
      h.opt.weights = csv;
      h.opt.fdp = "auto";
      h.opt.fat_source = fat_source;
      h.opt.fat_ridge = fat_ridge;
      h.opt.eye_faps = eye_faps;
      h.opt.eye_axes = eye_axes;
      h.opt.fat_ridge_foreign = per_head(ridge_foreign, n, 0.0);
      h.opt.fat_ridge_foreign_below = per_head(foreign_below, n, h.opt.fat_ridge_foreign_below);
      h.opt.quiet = true;
      heads.push_back(std::move(h));
    }
    if (frames) {
      // The head frame of each head's auto-placed FDPs against the file's axes and the
      // placer's face frame: angles (degrees) of the pose's y and z from the file's +y, +z and
      // from the face frame's y, z; no extraction.
      for (const Head& h : heads) {
        const ArkitHead head = load_arkit_head(h.path, {});
        const FdpPlacement pl = place_fdps_from_shapes(head.rest, head.shapes);
        const NeutralPose pose = find_neutral_pose(head.rest.positions, pl.map);
        const glm::mat3 rt = glm::transpose(pose.rotation);  // columns: x, y, z in world
        auto deg = [](glm::vec3 a, glm::vec3 b) {
          return std::acos(std::clamp(glm::dot(glm::normalize(a), glm::normalize(b)), -1.f, 1.f)) *
                 57.29578f;
        };
        std::printf(
            "%s: pose y vs file +y %.1f (%+.2f toward +z), vs face-frame y %.1f; pose z vs "
            "file +z %.1f; face-frame y vs file +y %.1f\n",
            h.name.c_str(), deg(rt[1], {0, 1, 0}), std::atan2(rt[1].z, rt[1].y) * 57.29578f,
            deg(rt[1], pl.axes[1]), deg(rt[2], {0, 0, 1}), deg(pl.axes[1], {0, 1, 0}));
        {
          // Lean (degrees toward the face's front, about x) of the lid line 3.1-3.3 + 3.2-3.4
          // and of the brow-lip line against the face frame's y.
          auto P = [&](const char* id) {
            const auto v = pl.map.vertex(id);
            return v ? glm::transpose(pl.axes) * (head.rest.positions[*v] - pl.origin)
                     : glm::vec3(0.f);
          };
          const glm::vec3 lids =
              glm::normalize(P("3.1") - P("3.3")) + glm::normalize(P("3.2") - P("3.4"));
          const glm::vec3 bl = P("4.1") + P("4.2") - P("2.2") - P("2.3");
          std::printf("   lean in the face frame: lids %+.2f, brows-lips %+.2f\n",
                      std::atan2(lids.z, lids.y) * 57.29578f, std::atan2(bl.z, bl.y) * 57.29578f);
        }
        if (!picture.empty()) {
          // The placement drawn in the face frame, as the encoder's fdp.png.
          std::vector<glm::vec3> q(head.rest.positions.size());
          for (std::size_t v = 0; v < q.size(); ++v)
            q[v] = glm::transpose(pl.axes) * (head.rest.positions[v] - pl.origin);
          write_file_atomic(picture + "." + h.name + ".png", render_fdp_png(head.rest, q, pl.map));
        }
        {
          // FAP units in ES0, and the brow FAPs each brow shape gives at weight 1: the FDP's
          // displacement in the head frame over its FAPU (x 1024), against the largest the
          // same shape gives on any skin vertex of the FDP's side ("best"), which tells a
          // placement that misses the brow from a rig whose brows move less.
          std::vector<glm::vec3> q(head.rest.positions.size());
          for (std::size_t v = 0; v < q.size(); ++v) q[v] = pose.apply(head.rest.positions[v]);
          const FapuValues u = compute_fapus(fdp_positions(pl.map, q));
          std::printf("   FAPU / ES0: ENS0 %.3f, MNS0 %.3f, MW0 %.3f, IRISD0 %.3f (ES0 %.4g)\n",
                      u.ENS0 / u.ES0, u.MNS0 / u.ES0, u.MW0 / u.ES0, u.IRISD0 / u.ES0, u.ES0);
          for (const ArkitShapeDelta& s : head.shapes) {
            const std::string name(arkit_shape_name(s.shape));
            if (name.rfind("Brow", 0) != 0) continue;
            std::printf("   %s:", name.c_str());
            for (const char* id : {"4.1", "4.2", "4.3", "4.4", "4.5", "4.6"}) {
              const auto v = pl.map.vertex(id);
              if (!v) continue;
              const float side = q[*v].x;
              float best = 0;
              for (std::size_t w = 0; w < q.size(); ++w)
                if (q[w].x * side > 0 && q[w].y > q[*v].y - 0.3f * u.ES0)
                  best = std::max(best, std::abs((pose.rotation * s.delta[w]).y));
              const glm::vec3 d = pose.rotation * s.delta[*v];
              std::printf(" %s y %+.0f x %+.0f (best |y| %.0f);", id, 1024 * d.y / u.ENS0,
                          1024 * d.x / u.ES0, 1024 * best / u.ENS0);
            }
            std::printf("\n");
          }
          // --shape-faps: each listed translation FAP's value at weight 1 of every ARKit shape
          // that moves its FDP by at least 20 units (the sign says which way the shape takes it).
          for (const int fap : shape_faps) {
            const FapInfo& info = fap_info(fap);
            const auto v = pl.map.vertex(std::string(info.fdp));
            if (info.motion != FapMotion::kTranslation || !v) continue;
            std::printf("   FAP %d %s (%s):", fap, std::string(info.name).c_str(),
                        std::string(info.fdp).c_str());
            for (const ArkitShapeDelta& s : head.shapes) {
              const double val =
                  glm::dot(pose.rotation * s.delta[*v], fap_direction(fap)) / u.unit(info.fapu);
              if (std::abs(val) >= 20)
                std::printf(" %s %+.0f", std::string(arkit_shape_name(s.shape)).c_str(), val);
            }
            std::printf("\n");
          }
        }
        for (const char* id : {"3.1", "3.3", "3.2", "3.4", "3.5", "3.6", "2.2", "2.3", "8.1", "8.2",
                               "2.1", "9.3", "4.1", "4.2", "11.1", "7.1"}) {
          const auto v = pl.map.vertex(id);
          if (!v) continue;
          const glm::vec3 q =
              glm::transpose(pl.axes) * (head.rest.positions[*v] - pl.origin) / pl.scale;
          std::printf("   %s face frame (%.3f %.3f %.3f) of the skin width\n", id, q.x, q.y, q.z);
        }
      }
      const BuiltinFace face = make_builtin_face();
      const NeutralPose pose = find_neutral_pose(face.model.mesh.positions, face.model.fdps);
      const glm::mat3 rt = glm::transpose(pose.rotation);
      std::printf("builtin: pose y %+.2f toward +z\n", std::atan2(rt[1].z, rt[1].y) * 57.29578f);
      {
        const auto& P = face.model.mesh.positions;
        auto at = [&](const char* id) { return P[*face.model.fdps.vertex(id)]; };
        const glm::vec3 lids =
            glm::normalize(at("3.1") - at("3.3")) + glm::normalize(at("3.2") - at("3.4"));
        const glm::vec3 bl = at("4.1") + at("4.2") - at("2.2") - at("2.3");
        std::printf("   lean in the file frame: lids %+.2f, brows-lips %+.2f\n",
                    std::atan2(lids.z, lids.y) * 57.29578f, std::atan2(bl.z, bl.y) * 57.29578f);
      }
      return 0;
    }
    for (Head& h : heads) {
      const auto t0 = std::chrono::steady_clock::now();
      std::fprintf(stderr, "bench_retarget: extracting %s with %s ...\n", h.name.c_str(),
                   capture.c_str());
      h.r = extract(h.opt);
      h.direct = bench::head_removed_source(h.opt, h.r);
      h.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
      const std::size_t nf = h.r.faps.frames.size(), nv = h.direct.vertex_count();
      double sum = 0;
      for (std::size_t f = 0; f < nf; ++f)
        for (std::size_t v = 0; v < nv; ++v) {
          const glm::vec3 d = h.direct.frame(f)[v] - h.r.model.mesh.positions[v];
          sum += glm::dot(d, d);
        }
      h.motion_rms = std::sqrt(sum / static_cast<double>(std::max<std::size_t>(nf * nv, 1)));
    }
    const std::size_t n = heads.size();
    std::vector<std::vector<Cell>> cells(n, std::vector<Cell>(n));
    std::vector<std::vector<std::vector<double>>> clamped(
        3, std::vector<std::vector<double>>(n, std::vector<double>(n, 0.0)));
    std::vector<std::vector<std::vector<Gain>>> g(n, std::vector<std::vector<Gain>>(n));
    for (std::size_t b = 0; b < n; ++b) {
      const DeformPlan plan(heads[b].r.model);
      for (std::size_t a = 0; a < n; ++a) {
        std::vector<FapFrame> faps = heads[a].r.faps.frames;
        faps.resize(std::min(faps.size(), heads[b].r.faps.frames.size()));
        if (clamp && a != b) {
          // Variants measured in the same run: [0] A's values clamped to B's fitted FAT range;
          // [1] each FAP side scaled from A's fitted range to B's (hi_B / hi_A above 0,
          // lo_B / lo_A below); [2] scaled, then clamped.
          const FapRangeMap range_map(heads[a].r.model.fat, heads[b].r.model.fat);
          std::vector<FatRange> ranges;  // B's covered ranges, for the clamp
          for (const FatTable& t : heads[b].r.model.fat.tables)
            if (const FatRange rg = fat_range(t); rg.covered) ranges.push_back(rg);
          for (int variant = 0; variant < 3; ++variant) {
            std::vector<FapFrame> held = faps;
            for (FapFrame& fr : held) {
              if (variant >= 1) {
                const FapFrame before = fr;
                range_map.apply(fr);  // decoder --retarget-from
                if (!map_eyes)        // --map-eyes 0: the eyeball angles as A gave them
                  for (int fap = 23; fap <= 26; ++fap)
                    if (before.has(fap)) fr.set(fap, before.get(fap));
              }
              if (variant != 1)
                for (const FatRange& rg : ranges)
                  if (fr.has(rg.fap))
                    fr.set(rg.fap, std::clamp(fr.get(rg.fap), static_cast<float>(rg.lo),
                                              static_cast<float>(rg.hi)));
            }
            clamped[variant][a][b] =
                bench::measure(plan, held, heads[b].direct).rms / heads[b].motion_rms;
          }
        }
        const bench::ErrorStats e = bench::measure(plan, faps, heads[b].direct);
        cells[a][b].r = e.rms / heads[b].motion_rms;
        if (diag) {
          // Where the error is: per sub-mesh of B, RMS error and RMS motion (model units).
          const std::size_t nv = plan.vertex_count();
          DeformContext ctx(plan);
          std::vector<glm::vec3> pos(nv);
          const Mesh& m = heads[b].r.model.mesh;
          std::vector<double> err(m.submeshes.size()), mot(m.submeshes.size());
          for (std::size_t f = 0; f < faps.size(); ++f) {
            bench::deform_without_head(plan, ctx, faps[f], pos);
            for (std::size_t k = 0; k < m.submeshes.size(); ++k)
              for (std::uint32_t v = m.submeshes[k].first_vertex;
                   v < m.submeshes[k].first_vertex + m.submeshes[k].vertex_count; ++v) {
                const glm::vec3 d = heads[b].direct.frame(f)[v];
                err[k] += glm::dot(pos[v] - d, pos[v] - d);
                mot[k] += glm::dot(d - m.positions[v], d - m.positions[v]);
              }
          }
          std::fprintf(stderr, "%s -> %s:", heads[a].name.c_str(), heads[b].name.c_str());
          for (std::size_t k = 0; k < m.submeshes.size(); ++k)
            std::fprintf(stderr, " %s err %.3g motion %.3g;", m.submeshes[k].name.c_str(),
                         std::sqrt(err[k] / static_cast<double>(faps.size())),
                         std::sqrt(mot[k] / static_cast<double>(faps.size())));
          std::fprintf(stderr, "\n");
          // Which FAPs of A hurt on B: R with each one left out (the eight largest drops), and
          // how often A's values leave B's fitted ranges.
          FatRangeCounter outside(heads[b].r.model.fat);
          for (const FapFrame& fr : faps) outside.add(fr);
          const auto [worst_fap, worst_n] = outside.most_often();
          std::vector<std::pair<double, int>> drops;
          for (int fap = 3; fap <= 68; ++fap) {
            if (fap >= 48 && fap <= 50) continue;
            std::vector<FapFrame> less = faps;
            bool any = false;
            for (FapFrame& fr : less)
              if (fr.has(fap)) {
                fr.clear(fap);
                any = true;
              }
            if (!any) continue;
            const double rr = bench::measure(plan, less, heads[b].direct).rms / heads[b].motion_rms;
            drops.emplace_back(cells[a][b].r - rr, fap);
          }
          std::sort(drops.rbegin(), drops.rend());
          std::fprintf(stderr,
                       "  frames outside B's FAT ranges %llu (most: FAP %d, %llu); R without:",
                       static_cast<unsigned long long>(outside.frames_outside()), worst_fap,
                       static_cast<unsigned long long>(worst_n));
          for (std::size_t k = 0; k < std::min<std::size_t>(8, drops.size()); ++k)
            std::fprintf(stderr, " %d -%.3f", drops[k].second, drops[k].first);
          std::fprintf(stderr, "\n");
        }
        cells[a][b].pct = 100.0 * e.rms / heads[b].r.model.fapu.ES0;
        g[a][b] = fap_gains(heads[a].r.faps, heads[b].r.faps);
      }
    }

    if (!picture.empty()) {
      // The most expressive frame of the capture on the first head.
      const Head& h0 = heads.front();
      std::size_t best = 0;
      double best_d = -1;
      for (std::size_t f = 0; f < h0.r.faps.frames.size(); ++f) {
        double d = 0;
        for (std::size_t v = 0; v < h0.direct.vertex_count(); ++v)
          d += glm::dot(h0.direct.frame(f)[v] - h0.r.model.mesh.positions[v],
                        h0.direct.frame(f)[v] - h0.r.model.mesh.positions[v]);
        if (d > best_d) best_d = d, best = f;
      }
      const int size = 420;
      Canvas img(static_cast<int>(n) * size, 2 * size + 40);
      for (std::size_t b = 0; b < n; ++b) {
        const Head& h = heads[b];
        glm::vec3 lo(1e30f), hi(-1e30f);
        for (const glm::vec3& p : h.r.model.mesh.positions) {
          lo = glm::min(lo, p);
          hi = glm::max(hi, p);
        }
        const auto src = h.direct.frame(best);
        const std::vector<glm::vec3> skin(h.r.model.mesh.positions.size(),
                                          glm::vec3(225, 210, 195));
        draw_front(img, h.r.model.mesh, std::vector<glm::vec3>(src.begin(), src.end()), skin,
                   static_cast<int>(b) * size, 0, size, lo, hi);
        // With --clamp the frame goes through the range map (decoder --retarget-from), as the
        // figure the goal is measured on; the label is that pair's R.
        FapFrame shown = h0.r.faps.frames[best];
        if (clamp && b != 0) FapRangeMap(h0.r.model.fat, h.r.model.fat).apply(shown);
        draw_front(img, h.r.model.mesh, deform_frame(h.r.model, shown), skin,
                   static_cast<int>(b) * size, size, size, lo, hi);
        char label[32];
        std::snprintf(label, sizeof label, "%.3f",
                      clamp && b != 0 ? clamped[1][0][b] : cells[0][b].r);  // R of Face Cap's FAPs
        img.text(static_cast<int>(b) * size + 10, 2 * size + 8, label, 4);
      }
      const std::vector<std::uint8_t> bytes = img.png();
      if (bytes.empty()) throw Error("PNG encoding failed");
      write_file_atomic(picture, bytes);
      std::fprintf(stderr, "wrote %s (frame %zu)\n", picture.c_str(), best);
    }

    if (json) {
      std::printf("{\n  \"capture\": \"%s\",\n  \"heads\": [", capture.c_str());
      for (std::size_t i = 0; i < n; ++i)
        std::printf(
            "%s{\"name\": \"%s\", \"vertices\": %zu, \"frames\": %zu, \"es0\": %.6g, "
            "\"recon_rms_pct_es0\": %.4f, \"extract_seconds\": %.2f}",
            i ? ", " : "", heads[i].name.c_str(), heads[i].direct.vertex_count(),
            heads[i].r.faps.frames.size(), heads[i].r.model.fapu.ES0, heads[i].r.recon_rms_pct_es0,
            heads[i].seconds);
      std::printf("],\n  \"pairs\": [\n");
      bool first = true;
      for (std::size_t a = 0; a < n; ++a)
        for (std::size_t b = 0; b < n; ++b) {
          std::printf(
              "%s    {\"from\": \"%s\", \"to\": \"%s\", \"r\": %.4f, \"rms_pct_es0\": %.4f}",
              first ? "" : ",\n", heads[a].name.c_str(), heads[b].name.c_str(), cells[a][b].r,
              cells[a][b].pct);
          first = false;
        }
      std::printf("\n  ]\n}\n");
      return 0;
    }
    std::printf(
        "Capture %s. R = RMS(played - direct) / RMS(neutral - direct) over B's vertices "
        "and frames; RMS error in %% of B's ES0.\n\n| FAPs of \\ played on |",
        capture.c_str());
    // One markdown table row per A, one column per B.
    auto table = [&](const std::function<void(std::size_t, std::size_t)>& cell) {
      for (const Head& h : heads) std::printf(" %s |", h.name.c_str());
      std::printf("\n|---|");
      for (std::size_t i = 0; i < n; ++i) std::printf("---|");
      std::printf("\n");
      for (std::size_t a = 0; a < n; ++a) {
        std::printf("| %s |", heads[a].name.c_str());
        for (std::size_t b = 0; b < n; ++b) cell(a, b);
        std::printf("\n");
      }
    };
    table([&](std::size_t a, std::size_t b) {
      std::printf(" %.3f / %.3f%% |", cells[a][b].r, cells[a][b].pct);
    });
    if (clamp) {
      const char* what[3] = {"clamped to B's fitted FAT ranges",
                             "scaled from A's fitted FAT range to B's, per side",
                             "scaled from A's range to B's, then clamped"};
      for (int variant = 0; variant < 3; ++variant) {
        std::printf("\nR with A's values %s (--clamp):\n\n| FAPs of \\ played on |", what[variant]);
        table([&](std::size_t a, std::size_t b) {
          std::printf(" %.3f |", a == b ? cells[a][b].r : clamped[variant][a][b]);
        });
      }
    }
    std::printf(
        "\n| head | vertices | frames | ES0 | own reconstruction %% ES0 | eye FAPs from (left, "
        "right) | foreign ridge (below) | extraction s "
        "|\n|---|---:|---:|---:|---:|---|---|---:|\n");
    for (const Head& h : heads)
      std::printf("| %s | %zu | %zu | %.4g | %.3f | %s, %s | %g (%g) | %.1f |\n", h.name.c_str(),
                  h.direct.vertex_count(), h.r.faps.frames.size(), h.r.model.fapu.ES0,
                  h.r.recon_rms_pct_es0, h.r.eye_fap_source[0].c_str(),
                  h.r.eye_fap_source[1].c_str(), h.opt.fat_ridge_foreign,
                  h.opt.fat_ridge_foreign_below, h.seconds);
    std::printf("\nFAP gains B/A (least squares) outside 0.67..1.5, per ordered pair:\n\n");
    for (std::size_t a = 0; a < n; ++a)
      for (std::size_t b = 0; b < n; ++b) {
        if (a == b) continue;
        std::string line;
        for (const Gain& x : g[a][b])
          if (gains || x.g < 0.67 || x.g > 1.5) {
            char buf[48];
            std::snprintf(buf, sizeof buf, " %d:%.2f", x.fap, x.g);
            line += buf;
          }
        std::printf("- %s -> %s:%s\n", heads[a].name.c_str(), heads[b].name.c_str(),
                    line.empty() ? " none" : line.c_str());
      }
  } catch (const Error& e) {
    std::fprintf(stderr, "bench_retarget: %s\n", e.what());
    return 1;
  }
  return 0;
}
