// bench_deform: speed of the decoder's FAT deformation job (decoder/deform.hpp) against
// common's deform_reference, on a synthetic 50,000-vertex face with 40 active FAPs, plus a
// streaming-bandwidth baseline, and on the built-in face (its FAT and scripted performance). Prints
// a table, or JSON with --json. Single thread: the numbers are per core.
//
//   bench_deform [--json] [--vertices N] [--faps K] [--frames F]
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <random>
#include <string>
#include <vector>

#include "fapstream/common/builtin_face.hpp"
#include "fapstream/common/face_model.hpp"
#include "fapstream/common/mesh.hpp"
#include "fapstream/decoder/deform.hpp"

namespace {

using namespace fapstream;
using Clock = std::chrono::steady_clock;

// A bumpy grid "face" of about n vertices, with FDP 7.1 and hand-set FAPUs.
FaceModel make_grid(std::uint32_t n, int& side) {
  side = static_cast<int>(std::ceil(std::sqrt(double(n))));
  FaceModel m;
  for (int j = 0; j < side; ++j)
    for (int i = 0; i < side; ++i) {
      const float x = -1.f + 2.f * float(i) / float(side - 1),
                  y = -1.f + 2.f * float(j) / float(side - 1);
      m.mesh.positions.push_back({x, y, 0.2f * (1.f - x * x - y * y) + 0.01f * std::sin(9.f * x)});
    }
  for (int j = 0; j + 1 < side; ++j)
    for (int i = 0; i + 1 < side; ++i) {
      const auto a = std::uint32_t(j * side + i), b = a + 1, c = a + 1 + std::uint32_t(side),
                 d = a + std::uint32_t(side);
      m.mesh.triangles.push_back({a, b, c});
      m.mesh.triangles.push_back({a, c, d});
    }
  m.mesh.submeshes.push_back({"skin", 0, std::uint32_t(m.mesh.positions.size()), 0,
                              std::uint32_t(m.mesh.triangles.size())});
  m.fdps.set(*FdpId::parse("7.1"), std::uint32_t(side / 2 * side + side / 2));
  m.fapu.ES0 = m.fapu.IRISD0 = m.fapu.ENS0 = m.fapu.MNS0 = m.fapu.MW0 = 0.5;
  return m;
}

// K FAP tables, each one FaceDefMesh over a rectangular patch of the grid (2-8% of the
// vertices, like the lip, brow and jaw regions of a face). scattered: keep a random 60% of
// the patch instead, so most runs are short and take the indexed path.
Fat make_fat(int side, int k, bool scattered, std::uint32_t seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> frac(0.14f, 0.28f), u(0.f, 1.f), d(-1e-3f, 1e-3f);
  Fat fat;
  int fap = 3;
  for (int t = 0; t < k; ++t, ++fap) {
    if (fap == 48) fap = 51;  // 48-50 are the head rotation
    const int w = std::max(2, int(frac(rng) * float(side))),
              h = std::max(2, int(frac(rng) * float(side)));
    const int x0 = int(u(rng) * float(side - w)), y0 = int(u(rng) * float(side - h));
    FatMeshEntry e;
    e.borders = {-1000, -500, 0, 500, 1000};
    for (int j = y0; j < y0 + h; ++j)
      for (int i = x0; i < x0 + w; ++i)
        if (!scattered || u(rng) < 0.6f) e.vertices.push_back(std::uint32_t(j * side + i));
    for (std::size_t s = 0; s < e.vertices.size() * 4; ++s)
      e.displacements.push_back({d(rng), d(rng), d(rng)});
    fat.get_or_add(fap).meshes.push_back(std::move(e));
  }
  return fat;
}

std::vector<FapFrame> make_frames(const Fat& fat, int count, std::uint32_t seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> v(-900.f, 900.f), a(-8000.f, 8000.f);
  std::vector<FapFrame> frames(static_cast<std::size_t>(count));
  for (FapFrame& f : frames) {
    for (const FatTable& t : fat.tables) f.set(t.fap, std::round(v(rng)));
    f.set(48, a(rng));
    f.set(49, a(rng));
    f.set(50, a(rng));
  }
  return frames;
}

template <class F>
double best_seconds_per_call(int reps, int calls, F&& f) {
  double best = 1e30;
  for (int r = 0; r < reps; ++r) {
    const auto t0 = Clock::now();
    for (int i = 0; i < calls; ++i) f(i);
    best = std::min(best, std::chrono::duration<double>(Clock::now() - t0).count() / calls);
  }
  return best;
}

volatile float g_sink;

struct Row {
  const char* layout;
  std::size_t vertices = 0, updates_per_frame = 0;
  double fast_s = 0, fast_normals_s = 0, ref_s = 0, bytes_per_frame = 0, max_rel_err = 0;
};

Row measure(const char* layout, const FaceModel& model, const std::vector<FapFrame>& frames) {
  const int frames_n = static_cast<int>(frames.size());
  DeformPlan plan(model);
  DeformContext ctx(plan);
  std::vector<glm::vec3> pos(model.mesh.vertex_count()), nrm(pos.size()), ref(pos.size());

  Row row;
  row.layout = layout;
  row.vertices = pos.size();
  // Updates: one per FaceDefMesh slot of a non-zero FAP per frame (a vertex receiving one
  // FAP's displacement). Bytes: neutral copy + per non-zero interval the displacement read
  // and the read-modify-write of the positions it touches (+ indices for scattered slots).
  double updates = 0, bytes = 0;
  std::vector<float> w(plan.max_intervals());
  for (const FapFrame& f : frames) {
    bytes += double(pos.size()) * 12 * 2;
    for (const DeformPlan::Table& t : plan.tables())
      for (const DeformPlan::MeshEntry& e : t.meshes) {
        const float p = f.get(t.fap);
        if (p == 0.f) continue;
        updates += e.slots;
        fat_interval_weights(e.borders, p, std::span<float>(w.data(), e.borders.size() - 1));
        for (std::size_t k = 0; k + 1 < e.borders.size(); ++k)
          if (w[k] != 0.f) bytes += double(e.slots) * 12 * 3 + double(e.scattered_slots.size()) * 8;
      }
    bytes += double(pos.size()) * 12 * 2;  // head rotation pass
  }
  row.updates_per_frame = std::size_t(updates / frames_n);
  row.bytes_per_frame = bytes / frames_n;

  DeformJob job{&plan, nullptr, nullptr, &ctx, pos, &model.mesh, {}};
  row.fast_s = best_seconds_per_call(5, frames_n, [&](int i) {
    job.frame = &frames[std::size_t(i)];
    job.run();
  });
  job.normals = nrm;
  row.fast_normals_s = best_seconds_per_call(3, frames_n, [&](int i) {
    job.frame = &frames[std::size_t(i)];
    job.run();
  });
  const int ref_calls = std::max(1, frames_n / 10);
  row.ref_s = best_seconds_per_call(2, ref_calls, [&](int i) {
    deform_reference(model, frames[std::size_t(i)], nullptr, ref);
    g_sink = ref[0].x;
  });
  // Same run, same frames: how far is the fast job from the reference?
  for (int i = 0; i < ref_calls; ++i) {
    job.frame = &frames[std::size_t(i)];
    job.run();
    deform_reference(model, frames[std::size_t(i)], nullptr, ref);
    for (std::size_t v = 0; v < ref.size(); ++v)
      for (int c = 0; c < 3; ++c)
        row.max_rel_err = std::max(row.max_rel_err, double(std::abs(pos[v][c] - ref[v][c])) /
                                                        std::max(1.0, double(std::abs(ref[v][c]))));
  }
  return row;
}

// Streaming baseline: out[i] += s * in[i] over `floats` floats (read 2, write 1 per element),
// the same access pattern as the job's dense path. Returns bytes moved per second.
double triad_bandwidth(std::size_t floats) {
  std::vector<float> a(floats, 1.f), b(floats, 0.5f);
  const double s = best_seconds_per_call(5, 4, [&](int) {
    float* __restrict pa = a.data();
    const float* __restrict pb = b.data();
    for (std::size_t i = 0; i < floats; ++i) pa[i] += 1e-7f * pb[i];
    g_sink = pa[floats / 2];
  });
  return double(floats) * 4 * 3 / s;
}

double memcpy_bandwidth(std::size_t bytes) {
  std::vector<char> a(bytes, 1), b(bytes, 2);
  const double s = best_seconds_per_call(5, 4, [&](int i) {
    std::memcpy(i % 2 ? a.data() : b.data(), i % 2 ? b.data() : a.data(), bytes);
    g_sink = float(a[bytes / 2]);
  });
  return double(bytes) * 2 / s;
}

}  // namespace

