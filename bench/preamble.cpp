// bench_preamble: what the higher-mode preamble costs per head, protocol 2 (zlib of the raw
// mesh and FAT bytes, rebuilt here as protocol 2 sent them) against protocol 4's coding (the
// Fat payload without a basis) and protocol 5's (with the head's morph targets as the basis,
// when it has them; preamble.hpp), the error they add end to end (the same: the basis changes
// the bytes, not the decoded FAT) and the time to encode and decode them. v5 is what
// code_preamble serves: with the basis when that is smaller (`targets` = 0 when it is not).
//
//   bench_preamble [--data DIR] [--source DIR] [--inputs builtin,facecap,s07,facecap-animation]
//                  [--stats] [--vertices N] [--position-step S] [--fat-step S] [--prune S]
//   (steps in ES0)
//
// Heads: the built-in face (20k vertices unless --vertices, its 10 s performance) and the Face
// Cap head as `encoder --listen` serves it (default options, `--fat-source auto`: the `both` FAT
// with its own animation, and with the S07 Live Link capture; the eyes' axes as --listen's
// auto resolves them, clip), and with `--fat-source animation` (facecap-animation,
// the FAT the web viewer's test streams). Added error: RMS over every vertex and frame of the
// head's animation of the decoded face with the protocol 4 model minus with the original one
// (head FAPs cleared), in % of ES0. Decode time: best of 5 (Model + Fat payloads). --stats
// prints per FAP where the FAT's vertices and intervals are and how many the prune bound drops.
#include <zlib.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <sstream>
#include <string>
#include <vector>

#include "bench_source.hpp"
#include "fapstream/common/builtin_face.hpp"
#include "fapstream/common/error.hpp"
#include "fapstream/common/fat_file.hpp"
#include "fapstream/decoder/deform.hpp"
#include "fapstream/encoder/extract.hpp"
#include "fapstream/protocol/byte_io.hpp"
#include "fapstream/protocol/messages.hpp"
#include "fapstream/protocol/preamble.hpp"

using namespace fapstream;

