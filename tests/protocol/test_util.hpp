// Shared helpers of the protocol tests: a small face model and synthetic FAP sequences.
#pragma once
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

#include "fapstream/common/face_model.hpp"
#include "fapstream/common/fap_frame.hpp"

namespace fapstream::testing_util {

// Deterministic 64-bit LCG (tests must not depend on the library's RNG).
struct Lcg {
  std::uint64_t s;
  explicit Lcg(std::uint64_t seed) : s(seed * 6364136223846793005ull + 1442695040888963407ull) {}
  std::uint32_t next() {
    s = s * 6364136223846793005ull + 1442695040888963407ull;
    return static_cast<std::uint32_t>(s >> 33);
  }
  double uniform() { return next() / 2147483648.0; }  // [0, 1)
};

// A 2-sub-mesh grid "face" with a few FDPs and a one-entry FAT, valid for validate_face_model.
inline FaceModel small_model() {
  FaceModel m;
  const int n = 6;
  for (int part = 0; part < 2; ++part) {
    const auto first_v = static_cast<std::uint32_t>(m.mesh.positions.size());
    const auto first_t = static_cast<std::uint32_t>(m.mesh.triangles.size());
    for (int y = 0; y < n; ++y)
      for (int x = 0; x < n; ++x)
        m.mesh.positions.push_back({x * 0.1f + part, y * 0.1f, 0.25f * part});
    for (int y = 0; y + 1 < n; ++y)
      for (int x = 0; x + 1 < n; ++x) {
        const std::uint32_t a = first_v + y * n + x;
        m.mesh.triangles.push_back({a, a + 1, a + n});
        m.mesh.triangles.push_back({a + 1, a + n + 1, a + n});
      }
    m.mesh.submeshes.push_back({part == 0 ? "skin" : "left_eye", first_v,
                                static_cast<std::uint32_t>(n * n), first_t,
                                static_cast<std::uint32_t>(m.mesh.triangles.size() - first_t)});
  }
  m.fdps.points = {{FdpId{2, 1}, 3}, {FdpId{7, 1}, 20}, {FdpId{3, 5}, 40}};
  m.fapu = {0.5, 0.1, 0.4, 0.3, 0.6};
  FatTable& t = m.fat.get_or_add(3);
  FatMeshEntry e;
  e.borders = {0, 1000};
  e.vertices = {1, 2, 3};
  e.displacements = {{0, -1, 0}, {0, -0.5f, 0}, {0.25f, -1, 0}};
  t.meshes.push_back(e);
  FatTable& r = m.fat.get_or_add(23);
  r.rigids.push_back({36, 36, {1.25f, 0.25f, 0.25f}, {0, 1, 0}, 1.f});
  return m;
}

// Smooth synthetic performance over FAPs 3..68 (some missing) with noise, occasional jumps
// beyond the coder ranges, FAPs that drop out of some frames, and FAP 1/2 fields.
inline FapSequence synthetic_sequence(int frames = 250, std::uint64_t seed = 7) {
  Lcg rng(seed);
  FapSequence seq;
  seq.name = "synthetic";
  seq.fps = 25;
  for (int k = 0; k < frames; ++k) {
    FapFrame f;
    const double t = k / 25.0;
    for (int fap = 3; fap <= 68; ++fap) {
      if (fap % 11 == 0) continue;               // never present
      if (fap % 7 == 0 && k % 9 == 4) continue;  // drops out now and then
      const double amp = fap >= 48 && fap <= 50 ? 20000 : (fap == 23 || fap == 24 ? 30000 : 300);
      double v = amp * std::sin(t * (0.7 + 0.13 * fap) + fap) + (rng.uniform() - 0.5) * 6;
      if (k == 77 && fap == 5) v = 1e6;  // far outside the intra/inter ranges: clamped
      if (k == 78 && fap == 5) v = -1e6;
      f.set(fap, static_cast<float>(v));
    }
    f.mask.set(0);
    f.viseme = {static_cast<std::uint8_t>(k % 15), static_cast<std::uint8_t>((k / 3) % 15),
                static_cast<std::uint8_t>((k * 5) % 64), static_cast<std::uint8_t>(k % 2)};
    if (k % 5 != 0) {
      f.mask.set(1);
      f.expression = {
          static_cast<std::uint8_t>((k / 10) % 7), static_cast<std::uint8_t>(k % 64), 3, 40, 0, 1};
    }
    seq.frames.push_back(f);
  }
  return seq;
}

// The repository's data/ folder (data/README.md).
inline std::string data_dir() { return FAPSTREAM_DATA_DIR; }
inline bool have_xface() { return std::filesystem::exists(data_dir() + "/xface/Faps/anger.fap"); }
inline std::vector<std::string> xface_clips() {
  std::vector<std::string> out;
  for (const auto& e : std::filesystem::directory_iterator(data_dir() + "/xface/Faps"))
    if (e.path().extension() == ".fap") out.push_back(e.path().string());
  std::sort(out.begin(), out.end());
  return out;
}

}  // namespace fapstream::testing_util
