// The v3 preamble codec (preamble.hpp): error bounds, exact reproduction of the encoder's
// reconstruction, golden bytes and the checks on untrusted payloads.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <span>
#include <utility>
#include <vector>

#include "fapstream/common/builtin_face.hpp"
#include "fapstream/common/error.hpp"
#include "fapstream/protocol/crc32.hpp"
#include "fapstream/protocol/messages.hpp"
#include "fapstream/protocol/preamble.hpp"
#include "test_util.hpp"

namespace fapstream {
namespace {

using B = std::vector<std::uint8_t>;

std::string error_of(auto&& f) {
  try {
    f();
  } catch (const Error& e) {
    return e.what();
  }
  return "(no error)";
}

// Flips one byte in every `stride` of the Fat payload's coded part (from byte 8) and decodes
// each: an Error or a valid FAT, never a crash. Returns {errors, flips}.
std::pair<std::size_t, std::size_t> decode_flipped(const B& fat, std::uint32_t nv,
                                                   std::span<const Triangle> triangles,
                                                   std::size_t stride) {
  std::size_t errors = 0, flips = 0;
  for (std::size_t i = 8; i < fat.size(); i += stride, ++flips) {
    B bad = fat;
    bad[i] ^= 0x5A;
    try {
      const Fat f = decode_fat_message(bad, nv, triangles);
      validate_fat(f, nv, "flipped");
    } catch (const Error&) {
      ++errors;
    }
  }
  return {errors, flips};
}

void expect_same_fat(const Fat& a, const Fat& b) {
  ASSERT_EQ(a.tables.size(), b.tables.size());
  for (std::size_t t = 0; t < a.tables.size(); ++t) {
    const FatTable &x = a.tables[t], &y = b.tables[t];
    ASSERT_EQ(x.fap, y.fap);
    ASSERT_EQ(x.meshes.size(), y.meshes.size()) << "FAP " << x.fap;
    for (std::size_t e = 0; e < x.meshes.size(); ++e) {
      EXPECT_EQ(x.meshes[e].borders, y.meshes[e].borders);
      EXPECT_EQ(x.meshes[e].vertices, y.meshes[e].vertices);
      EXPECT_EQ(x.meshes[e].displacements, y.meshes[e].displacements);  // bit for bit
    }
    ASSERT_EQ(x.rigids.size(), y.rigids.size());
    for (std::size_t e = 0; e < x.rigids.size(); ++e) {
      EXPECT_EQ(x.rigids[e].first_vertex, y.rigids[e].first_vertex);
      EXPECT_EQ(x.rigids[e].pivot, y.rigids[e].pivot);
      EXPECT_EQ(x.rigids[e].axis, y.rigids[e].axis);
      EXPECT_EQ(x.rigids[e].angle_per_unit, y.rigids[e].angle_per_unit);
    }
  }
}

TEST(Preamble, ModelWithinHalfAStepAndExactOnItsReconstruction) {
  const FaceModel m = make_builtin_face(3000).model;
  const PreambleQuant q;
  const B p = encode_model(m.mesh, m.fapu.ES0, q);
  const Mesh d = decode_model(p);
  ASSERT_EQ(d.positions.size(), m.mesh.positions.size());
  EXPECT_EQ(d.triangles, m.mesh.triangles);
  ASSERT_EQ(d.submeshes.size(), m.mesh.submeshes.size());
  for (std::size_t s = 0; s < d.submeshes.size(); ++s) {
    EXPECT_EQ(d.submeshes[s].name, m.mesh.submeshes[s].name);
    EXPECT_EQ(d.submeshes[s].first_vertex, m.mesh.submeshes[s].first_vertex);
    EXPECT_EQ(d.submeshes[s].triangle_count, m.mesh.submeshes[s].triangle_count);
  }
  // Rounding to the grid: at most half a step per coordinate (plus float rounding, 0.3% of
  // half a step at 5e-5 ES0).
  const double half = 0.5 * q.position_step_es0 * m.fapu.ES0 * (1 + 1e-2);
  double worst = 0;
  for (std::size_t v = 0; v < d.positions.size(); ++v)
    for (int k = 0; k < 3; ++k)
      worst = std::max(worst, double(std::abs(d.positions[v][k] - m.mesh.positions[v][k])));
  EXPECT_LE(worst, half);
  EXPECT_GT(worst, 0.3 * half);  // it really is quantised
  // The decoder reproduces what the encoder reconstructed, and re-sending changes nothing.
  EXPECT_EQ(decode_model(encode_model(d, m.fapu.ES0, q)).positions, d.positions);
  EXPECT_EQ(encode_model(d, m.fapu.ES0, q), p);
  // Much smaller than the 12 bytes per position + 12 per triangle of protocol 2's raw bytes.
  EXPECT_LT(p.size(), (m.mesh.positions.size() * 12 + m.mesh.triangles.size() * 12) / 3);
}

TEST(Preamble, FatWithinTheBoundAndExactOnItsReconstruction) {
  // 20k vertices: enough rows near the prune bound that a prune test on the exact offsets
  // (not the grid values) made re-coding drop more rows.
  const FaceModel m = make_builtin_face(20000).model;
  const PreambleQuant q;
  const auto nv = static_cast<std::uint32_t>(m.mesh.positions.size());
  const B p = encode_fat_message(m.fat, nv, m.mesh.triangles, m.fapu, q);
  const Fat d = decode_fat_message(p, nv, m.mesh.triangles);
  // Every kept vertex's offset at every border within half a grid step per axis; dropped
  // vertices moved by less than the prune bound (plus half a step) at every border.
  const double step = q.fat_step_es0 * m.fapu.ES0;
  double worst_kept = 0, worst_dropped = 0;
  std::size_t kept = 0, all = 0;
  for (const FatTable& t : m.fat.tables) {
    const FatTable* u = d.find(t.fap);
    const double unit = m.fapu.unit_of_fap(t.fap);
    for (std::size_t e = 0; e < t.meshes.size(); ++e) {
      const FatMeshEntry& a = t.meshes[e];
      for (std::size_t i = 0; i < a.vertices.size(); ++i) {
        ++all;
        // The decoded entry with the same borders holding this vertex, if any.
        const FatMeshEntry* b = nullptr;
        std::size_t j = 0;
        static const std::vector<FatMeshEntry> none;
        for (const FatMeshEntry& c : u ? u->meshes : none) {
          if (c.borders != a.borders) continue;
          auto it = std::find(c.vertices.begin(), c.vertices.end(), a.vertices[i]);
          if (it != c.vertices.end()) {
            b = &c;
            j = static_cast<std::size_t>(it - c.vertices.begin());
            break;
          }
        }
        for (std::int32_t border : a.borders) {
          const glm::vec3 x = fat_eval(a, i, float(border), unit);
          if (b) {
            const glm::vec3 y = fat_eval(*b, j, float(border), unit);
            for (int k = 0; k < 3; ++k)
              worst_kept = std::max(worst_kept, double(std::abs(x[k] - y[k])));
          } else {
            worst_dropped = std::max(worst_dropped, double(glm::length(x)));
          }
        }
        kept += b ? 1 : 0;
      }
    }
  }
  EXPECT_LE(worst_kept, 0.5 * step * 1.01);
  // The prune test is on grid values: a dropped vertex's true offset is below the bound plus
  // the rounding of its grid vector (half a step per axis).
  EXPECT_LT(worst_dropped, (q.fat_prune_es0 * m.fapu.ES0 + 0.5 * std::sqrt(3.0) * step) * 1.01);
  EXPECT_GT(worst_dropped, 0.5 * q.fat_prune_es0 * m.fapu.ES0);  // some rows were pruned
  EXPECT_GT(kept, all / 10);
  // Exactness: the decoder's FAT is the encoder's reconstruction, and re-coding it is stable.
  FaceModel r = m;
  r.fat = d;
  const FaceModel rr = reconstruct_preamble(r, q);
  expect_same_fat(rr.fat, d);
  EXPECT_EQ(encode_fat_message(d, nv, m.mesh.triangles, m.fapu, q), p);
  expect_same_fat(reconstruct_preamble(m, q).fat, d);
}

TEST(Preamble, GoldenBytesOfTheSmallModel) {
  const FaceModel m = testing_util::small_model();
  const B model = encode_model(m.mesh, m.fapu.ES0);
  const B fat = encode_fat_message(m.fat, 72, m.mesh.triangles, m.fapu);
  // Golden: any change to the coder or the layout shows here (and needs a protocol bump).
  EXPECT_EQ(model.size(), 226u);
  EXPECT_EQ(crc32_of(model), 2593013983u);
  EXPECT_EQ(fat.size(), 71u);
  EXPECT_EQ(crc32_of(fat), 1949344658u);  // protocol 5: + the basis count (0)
  // Header of the Fat payload: u32 vertex count 72, u32 two tables.
  EXPECT_EQ(B(fat.begin(), fat.begin() + 8), (B{72, 0, 0, 0, 2, 0, 0, 0}));
  const Fat d = decode_fat_message(fat, 72, m.mesh.triangles);
  ASSERT_EQ(d.tables.size(), 2u);
  EXPECT_EQ(d.tables[0].meshes[0].vertices, (std::vector<std::uint32_t>{1, 2, 3}));
  EXPECT_EQ(d.tables[1].rigids[0].pivot, glm::vec3(1.25f, 0.25f, 0.25f));  // rigid: exact
  // ES0 0.5, step 6.5e-5: vertex 3's x offset 0.25 x (1000 x MNS0/1024) rounds to the grid.
  const double off = 0.25 * 1000 * 0.3 / 1024;
  EXPECT_NEAR(fat_eval(d.tables[0].meshes[0], 2, 1000.f, 0.3 / 1024).x, off, 0.5e-4);
  // The model has another vertex count.
  EXPECT_THROW(decode_fat_message(fat, 73, m.mesh.triangles), Error);
}

TEST(Preamble, FatPredictionUsesTheModelsTriangles) {
  // The offsets are predicted over the mesh and from earlier columns: with the triangles the
  // FAT of a real face codes smaller, and decoding needs the same triangles the encoder had
  // (other triangles give another, still valid, FAT or an Error, never a crash).
  const FaceModel m = make_builtin_face(3000).model;
  const auto nv = static_cast<std::uint32_t>(m.mesh.positions.size());
  const B with = encode_fat_message(m.fat, nv, m.mesh.triangles, m.fapu);
  const B without = encode_fat_message(m.fat, nv, {}, m.fapu);
  EXPECT_LT(with.size(), without.size());
  expect_same_fat(decode_fat_message(without, nv, {}),
                  decode_fat_message(with, nv, m.mesh.triangles));
  std::vector<Triangle> other = m.mesh.triangles;
  std::reverse(other.begin(), other.end());
  for (Triangle& t : other) t = {t[0], t[1], (t[2] + 1) % nv};
  try {
    const Fat f = decode_fat_message(with, nv, other);
    validate_fat(f, nv, "other triangles");
  } catch (const Error&) {
  }
  // Corners beyond the vertex count are ignored, not read.
  other.push_back({nv + 5, 0, 1});
  EXPECT_NO_THROW(decode_fat_message(encode_fat_message(m.fat, nv, other, m.fapu), nv, other));
}

TEST(Preamble, RejectsMalformedPayloadsNamingTheOffset) {
  const FaceModel m = make_builtin_face(2000).model;
  const auto nv = static_cast<std::uint32_t>(m.mesh.positions.size());
  const B model = encode_model(m.mesh, m.fapu.ES0);
  const B fat = encode_fat_message(m.fat, nv, m.mesh.triangles, m.fapu);
  // Every truncation and a trailing byte: an Error, never a crash.
  for (const B* p : {&model, &fat}) {
    for (std::size_t n = 0; n < p->size(); n += 1 + p->size() / 300) {
      const B cut(p->begin(), p->begin() + std::ptrdiff_t(n));
      if (p == &model)
        EXPECT_THROW(decode_model(cut), Error) << n;
      else
        EXPECT_THROW(decode_fat_message(cut, nv, m.mesh.triangles), Error) << n;
    }
    B more = *p;
    more.push_back(0);
    const std::string e = p == &model
                              ? error_of([&] { decode_model(more); })
                              : error_of([&] { decode_fat_message(more, nv, m.mesh.triangles); });
    EXPECT_NE(e.find("offset"), std::string::npos) << e;
  }
  // A model stating 16 Mi vertices in 20 coded bytes is refused before allocating.
  B huge = {0, 0, 0, 1, 0, 0, 0, 0, 0, 0, 0, 0};  // V = 2^24, T = 0, S = 0
  for (float f : {1.f, 0.f, 0.f, 0.f}) {
    std::uint32_t u;
    std::memcpy(&u, &f, 4);
    for (int k = 0; k < 4; ++k) huge.push_back(static_cast<std::uint8_t>(u >> (8 * k)));
  }
  huge.resize(huge.size() + 20, 0);
  const std::string e = error_of([&] { decode_model(huge); });
  EXPECT_NE(e.find("Model: offset 0: 16777216 vertices and 0 triangles cannot fit in 20 coded"),
            std::string::npos)
      << e;
  // A Fat stating 16 Mi vertices in 20 coded bytes, decoded without the Model's count, is
  // refused before the per-vertex arrays are allocated.
  B big = {0, 0, 0, 1, 0, 0, 0, 0};  // V = 2^24, 0 tables
  big.resize(big.size() + 20, 0);
  const std::string ef = error_of([&] { decode_fat_message(big, 0, {}); });
  EXPECT_NE(ef.find("Fat: offset 0: FAT for 16777216 vertices cannot fit in 20 coded bytes"),
            std::string::npos)
      << ef;
  // Flipped bytes anywhere in the coded part: an Error or a valid FAT, never a crash.
  decode_flipped(fat, nv, m.mesh.triangles, 1 + fat.size() / 200);
}

// A basis for a model without morph targets: per table, its first entry's offsets at the top
// border (model units), vertices ascending. The FAT's top columns are then in its span.
std::vector<MorphTarget> targets_from_fat(const FaceModel& m) {
  std::vector<MorphTarget> out;
  for (const FatTable& t : m.fat.tables) {
    if (t.meshes.empty()) continue;
    const FatMeshEntry& e = t.meshes[0];
    const double unit = m.fapu.unit_of_fap(t.fap);
    std::vector<std::size_t> idx(e.vertices.size());
    for (std::size_t i = 0; i < idx.size(); ++i) idx[i] = i;
    std::sort(idx.begin(), idx.end(),
              [&](std::size_t a, std::size_t b) { return e.vertices[a] < e.vertices[b]; });
    MorphTarget mt;
    for (std::size_t i : idx) {
      mt.vertices.push_back(e.vertices[i]);
      mt.offsets.push_back(fat_eval(e, i, float(e.borders.back()), unit));
    }
    out.push_back(std::move(mt));
  }
  return out;
}

TEST(Preamble, FatWithABasisDecodesToTheSameFatAndToItsReconstruction) {
  FaceModel m = make_builtin_face(3000).model;
  m.targets = targets_from_fat(m);
  ASSERT_GT(m.targets.size(), 10u);
  const PreambleQuant q;
  const auto nv = static_cast<std::uint32_t>(m.mesh.positions.size());
  const B with = encode_fat_message(m.fat, nv, m.mesh.triangles, m.fapu, q, m.targets);
  const B without = encode_fat_message(m.fat, nv, m.mesh.triangles, m.fapu, q);
  EXPECT_NE(with, without);  // the basis is in the payload...
  const Fat d = decode_fat_message(with, nv, m.mesh.triangles);
  // ... and changes the bytes only: the same FAT bit for bit, which is the reconstruction the
  // encoder serves (code_preamble codes with the model's targets).
  expect_same_fat(d, decode_fat_message(without, nv, m.mesh.triangles));
  // code_preamble codes both and keeps the smaller (the basis count in the payload says which).
  const CodedPreamble c = code_preamble(m, q);
  EXPECT_EQ(c.fat_payload, with.size() <= without.size() ? with : without);
  expect_same_fat(c.model.fat, d);
  EXPECT_EQ(c.model.targets.size(), m.targets.size());
  // Idempotent: re-coding the reconstruction (with the same basis) returns the same bytes.
  EXPECT_EQ(code_preamble(c.model, q).fat_payload, c.fat_payload);
  EXPECT_EQ(encode_fat_message(c.model.fat, nv, m.mesh.triangles, m.fapu, q, m.targets), with);
  // The top columns are the basis: what they cost moves into the basis, whose fields are
  // coded once (the payload with them is not more than 50% larger than without).
  EXPECT_LT(with.size(), without.size() * 3 / 2);
  // A target the encoder cannot send: named.
  FaceModel bad = m;
  bad.targets[3].vertices.back() = nv;
  EXPECT_NE(error_of([&] { code_preamble(bad, q); }).find("Fat: morph target 3: vertex"),
            std::string::npos);
  bad = m;
  bad.targets[1].offsets.pop_back();
  EXPECT_NE(error_of([&] { code_preamble(bad, q); }).find("Fat: morph target 1: "),
            std::string::npos);
}

TEST(Preamble, RejectsMalformedBasisPayloads) {
  FaceModel m = make_builtin_face(2000).model;
  m.targets = targets_from_fat(m);
  const auto nv = static_cast<std::uint32_t>(m.mesh.positions.size());
  const B fat = encode_fat_message(m.fat, nv, m.mesh.triangles, m.fapu, {}, m.targets);
  // Every truncation: an Error naming an offset, never a crash.
  for (std::size_t n = 0; n < fat.size(); n += 1 + fat.size() / 300) {
    const B cut(fat.begin(), fat.begin() + std::ptrdiff_t(n));
    const std::string e = error_of([&] { decode_fat_message(cut, nv, m.mesh.triangles); });
    EXPECT_NE(e.find("offset"), std::string::npos) << n << ": " << e;
  }
  // Flipped bytes anywhere in the coded part (the basis comes first): an Error or a valid FAT.
  const auto [errors, flips] = decode_flipped(fat, nv, m.mesh.triangles, 1 + fat.size() / 400);
  EXPECT_GT(errors, flips / 2);
  // A payload stating 1024 targets of 2000 vertices in a few bytes is refused before it
  // allocates them (the decision budget), naming what did not fit.
  B huge = {208, 7, 0, 0, 0, 0, 0, 0};  // V = 2000, 0 tables; then 24 bytes of 0xFF
  huge.resize(huge.size() + 24, 0xFF);
  const std::string e = error_of([&] { decode_fat_message(huge, nv, m.mesh.triangles); });
  EXPECT_NE(e.find("Fat: offset "), std::string::npos) << e;
}

}  // namespace
}  // namespace fapstream