namespace {

using Clock = std::chrono::steady_clock;
double ms_since(Clock::time_point t0) {
  return std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
}

// Protocol 2's Model bytes before zlib: u32 V, T, S, positions, corners, sub-mesh records.
Bytes v2_model_raw(const Mesh& mesh) {
  Bytes raw;
  ByteWriter w(raw);
  w.u32(static_cast<std::uint32_t>(mesh.positions.size()));
  w.u32(static_cast<std::uint32_t>(mesh.triangles.size()));
  w.u32(static_cast<std::uint32_t>(mesh.submeshes.size()));
  for (const glm::vec3& p : mesh.positions) {
    w.f32(p.x);
    w.f32(p.y);
    w.f32(p.z);
  }
  for (const Triangle& t : mesh.triangles)
    for (std::uint32_t c : t) w.u32(c);
  for (const SubMesh& s : mesh.submeshes) {
    w.str16(s.name, 256);
    w.u32(s.first_vertex);
    w.u32(s.vertex_count);
    w.u32(s.first_triangle);
    w.u32(s.triangle_count);
  }
  return raw;
}

// Protocol 2's payload: u32 raw size + zlib level 6.
std::size_t v2_zlib_size(const Bytes& raw) {
  uLongf bound = compressBound(static_cast<uLong>(raw.size()));
  Bytes z(bound);
  if (compress2(z.data(), &bound, raw.data(), static_cast<uLong>(raw.size()), 6) != Z_OK)
    throw Error("zlib compress failed");
  return 4 + bound;
}

// RMS (model units) of the decoded face with `b` minus with `a` over all frames and vertices.
double added_rms(const FaceModel& a, const FaceModel& b, const std::vector<FapFrame>& faps) {
  const DeformPlan pa(a), pb(b);
  DeformContext ca(pa), cb(pb);
  const std::size_t nv = pa.vertex_count();
  std::vector<glm::vec3> xa(nv), xb(nv);
  double sum = 0;
  for (const FapFrame& f0 : faps) {
    FapFrame f = f0;
    for (int h = 48; h <= 50; ++h) f.clear(h);
    DeformJob ja{}, jb{};
    ja.plan = &pa, ja.frame = &f, ja.context = &ca, ja.positions = xa;
    jb.plan = &pb, jb.frame = &f, jb.context = &cb, jb.positions = xb;
    if (!ja.run() || !jb.run()) throw Error("deform job rejected");
    for (std::size_t v = 0; v < nv; ++v) {
      const glm::vec3 d = xb[v] - xa[v];
      sum += double(glm::dot(d, d));
    }
  }
  return std::sqrt(sum / double(std::max<std::size_t>(1, faps.size() * nv)));
}

void print_stats(const FaceModel& m, const PreambleQuant& q) {
  std::printf("  FAP  entries  vertices  intervals  slots  below-prune\n");
  std::size_t tv = 0, ts = 0, tb = 0;
  for (const FatTable& t : m.fat.tables) {
    std::size_t nv = 0, slots = 0, below = 0, ni = 0;
    const double unit = m.fapu.unit_of_fap(t.fap);
    for (const FatMeshEntry& e : t.meshes) {
      const std::size_t n = e.intervals();
      ni = std::max(ni, n);
      nv += e.vertices.size();
      slots += e.vertices.size() * n;
      for (std::size_t i = 0; i < e.vertices.size(); ++i) {
        double largest = 0;
        for (std::size_t b = 0; b < e.borders.size(); ++b) {
          const glm::vec3 d = fat_eval(e, i, float(e.borders[b]), unit);
          largest = std::max(largest, double(glm::length(d)));
        }
        below += largest < q.fat_prune_es0 * m.fapu.ES0 ? 1 : 0;
      }
    }
    std::printf("  %3d  %7zu  %8zu  %9zu  %5zu  %11zu\n", t.fap, t.meshes.size(), nv, ni, slots,
                below);
    tv += nv, ts += slots, tb += below;
  }
  std::printf("  all           %8zu             %5zu  %11zu\n", tv, ts, tb);
  // How large the rows are (largest offset over the borders, ES0) and how many are linear.
  std::vector<double> big;
  std::size_t linear = 0, two = 0;
  for (const FatTable& t : m.fat.tables) {
    const double unit = m.fapu.unit_of_fap(t.fap);
    for (const FatMeshEntry& e : t.meshes)
      for (std::size_t i = 0; i < e.vertices.size(); ++i) {
        double largest = 0;
        for (std::int32_t b : e.borders)
          largest = std::max(largest, double(glm::length(fat_eval(e, i, float(b), unit))));
        big.push_back(largest / m.fapu.ES0);
        if (e.intervals() == 2) {
          ++two;
          const glm::vec3 a = e.displacements[i * 2], b = e.displacements[i * 2 + 1];
          linear += glm::length(a - b) <= 0.01f * glm::length(b) ? 1 : 0;
        }
      }
  }
  std::sort(big.begin(), big.end());
  std::printf("  row size (ES0) percentiles:");
  for (double pc : {0.1, 0.25, 0.5, 0.75, 0.9, 0.99})
    std::printf(" p%g %.2e", pc * 100,
                big.empty() ? 0.0 : big[std::size_t(pc * double(big.size() - 1))]);
  std::printf("\n  two-interval rows %zu, linear (D equal on both sides within 1%%) %zu\n", two,
              linear);
}

}  // namespace