int main(int argc, char** argv) {
  bool json = false;
  std::uint32_t vertices = 50000;
  int faps = 40, frames = 200;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    if (a == "--json")
      json = true;
    else if (a == "--vertices" && i + 1 < argc)
      vertices = std::uint32_t(std::stoul(argv[++i]));
    else if (a == "--faps" && i + 1 < argc)
      faps = std::stoi(argv[++i]);
    else if (a == "--frames" && i + 1 < argc)
      frames = std::stoi(argv[++i]);
    else {
      std::fprintf(stderr, "usage: bench_deform [--json] [--vertices N] [--faps K] [--frames F]\n");
      return 2;
    }
  }
  faps = std::clamp(faps, 1, 63);
  int side = 0;
  FaceModel grid = make_grid(vertices, side);
  grid.fat = make_fat(side, faps, false, 17);
  validate_face_model(grid, "bench");
  const std::vector<FapFrame> grid_frames = make_frames(grid.fat, frames, 5);
  FaceModel scattered = grid;
  scattered.fat = make_fat(side, faps, true, 17);
  // The real thing: the built-in face's sampled FAT and its scripted performance.
  const BuiltinFace face = make_builtin_face(vertices);
  FapSequence perf = make_builtin_performance(face, frames / 25.0 + 1.0);
  perf.frames.resize(std::min<std::size_t>(perf.frames.size(), static_cast<std::size_t>(frames)));
  const Row rows[] = {measure("patches", grid, grid_frames),
                      measure("scattered", scattered, grid_frames),
                      measure("builtin", face.model, perf.frames)};
  const double dram = memcpy_bandwidth(std::size_t{256} << 20);
  const double dram_triad = triad_bandwidth(std::size_t{32} << 20);  // 128 MB per array
  const double cache_triad = triad_bandwidth(std::size_t(rows[0].bytes_per_frame / 12));
  const Row& r = rows[0];
  const double ups = double(r.updates_per_frame) / r.fast_s;
  const double job_bw = r.bytes_per_frame / r.fast_s;

  if (json) {
    std::printf("{\n  \"vertices\": %zu,\n  \"active_faps\": %d,\n  \"updates_per_frame\": %zu,\n",
                r.vertices, faps, r.updates_per_frame);
    std::printf("  \"deform_updates_per_s_per_core\": %.0f,\n", ups);
    std::printf("  \"deform_ms_per_frame\": %.4f,\n  \"deform_with_normals_ms_per_frame\": %.4f,\n",
                r.fast_s * 1e3, r.fast_normals_s * 1e3);
    std::printf("  \"reference_ms_per_frame\": %.4f,\n  \"speedup_vs_reference\": %.2f,\n",
                r.ref_s * 1e3, r.ref_s / r.fast_s);
    std::printf(
        "  \"scattered_updates_per_s_per_core\": %.0f,\n  \"scattered_ms_per_frame\": %.4f,\n",
        double(rows[1].updates_per_frame) / rows[1].fast_s, rows[1].fast_s * 1e3);
    std::printf("  \"builtin_face_vertices\": %zu,\n  \"builtin_updates_per_frame\": %zu,\n",
                rows[2].vertices, rows[2].updates_per_frame);
    std::printf("  \"builtin_updates_per_s_per_core\": %.0f,\n  \"builtin_ms_per_frame\": %.4f,\n",
                double(rows[2].updates_per_frame) / rows[2].fast_s, rows[2].fast_s * 1e3);
    std::printf("  \"max_relative_error_vs_reference\": %.3g,\n",
                std::max({rows[0].max_rel_err, rows[1].max_rel_err, rows[2].max_rel_err}));
    std::printf("  \"job_effective_gb_per_s\": %.2f,\n  \"memcpy_dram_gb_per_s\": %.2f,\n",
                job_bw / 1e9, dram / 1e9);
    std::printf("  \"triad_dram_gb_per_s\": %.2f,\n  \"triad_same_size_gb_per_s\": %.2f,\n",
                dram_triad / 1e9, cache_triad / 1e9);
    std::printf("  \"fraction_of_same_size_triad\": %.3f\n}\n", job_bw / cache_triad);
    return 0;
  }
  std::printf("bench_deform: %zu vertices, %d active FAPs (+ head rotation), single thread\n\n",
              r.vertices, faps);
  std::printf("%-10s %12s %12s %14s %14s %12s %10s %12s\n", "layout", "updates/fr", "job ms/fr",
              "job+nrm ms/fr", "reference ms", "speedup", "Mupd/s", "max rel err");
  for (const Row& x : rows)
    std::printf("%-10s %12zu %12.4f %14.4f %14.4f %11.1fx %10.1f %12.2g\n", x.layout,
                x.updates_per_frame, x.fast_s * 1e3, x.fast_normals_s * 1e3, x.ref_s * 1e3,
                x.ref_s / x.fast_s, double(x.updates_per_frame) / x.fast_s / 1e6, x.max_rel_err);
  std::printf("\nbandwidth (GB/s, bytes read + written):\n");
  std::printf("  job, patches layout (%.2f MB touched/frame)  %8.2f\n", r.bytes_per_frame / 1e6,
              job_bw / 1e9);
  std::printf("  triad out += s*in, same size as the job       %8.2f   (job at %.0f%%)\n",
              cache_triad / 1e9, 100 * job_bw / cache_triad);
  std::printf("  triad, 128 MB arrays (DRAM)                   %8.2f\n", dram_triad / 1e9);
  std::printf("  memcpy, 256 MB (DRAM)                         %8.2f\n", dram / 1e9);
  return 0;
}