int main(int argc, char** argv) {
  std::string data = FAPSTREAM_DATA_DIR, source = std::string(FAPSTREAM_DATA_DIR) + "/..";
  std::string which = "builtin,facecap,s07,facecap-animation";
  bool stats = false;
  std::uint32_t builtin_vertices = 20000;
  PreambleQuant q;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    auto next = [&]() -> std::string {
      if (i + 1 >= argc) throw Error(a + " needs a value");
      return argv[++i];
    };
    if (a == "--data") {
      data = next();
    } else if (a == "--source") {
      source = next();
    } else if (a == "--inputs") {
      which = next();
    } else if (a == "--vertices") {
      builtin_vertices = static_cast<std::uint32_t>(std::stoul(next()));
    } else if (a == "--stats") {
      stats = true;
    } else if (a == "--position-step") {
      q.position_step_es0 = std::stod(next());
    } else if (a == "--fat-step") {
      q.fat_step_es0 = std::stod(next());
    } else if (a == "--prune") {
      q.fat_prune_es0 = std::stod(next());
    } else {
      std::fprintf(
          stderr,
          "usage: bench_preamble [--data DIR] [--source DIR] [--inputs "
          "builtin,facecap,s07,facecap-animation] [--stats] [--vertices N (built-in face)] "
          "[--position-step S] [--fat-step S] [--prune S]\n");
      return 2;
    }
  }
  const std::string glb = data + "/threejs-facecap/facecap_decoded.glb";
  const std::string meshopt = data + "/threejs-facecap/facecap.meshopt.glb";
  std::printf("steps (ES0): positions %g, FAT %g, prune %g\n", q.position_step_es0, q.fat_step_es0,
              q.fat_prune_es0);
  std::printf(
      "%-18s %6s | %9s %7s %9s %9s | %8s %7s %8s %8s | %9s %9s %9s %9s | %7s %7s %8s %8s "
      "%9s %9s | %s\n",
      "head", "verts", "v2 model", "fdps", "v2 fat", "v2 total", "v4 model", "fdps", "v4 fat",
      "v4 total", "added %ES0", "v4 dec ms", "v4 enc ms", "v2 dec ms", "targets", "basis B",
      "v5 fat", "v5 total", "v5 dec ms", "v5 enc ms", "model %ES0 | glTF (meshopt)");
  std::stringstream ws(which);
  for (std::string n; std::getline(ws, n, ',');) {
    FaceModel model;
    std::vector<FapFrame> faps;
    std::string name = n, gltf = "-";
    double model_error = -1;  // the analysis' own reconstruction error of its clip, % ES0
    if (n == "builtin") {
      const BuiltinFace face = make_builtin_face(builtin_vertices);
      faps = make_builtin_performance(face, 10.0, 25.0).frames;
      model = face.model;
      name = "built-in (10 s)";
    } else if (n == "facecap" || n == "s07" || n == "facecap-animation") {
      EncoderOptions o;
      o.quiet = true;
      o.input = glb;
      o.fdp = source + "/examples/facecap/facecap.fdp";
      if (n == "s07") o.weights = data + "/livelinkface-csv/S07-001.csv";
      if (n == "facecap-animation") o.fat_source = "animation";
      o.eye_axes = bench::eye_axes_as_listen(o);  // as `encoder --listen` serves it
      AnalysisResult r = extract(o);
      model_error = r.recon_rms_pct_es0;
      model = std::move(r.model);
      faps = std::move(r.faps.frames);
      name = n == "s07"       ? "Face Cap + S07"
             : n == "facecap" ? "Face Cap (own)"
                              : "Face Cap, anim FAT";
      if (std::filesystem::exists(meshopt))
        gltf = std::to_string(std::filesystem::file_size(meshopt));
    } else {
      std::fprintf(stderr, "unknown input '%s'\n", n.c_str());
      return 2;
    }
    const auto nv = static_cast<std::uint32_t>(model.mesh.positions.size());
    const Bytes fdps = encode_fdps(model.fdps);
    const Bytes raw_model = v2_model_raw(model.mesh);
    const Bytes raw_fat = encode_fat(model.fat, nv);
    const std::size_t v2_model = v2_zlib_size(raw_model), v2_fat = v2_zlib_size(raw_fat);
    const auto t_enc = Clock::now();
    const Bytes v4_model = encode_model(model.mesh, model.fapu.ES0, q);
    const Bytes v4_fat = encode_fat_message(model.fat, nv, model.mesh.triangles, model.fapu, q);
    const double enc_ms = ms_since(t_enc);
    const auto t_enc5 = Clock::now();
    // What code_preamble serves: the payload with the basis, or without when that is smaller.
    const Bytes with_basis =
        encode_fat_message(model.fat, nv, model.mesh.triangles, model.fapu, q, model.targets);
    const double enc5_ms = ms_since(t_enc5) + enc_ms;
    const Bytes& v5_fat = with_basis.size() < v4_fat.size() ? with_basis : v4_fat;
    // The basis alone: a payload with it and no tables, minus one without either.
    const std::size_t basis_bytes =
        encode_fat_message(Fat{}, nv, model.mesh.triangles, model.fapu, q, model.targets).size() -
        encode_fat_message(Fat{}, nv, model.mesh.triangles, model.fapu, q).size();
    // Decode time: best of 5 runs.
    double dec_ms = 1e30;
    FaceModel recon = model;
    for (int k = 0; k < 5; ++k) {
      const auto t0 = Clock::now();
      recon.mesh = decode_model(v4_model);
      recon.fat = decode_fat_message(v4_fat, nv, recon.mesh.triangles);
      dec_ms = std::min(dec_ms, ms_since(t0));
    }
    double dec5_ms = 1e30;
    Fat fat5;
    for (int k = 0; k < 5; ++k) {
      const auto t0 = Clock::now();
      const Mesh mesh = decode_model(v4_model);
      fat5 = decode_fat_message(v5_fat, nv, mesh.triangles);
      dec5_ms = std::min(dec5_ms, ms_since(t0));
    }
    // Protocol 2's decode for comparison: inflate both, parse the FAT.
    double v2_ms = 1e30;
    {
      Bytes zm(compressBound(static_cast<uLong>(raw_model.size()))),
          zf(compressBound(static_cast<uLong>(raw_fat.size())));
      uLongf lm = zm.size(), lf = zf.size();
      compress2(zm.data(), &lm, raw_model.data(), static_cast<uLong>(raw_model.size()), 6);
      compress2(zf.data(), &lf, raw_fat.data(), static_cast<uLong>(raw_fat.size()), 6);
      Bytes om(raw_model.size()), of(raw_fat.size());
      for (int k = 0; k < 5; ++k) {
        const auto t0 = Clock::now();
        uLongf a = om.size(), b = of.size();
        uncompress(om.data(), &a, zm.data(), lm);
        uncompress(of.data(), &b, zf.data(), lf);
        const Fat f = decode_fat(of, "v2");
        v2_ms = std::min(v2_ms, ms_since(t0));
        if (f.tables.size() != model.fat.tables.size()) throw Error("v2 FAT mismatch");
      }
    }
    const double added = added_rms(model, recon, faps) / model.fapu.ES0 * 100.0;
    // Exactness on a real head: what the hub streams (its reconstruction, coded again) decodes
    // to that reconstruction bit for bit.
    const FaceModel again = reconstruct_preamble(recon, q);
    bool exact = again.mesh.positions == recon.mesh.positions &&
                 again.fat.tables.size() == recon.fat.tables.size();
    for (std::size_t t = 0; exact && t < recon.fat.tables.size(); ++t) {
      const auto &a = again.fat.tables[t].meshes, &b = recon.fat.tables[t].meshes;
      exact = a.size() == b.size();
      for (std::size_t e = 0; exact && e < a.size(); ++e)
        exact = a[e].vertices == b[e].vertices && a[e].displacements == b[e].displacements;
    }
    if (!exact)
      std::printf("NOT EXACT: re-coding the reconstruction changed it (%s)\n", name.c_str());
    // The basis must not change the decoded FAT.
    bool same5 = fat5.tables.size() == recon.fat.tables.size();
    for (std::size_t t = 0; same5 && t < fat5.tables.size(); ++t) {
      const auto &a = fat5.tables[t].meshes, &b = recon.fat.tables[t].meshes;
      same5 = a.size() == b.size();
      for (std::size_t e = 0; same5 && e < a.size(); ++e)
        same5 = a[e].vertices == b[e].vertices && a[e].displacements == b[e].displacements;
    }
    if (!same5) std::printf("NOT EXACT: the v5 FAT differs from the v4 one (%s)\n", name.c_str());
    const std::size_t frame = 9;  // framing per message: type, length, CRC
    const std::size_t v2_total = v2_model + fdps.size() + v2_fat + 3 * frame;
    const std::size_t v4_total = v4_model.size() + fdps.size() + v4_fat.size() + 3 * frame;
    const std::size_t v5_total = v4_model.size() + fdps.size() + v5_fat.size() + 3 * frame;
    std::printf(
        "%-18s %6u | %9zu %7zu %9zu %9zu | %8zu %7zu %8zu %8zu | %9.4f%% %9.1f %9.1f %9.1f | %7zu "
        "%7zu %8zu %8zu %9.1f %9.1f | %.4f%% | %s\n",
        name.c_str(), nv, v2_model, fdps.size(), v2_fat, v2_total, v4_model.size(), fdps.size(),
        v4_fat.size(), v4_total, added, dec_ms, enc_ms, v2_ms,
        &v5_fat == &v4_fat ? std::size_t{0} : model.targets.size(), basis_bytes, v5_fat.size(),
        v5_total, dec5_ms, enc5_ms, model_error, gltf.c_str());
    if (stats) print_stats(model, q);
    std::fflush(stdout);
  }
  return 0;
}
