#include "fapstream/protocol/preamble.hpp"

#include <algorithm>
#include <array>
#include <bit>
#include <cmath>
#include <cstring>
#include <limits>
#include <memory>
#include <string>

#include "fapstream/common/error.hpp"
#include "fapstream/protocol/byte_io.hpp"
#include "fapstream/protocol/wire.hpp"
#include "range_coder.hpp"

namespace fapstream {
namespace {

using Bytes = std::vector<std::uint8_t>;

static_assert(kPreambleMaxDecisionsPerByte == rc::kMaxDecisionsPerByte);
constexpr std::uint32_t kMaxFatBorders = 1024;  // per mesh entry (the analysis uses <= 16)
constexpr std::int32_t kMaxGrid = 1 << 24;      // grid coordinates are 0..2^24

[[noreturn]] void fail(std::string_view source, std::size_t offset, const std::string& why) {
  fail_at_offset(source, offset, why);
}

void check_step(double es0, double step_es0, const char* what) {
  if (!std::isfinite(es0) || es0 <= 0)
    throw Error(std::string(what) + ": ES0 " + std::to_string(es0) + " is not finite and > 0");
  if (!std::isfinite(step_es0) || step_es0 <= 0)
    throw Error(std::string(what) + ": grid step " + std::to_string(step_es0) +
                " ES0 is not finite and > 0");
}

std::uint32_t float_bits(float f) {
  std::uint32_t u;
  std::memcpy(&u, &f, 4);
  return u;
}
float bits_float(std::uint32_t u) {
  float f;
  std::memcpy(&f, &u, 4);
  return f;
}

// The coded part of a payload starts after a small raw header; decoder errors name the
// absolute payload offset of the coder's read position.
struct CodedReader {
  rc::Decoder d;
  std::size_t base;
  std::string source;
  std::size_t offset() const { return base + std::min(d.position(), d.size()); }
  [[noreturn]] void fail(const std::string& why) const { fapstream::fail(source, offset(), why); }
  void check_overrun(const char* what) const {
    if (d.overrun()) fail(std::string("coded data ends inside ") + what + " (truncated?)");
  }
  std::uint32_t uint(rc::UInt& m, std::uint32_t max, const char* what) {
    std::uint32_t v = 0;
    if (!m.get(d, v) || v > max) fail(std::string(what) + " exceeds " + std::to_string(max));
    return v;
  }
  std::int32_t sint(rc::SInt& m, const char* what) {
    std::int32_t v = 0;
    if (!m.get(d, v)) fail(std::string(what) + " exceeds 2^30 in magnitude");
    return v;
  }
  void expect_end() const {
    if (d.position() != d.size())
      fail(d.position() > d.size()
               ? std::string("coded data is truncated")
               : std::to_string(d.size() - d.position()) + " trailing bytes after the coded data");
  }
};

// ---------------- Model ----------------

// Vertex predictor of the mesh codec, on grid coordinates, computed identically on both sides
// from the triangles (sent first) and the vertices already coded (index < v): the
// parallelogram of a coded triangle across an edge of a triangle of v, else that edge's
// midpoint, else the previous vertex.
class VertexPredictor {
 public:
  VertexPredictor(std::span<const Triangle> tris, std::size_t nv) : tris_(tris) {
    start_.assign(nv + 1, 0);
    for (const Triangle& t : tris)
      for (std::uint32_t c : t) ++start_[c + 1];
    for (std::size_t i = 0; i < nv; ++i) start_[i + 1] += start_[i];
    list_.resize(start_[nv]);
    std::vector<std::uint32_t> fill(start_.begin(), start_.end() - 1);
    for (std::uint32_t t = 0; t < tris.size(); ++t)
      for (std::uint32_t c : tris[t]) list_[fill[c]++] = t;
  }
  // Returns the predictor kind (0 previous, 1 midpoint, 2 parallelogram) and fills `pred`.
  int predict(std::uint32_t v, std::span<const std::array<std::int32_t, 3>> q,
              std::array<std::int32_t, 3>& pred) const {
    int kind = 0;
    for (std::uint32_t i = start_[v]; i < start_[v + 1]; ++i) {
      const Triangle& t = tris_[list_[i]];
      std::uint32_t a = 0, b = 0;
      if (!others(t, v, a, b) || a >= v || b >= v) continue;
      // A triangle (a, b, c) with c coded: the parallelogram a + b - c.
      for (std::uint32_t j = start_[a]; j < start_[a + 1]; ++j) {
        const Triangle& u = tris_[list_[j]];
        std::uint32_t x = 0, y = 0;
        if (!others(u, a, x, y)) continue;
        const std::uint32_t c = x == b ? y : (y == b ? x : v);
        if (c >= v) continue;
        for (int k = 0; k < 3; ++k) pred[k] = q[a][k] + q[b][k] - q[c][k];
        return 2;
      }
      if (kind == 0) {
        for (int k = 0; k < 3; ++k) pred[k] = (q[a][k] + q[b][k]) / 2;
        kind = 1;
      }
    }
    if (kind == 0) {
      if (v == 0) {
        pred = {0, 0, 0};
      } else {
        pred = q[v - 1];
      }
    }
    return kind;
  }

 private:
  // The two corners of t other than v (false when v is not a corner or t is degenerate).
  static bool others(const Triangle& t, std::uint32_t v, std::uint32_t& a, std::uint32_t& b) {
    if (t[0] == v) {
      a = t[1], b = t[2];
    } else if (t[1] == v) {
      a = t[2], b = t[0];
    } else if (t[2] == v) {
      a = t[0], b = t[1];
    } else {
      return false;
    }
    return a != v && b != v && a != b;
  }
  std::span<const Triangle> tris_;
  std::vector<std::uint32_t> start_, list_;
};

struct ModelContexts {
  rc::SInt corner[3];
  rc::SInt pos[3][3];  // [predictor kind][axis]
};

}  // namespace

// Raw header: u32 V, u32 T, u32 S, S x sub-mesh record, f32 step, 3 x f32 origin; then the
// range-coded triangles (corner 0 minus the previous triangle's corner 0, corners 1 and 2
// minus corner 0) and grid positions (minus their prediction).
Bytes encode_model(const Mesh& mesh, double es0, const PreambleQuant& q) {
  validate_mesh(mesh, "Model");
  check_step(es0, q.position_step_es0, "Model");
  if (mesh.positions.size() > kMaxVertices || mesh.triangles.size() > kMaxTriangles ||
      mesh.submeshes.size() > kMaxSubMeshes) {
    throw Error("Model: mesh exceeds the protocol limits (vertices, triangles or sub-meshes)");
  }
  const std::size_t nv = mesh.positions.size();
  glm::vec3 lo(0.f), hi(0.f);
  if (nv > 0) lo = hi = mesh.positions[0];
  for (const glm::vec3& p : mesh.positions) {
    if (!std::isfinite(p.x) || !std::isfinite(p.y) || !std::isfinite(p.z))
      throw Error("Model: vertex position is not finite");
    lo = glm::min(lo, p);
    hi = glm::max(hi, p);
  }
  // The grid step from the bound, coarsened only when the mesh would need more than 2^24
  // steps across (a float's precision).
  double step = q.position_step_es0 * es0;
  const double span = std::max({double(hi.x - lo.x), double(hi.y - lo.y), double(hi.z - lo.z)});
  if (span / step > kMaxGrid - 1) step = span / (kMaxGrid - 1);
  const float fstep = static_cast<float>(step);

  Bytes out;
  ByteWriter w(out);
  w.u32(static_cast<std::uint32_t>(nv));
  w.u32(static_cast<std::uint32_t>(mesh.triangles.size()));
  w.u32(static_cast<std::uint32_t>(mesh.submeshes.size()));
  for (const SubMesh& s : mesh.submeshes) {
    w.str16(s.name, kMaxSubMeshNameBytes);
    w.u32(s.first_vertex);
    w.u32(s.vertex_count);
    w.u32(s.first_triangle);
    w.u32(s.triangle_count);
  }
  w.f32(fstep);
  w.f32(lo.x);
  w.f32(lo.y);
  w.f32(lo.z);

  std::vector<std::array<std::int32_t, 3>> grid(nv);
  for (std::size_t v = 0; v < nv; ++v)
    for (int k = 0; k < 3; ++k) {
      const double g = std::nearbyint((double(mesh.positions[v][k]) - double(lo[k])) / fstep);
      grid[v][k] = static_cast<std::int32_t>(std::clamp(g, 0.0, double(kMaxGrid)));
    }

  ModelContexts ctx;
  rc::Encoder e(out);
  std::uint32_t prev0 = 0;
  for (const Triangle& t : mesh.triangles) {
    ctx.corner[0].put(e, static_cast<std::int32_t>(t[0] - prev0));
    ctx.corner[1].put(e, static_cast<std::int32_t>(t[1] - t[0]));
    ctx.corner[2].put(e, static_cast<std::int32_t>(t[2] - t[0]));
    prev0 = t[0];
  }
  const VertexPredictor predictor(mesh.triangles, nv);
  for (std::uint32_t v = 0; v < nv; ++v) {
    std::array<std::int32_t, 3> pred{};
    const int kind = predictor.predict(v, grid, pred);
    for (int k = 0; k < 3; ++k) ctx.pos[kind][k].put(e, grid[v][k] - pred[k]);
  }
  e.finish();
  if (out.size() > kMaxModelBytes) throw Error("Model: coded mesh exceeds 256 MiB");
  return out;
}

Mesh decode_model(std::span<const std::uint8_t> payload, std::string_view source) {
  ByteReader r(payload, source);
  const std::uint32_t nv = r.count32(0, kMaxVertices, "vertex");
  const std::uint32_t nt = r.count32(0, kMaxTriangles, "triangle");
  const std::uint32_t ns = r.count32(0, kMaxSubMeshes, "sub-mesh");
  r.need(ns, 18, "sub-mesh");  // smallest sub-mesh record: empty name + 4 x u32
  Mesh mesh;
  mesh.submeshes.resize(ns);
  for (auto& s : mesh.submeshes) {
    s.name = r.str16(kMaxSubMeshNameBytes, "sub-mesh name");
    s.first_vertex = r.u32();
    s.vertex_count = r.u32();
    s.first_triangle = r.u32();
    s.triangle_count = r.u32();
  }
  std::size_t at = r.offset();
  const float step = r.f32();
  if (!std::isfinite(step) || step <= 0) fail(source, at, "grid step is not finite and > 0");
  at = r.offset();
  glm::vec3 origin;
  for (int k = 0; k < 3; ++k) origin[k] = r.f32();
  if (!std::isfinite(origin.x) || !std::isfinite(origin.y) || !std::isfinite(origin.z))
    fail(source, at, "grid origin is not finite");
  const std::size_t base = r.offset();
  const auto coded = r.bytes(r.remaining());
  // Every corner and coordinate costs at least one coded decision: bound the counts by what
  // the coded bytes can carry before allocating.
  const std::uint64_t budget = rc::kMaxDecisionsPerByte * (coded.size() + 8);
  if (3 * (std::uint64_t{nt} + nv) > budget)
    fail(source, 0,
         std::to_string(nv) + " vertices and " + std::to_string(nt) + " triangles cannot fit in " +
             std::to_string(coded.size()) + " coded bytes");
  CodedReader cr{rc::Decoder(coded), base, std::string(source)};
  ModelContexts ctx;
  mesh.triangles.resize(nt);
  std::int64_t prev0 = 0;
  for (Triangle& t : mesh.triangles) {
    const std::int64_t c0 = prev0 + cr.sint(ctx.corner[0], "corner delta");
    const std::int64_t c1 = c0 + cr.sint(ctx.corner[1], "corner delta");
    const std::int64_t c2 = c0 + cr.sint(ctx.corner[2], "corner delta");
    for (std::int64_t c : {c0, c1, c2})
      if (c < 0 || c >= nv)
        cr.fail("triangle corner " + std::to_string(c) + " outside 0.." +
                std::to_string(nv == 0 ? 0 : nv - 1));
    t = {static_cast<std::uint32_t>(c0), static_cast<std::uint32_t>(c1),
         static_cast<std::uint32_t>(c2)};
    prev0 = c0;
    cr.check_overrun("the triangles");
  }
  const VertexPredictor predictor(mesh.triangles, nv);
  std::vector<std::array<std::int32_t, 3>> grid(nv);
  mesh.positions.resize(nv);
  for (std::uint32_t v = 0; v < nv; ++v) {
    std::array<std::int32_t, 3> pred{};
    const int kind = predictor.predict(v, grid, pred);
    for (int k = 0; k < 3; ++k) {
      const std::int64_t g = std::int64_t{pred[k]} + cr.sint(ctx.pos[kind][k], "position");
      if (g < 0 || g > kMaxGrid)
        cr.fail("grid coordinate " + std::to_string(g) + " outside 0..2^24");
      grid[v][k] = static_cast<std::int32_t>(g);
      mesh.positions[v][k] = origin[k] + static_cast<float>(g) * step;
    }
    cr.check_overrun("the positions");
  }
  cr.expect_end();
  validate_mesh(mesh, source);
  return mesh;
}

// ---------------- Fat ----------------

namespace {

// One FAT vertex's grid offsets at every border but the zero one, and how they are coded:
// per border, going outwards from the zero border on each side, the increment over the
// border next to it (toward zero) minus the previous vertex's increment there; contexts by
// side, distance from zero (capped), axis and the previous vertex's increment size.
constexpr int kBuckets = 6;  // context size classes: bit width of the neighbours' mean magnitude
struct FatContexts {
  rc::UInt fap_delta, mesh_count, rigid_count, border_count, vertex_count, vertex_delta;
  rc::SInt border_first;
  rc::UInt border_gap;
  rc::SInt inc[2][3][3][kBuckets];  // [side][min(distance, 3) - 1][axis][bucket of the prediction]
  rc::UInt ref_count, ref_back;
  rc::SInt ref_gain;
  // The basis (the head's morph targets): count, per target its vertex count and gaps, and
  // its grid offsets minus their known neighbours' mean, by axis and that mean's size.
  rc::UInt target_count, target_vertex_count, target_vertex_delta;
  rc::SInt target[3][kBuckets];
};

int bucket(std::int32_t v) {
  const auto m = static_cast<std::uint32_t>(v < 0 ? -std::int64_t{v} : v);
  return std::min(static_cast<int>(std::bit_width(m)), kBuckets - 1);
}

// The order in which a vertex's borders are coded: from the zero border outwards, negative
// side first. Each item: border index, neighbour toward zero, side, distance (capped at 3),
// and for the first border of the positive side, the first negative border `mirror` with the
// ratio of the two borders: a FAT linear across 0 (D equal on both sides, about half of the
// Face Cap rows) has c[k] = c[mirror] x ratio, so that is the prediction there.
struct BorderStep {
  std::size_t k, toward;
  int side, dist;
  bool mirrored = false;
  std::size_t mirror = 0;
  double ratio = 0;
  // The in-row prediction of one axis of a vertex's grid offset at border k, from its offsets
  // at the borders `toward` and (when mirrored) `mirror` (grid units).
  std::int64_t base(std::int32_t at_toward, std::int32_t at_mirror) const {
    std::int64_t b = at_toward;
    if (mirrored) {
      const double m =
          std::clamp(std::nearbyint(double(at_mirror) * ratio), -134217728.0, 134217728.0);
      b += static_cast<std::int64_t>(m);
    }
    return b;
  }
};
std::vector<BorderStep> border_order(std::span<const std::int32_t> borders) {
  std::size_t z = 0;
  while (z < borders.size() && borders[z] != 0) ++z;
  std::vector<BorderStep> order;
  for (std::size_t k = z; k-- > 0;)
    order.push_back({k, k + 1, 0, int(std::min<std::size_t>(z - k, 3))});
  for (std::size_t k = z + 1; k < borders.size(); ++k)
    order.push_back({k, k - 1, 1, int(std::min<std::size_t>(k - z, 3))});
  for (BorderStep& s : order)
    if (s.side == 1 && s.dist == 1 && z >= 1) {
      s.mirrored = true;
      s.mirror = z - 1;
      s.ratio = double(borders[s.k]) / double(borders[z - 1]);
    }
  return order;
}

// The mesh's vertex 1-rings (CSR, each neighbour once), from the Model's triangles: a FAT
// vertex's offsets are predicted from its neighbours', which displacement fields make close.
// Corners >= nv are ignored (the decoder may be given triangles it has not checked).
struct Rings {
  std::vector<std::uint32_t> start, list;
  Rings(std::span<const Triangle> tris, std::size_t nv) {
    start.assign(nv + 1, 0);
    auto ok = [&](const Triangle& t) { return t[0] < nv && t[1] < nv && t[2] < nv; };
    for (const Triangle& t : tris)
      if (ok(t))
        for (std::uint32_t c : t) start[c + 1] += 2;
    for (std::size_t i = 0; i < nv; ++i) start[i + 1] += start[i];
    list.resize(start[nv]);
    std::vector<std::uint32_t> fill(start.begin(), start.end() - 1);
    for (const Triangle& t : tris)
      if (ok(t))
        for (int c = 0; c < 3; ++c) {
          list[fill[t[c]]++] = t[(c + 1) % 3];
          list[fill[t[c]]++] = t[(c + 2) % 3];
        }
    // Sort and deduplicate each ring in place, then compact.
    std::uint32_t out = 0;
    for (std::size_t v = 0; v < nv; ++v) {
      const auto b = list.begin() + start[v], e = list.begin() + start[v + 1];
      std::sort(b, e);
      const auto u = std::unique(b, e);
      const std::uint32_t n = static_cast<std::uint32_t>(u - b);
      std::copy(b, u, list.begin() + out);
      start[v] = out;
      out += n;
    }
    start[nv] = out;
    list.resize(out);
  }
};

// Per mesh entry: each vertex's increments (grid offset minus its in-row base, per border and
// axis) are predicted by the mean increment of its mesh neighbours that are known to the
// decoder: those coded before it in the entry and those not in the entry (0). The entry's
// vertex list is coded before its offsets, so the decoder knows which neighbours are absent.
class NeighbourPredictor {
  // (2x + n) div (2n) for x >= 0, n >= 1: in 32 bits when the operands fit (nearly always:
  // residuals are small), where a division is several times cheaper than in 64 (natively and
  // in WebAssembly); the same quotient either way.
  static std::int64_t round_div(std::int64_t x, std::int64_t n) {
    const std::int64_t num = 2 * x + n, den = 2 * n;
    if (num <= 0xFFFFFFFF && den <= 0xFFFFFFFF)
      return static_cast<std::uint32_t>(num) / static_cast<std::uint32_t>(den);
    return num / den;
  }

 public:
  NeighbourPredictor(const Rings& rings, std::size_t nv) : rings_(rings), slot_(nv, -1) {}
  void begin(std::span<const std::uint32_t> vertices) {
    for (std::size_t i = 0; i < vertices.size(); ++i)
      slot_[vertices[i]] = static_cast<std::int32_t>(i);
    vertices_ = vertices;
  }
  void end() {
    for (std::uint32_t v : vertices_) slot_[v] = -1;
  }
  // Slot of vertex v in the current entry, -1 when absent.
  std::int32_t slot(std::uint32_t v) const { return slot_[v]; }
  // Fills pred[3] for slot i from res (slots x 3, rows < i filled): the neighbours' mean,
  // and act[3]: their mean magnitude (the context: how busy the area is). Fixed width, local
  // sums: no calls in the hot loop (memset was a call per vertex in the WASM build); inlined
  // into the per-column loops, which emcc left calling it.
  [[gnu::always_inline]] void predict(std::size_t i, const std::int32_t* res, std::int32_t* pred,
                                      std::int32_t* act) const {
    const std::uint32_t v = vertices_[i];
    std::int64_t sum[3] = {0, 0, 0}, mag[3] = {0, 0, 0};
    std::int64_t n = 0;
    for (std::uint32_t j = rings_.start[v]; j < rings_.start[v + 1]; ++j) {
      const std::int32_t s = slot_[rings_.list[j]];
      if (s >= static_cast<std::int32_t>(i)) continue;  // not coded yet
      ++n;
      if (s < 0) continue;  // not in the entry: 0
      const std::int32_t* r = res + std::size_t(s) * 3;
      for (int k = 0; k < 3; ++k) {
        sum[k] += r[k];
        mag[k] += r[k] < 0 ? -std::int64_t{r[k]} : r[k];
      }
    }
    for (int k = 0; k < 3; ++k) {
      if (n == 0) {
        pred[k] = act[k] = 0;
        continue;
      }
      // Rounded to nearest, halves away from zero, in integers (identical on both sides).
      const std::int64_t a = sum[k] < 0 ? -sum[k] : sum[k];
      const std::int64_t q = round_div(a, n);
      pred[k] = static_cast<std::int32_t>(sum[k] < 0 ? -q : q);
      act[k] = static_cast<std::int32_t>(round_div(mag[k], n));
    }
  }

 private:
  const Rings& rings_;
  std::vector<std::int32_t> slot_;
  std::span<const std::uint32_t> vertices_;
};

// Cross-column prediction. A column is one border's grid offsets of one mesh entry (the
// entry's vertices x 3); the FAT of a blendshape head is close to low rank (its ~100 columns
// lie within ~1 grid step of a ~60-dimensional span), so a column is predicted by a linear
// combination of at most kMaxRefs earlier columns, gains in 1/2^16, chosen by the encoder.
constexpr std::uint32_t kMaxRefs = 64;
constexpr std::uint32_t kRefWindow = 128;    // the encoder searches the last 128 columns
constexpr std::uint32_t kMaxTargets = 1024;  // basis fields in one Fat payload
// The basis is on a grid 2^kBasisShift times finer than the FAT's (basis_step). A FAT built
// from targets already on that grid (the encoder's shapes FAT) is predicted exactly up to the
// gains' rounding, whatever the shift; a finer grid only helps FATs built from other targets,
// and costs ~1 bit per coordinate per step of the shift (docs/codec.md, protocol 5).
constexpr int kBasisShift = 0;
constexpr std::int32_t kMaxGain = 1 << 24;  // |gain| <= 256: sums stay within int64
constexpr int kGainShift = 16;
// With a basis, a column mixes up to ~50 targets: gains in 1/2^18 (measured on Face Cap: 1/2^16
// 108,365 B of Fat, 1/2^18 107,726, 1/2^22 110,037), |gain| <= 2^30; every column value is then
// within 2^26 (what the encoder's grid allows anyway), so 64 references sum below 2^62.
constexpr std::int64_t kMaxGainBasis = std::int64_t{1} << 30;
constexpr int kGainShiftBasis = 18;
constexpr std::int64_t kMaxValueBasis = 1 << 26;
struct Column {
  // The entry's vertex list (its FatMeshEntry's or the encoder's copy: neither is reallocated
  // while columns are coded) and the grid offsets at the column's border, vertices x 3.
  std::span<const std::uint32_t> vertices;
  std::unique_ptr<std::int32_t[]> values;
};
struct Ref {
  std::uint32_t back;  // 1 = the previous column
  std::int64_t gain;
};

// Adds gain x column, gathered at the current entry's slots, to acc (slots x 3).
void gather_add(const Column& c, std::int64_t gain, const NeighbourPredictor& at,
                std::int64_t* acc) {
  const auto& vs = c.vertices;
  for (std::size_t i = 0; i < vs.size(); ++i) {
    const std::int32_t s = at.slot(vs[i]);
    if (s < 0) continue;
    for (int a = 0; a < 3; ++a) acc[std::size_t(s) * 3 + a] += gain * c.values[i * 3 + a];
  }
}
// The prediction of slot i, axis a from the accumulated gains, rounded (floor of x + 1/2).
std::int32_t cross_pred(std::int64_t acc, int shift) {
  return static_cast<std::int32_t>((acc + (std::int64_t{1} << (shift - 1))) >> shift);
}

// Encoder only: greedy orthogonal matching pursuit of `target` (slots x 3) over the basis
// (the first `nbasis` columns, always searched: every FAT column of a blendshape head mixes
// them) and the last kRefWindow columns after it, adding references while the residual energy
// falls enough to pay for one.
std::vector<Ref> choose_refs(const std::vector<Column>& cols, std::size_t nbasis,
                             const NeighbourPredictor& at, std::size_t slots,
                             std::span<const std::int32_t> target) {
  const std::size_t n = slots * 3;
  const std::size_t first =
      std::max(nbasis, cols.size() > kRefWindow ? cols.size() - kRefWindow : 0);
  std::vector<std::vector<double>> cand;
  std::vector<std::size_t> idx;
  std::vector<std::int64_t> tmp(n);
  // With a basis only the basis: an earlier FAT column is a rounded combination of it, and
  // referencing one adds its rounding to the prediction (measured: 217,488 B of Fat payload
  // with the FAT's columns searched too, 136,539 without, Face Cap).
  const std::size_t end = nbasis > 0 ? nbasis : cols.size();
  for (std::size_t c = 0; c < end; ++c) {
    if (c >= nbasis && c < first) continue;
    std::fill(tmp.begin(), tmp.end(), 0);
    gather_add(cols[c], 1, at, tmp.data());
    double e = 0;
    for (std::int64_t x : tmp) e += double(x) * double(x);
    if (e == 0) continue;
    cand.emplace_back(tmp.begin(), tmp.end());
    idx.push_back(c);
  }
  // The pursuit works on inner products only: cand.t, cand.cand for the selected columns
  // (one row of n-products per selection), so that a selection of up to kMaxRefs over the
  // basis and the window costs O(candidates x n) per step, not a refit over n per candidate.
  const std::size_t nc = cand.size();
  std::vector<double> ct(nc, 0), ee(nc, 0);
  double energy = 0;
  for (std::size_t i = 0; i < n; ++i) energy += double(target[i]) * double(target[i]);
  const double energy0 = energy;
  for (std::size_t k = 0; k < nc; ++k)
    for (std::size_t i = 0; i < n; ++i) {
      ct[k] += cand[k][i] * double(target[i]);
      ee[k] += cand[k][i] * cand[k][i];
    }
  std::vector<std::size_t> sel;
  std::vector<std::vector<double>> gsel;  // per selected p: cand_k . cand_p for every k
  std::vector<double> x;
  while (sel.size() < kMaxRefs && nc > 0) {
    std::size_t best = nc;
    double best_score = 0;
    for (std::size_t k = 0; k < nc; ++k) {
      if (std::find(sel.begin(), sel.end(), k) != sel.end()) continue;
      double d = ct[k];  // cand_k . residual
      for (std::size_t p = 0; p < sel.size(); ++p) d -= x[p] * gsel[p][k];
      const double score = d * d / ee[k];
      if (score > best_score) best_score = score, best = k;
    }
    if (best == nc) break;
    std::vector<double> row(nc, 0);
    for (std::size_t k = 0; k < nc; ++k)
      for (std::size_t i = 0; i < n; ++i) row[k] += cand[k][i] * cand[best][i];
    std::vector<std::size_t> s2 = sel;
    s2.push_back(best);
    gsel.push_back(std::move(row));
    const std::size_t m = s2.size();
    // Least squares on the selection (normal equations, Gaussian elimination).
    std::vector<double> a(m * (m + 1), 0);
    for (std::size_t p = 0; p < m; ++p) {
      for (std::size_t q = 0; q < m; ++q) a[p * (m + 1) + q] = gsel[q][s2[p]];
      a[p * (m + 1) + m] = ct[s2[p]];
    }
    bool ok = true;
    for (std::size_t p = 0; p < m && ok; ++p) {
      std::size_t piv = p;
      for (std::size_t q = p + 1; q < m; ++q)
        if (std::abs(a[q * (m + 1) + p]) > std::abs(a[piv * (m + 1) + p])) piv = q;
      if (std::abs(a[piv * (m + 1) + p]) < 1e-9) ok = false;
      if (!ok) break;
      for (std::size_t c = 0; c <= m; ++c) std::swap(a[p * (m + 1) + c], a[piv * (m + 1) + c]);
      for (std::size_t q = 0; q < m; ++q) {
        if (q == p) continue;
        const double f = a[q * (m + 1) + p] / a[p * (m + 1) + p];
        for (std::size_t c = p; c <= m; ++c) a[q * (m + 1) + c] -= f * a[p * (m + 1) + c];
      }
    }
    if (!ok) {
      gsel.pop_back();
      break;
    }
    std::vector<double> x2(m);
    for (std::size_t p = 0; p < m; ++p) x2[p] = a[p * (m + 1) + m] / a[p * (m + 1) + p];
    // Residual energy of the least-squares fit: |t|^2 - x.(C^T t).
    double e2 = energy0;
    for (std::size_t p = 0; p < m; ++p) e2 -= x2[p] * ct[s2[p]];
    e2 = std::max(e2, 0.0);
    // Coding cost ~ n/2 log2(energy): keep the reference when it saves more than ~40 bits.
    if (!(e2 < energy) || 0.5 * double(n) * std::log2((energy + n) / (e2 + n)) < 40) {
      gsel.pop_back();
      break;
    }
    sel = std::move(s2), x = std::move(x2), energy = e2;
  }
  std::vector<Ref> refs;
  for (std::size_t p = 0; p < sel.size(); ++p) {
    const int shift = nbasis > 0 ? kGainShiftBasis : kGainShift;
    const double max = nbasis > 0 ? double(kMaxGainBasis) : double(kMaxGain);
    const double g = std::clamp(std::nearbyint(x[p] * double(std::int64_t{1} << shift)), -max, max);
    if (g == 0) continue;
    refs.push_back(
        {static_cast<std::uint32_t>(cols.size() - idx[sel[p]]), static_cast<std::int64_t>(g)});
  }
  return refs;
}

}  // namespace

double basis_step(double es0, const PreambleQuant& q) {
  return q.fat_step_es0 * es0 / (1 << kBasisShift);
}

// Raw header: u32 vertex count, u32 table count; then range-coded: per table the FAP (minus
// the previous FAP), mesh and rigid entry counts; rigid entries as raw 32-bit fields; per mesh
// entry the border count, borders, one f32 scale per interval, the vertex count, vertices
// (ascending, as gaps) and each vertex's grid offsets. D(m, k) = (c[k+1] - c[k]) x scale[k].
namespace {

Bytes encode_fat_with(const Fat& fat, std::uint32_t vertex_count,
                      std::span<const Triangle> triangles, const FapuValues& fapu,
                      const PreambleQuant& q, std::span<const MorphTarget> targets) {
  validate_fat(fat, vertex_count, "Fat");
  if (targets.size() > kMaxTargets) throw Error("Fat: more than 1024 morph targets");
  check_step(fapu.ES0, q.fat_step_es0, "Fat");
  if (!std::isfinite(q.fat_prune_es0) || q.fat_prune_es0 < 0)
    throw Error("Fat: prune bound is not finite and >= 0");
  const double step = q.fat_step_es0 * fapu.ES0;
  const double prune = q.fat_prune_es0 * fapu.ES0;

  // First quantise and prune, so the table count is known before coding.
  struct Entry {
    const FatMeshEntry* src;
    std::vector<float> scale;
    std::vector<std::uint32_t> vertices;
    std::vector<std::int32_t> grid;  // vertices x borders x 3, zero border included (0)
  };
  struct Table {
    const FatTable* src;
    std::vector<Entry> meshes;
  };
  std::vector<Table> tables;
  for (const FatTable& t : fat.tables) {
    Table out{&t, {}};
    const double unit = fapu.unit_of_fap(t.fap);
    for (const FatMeshEntry& m : t.meshes) {
      if (!(unit > 0)) break;  // a FAP without a unit moves nothing
      if (m.borders.size() > kMaxFatBorders)
        throw Error("Fat: FAP " + std::to_string(t.fap) + " entry has more than 1024 borders");
      if (m.borders.front() < -(1 << 29) || m.borders.back() > (1 << 29))
        throw Error("Fat: FAP " + std::to_string(t.fap) + " border beyond 2^29");
      const std::size_t n = m.intervals(), nb = n + 1;
      Entry e{&m, {}, {}, {}};
      e.scale.resize(n);
      for (std::size_t k = 0; k < n; ++k)
        e.scale[k] = static_cast<float>(step / (unit * (double(m.borders[k + 1]) - m.borders[k])));
      std::size_t z = 0;
      while (m.borders[z] != 0) ++z;
      std::vector<std::int32_t> g(nb * 3);
      for (std::size_t i = 0; i < m.vertices.size(); ++i) {
        // Offsets at the borders, model units: the integral of D from 0 (docs/fat.md).
        std::vector<glm::dvec3> off(nb, glm::dvec3(0));
        for (std::size_t k = z; k < n; ++k)
          off[k + 1] = off[k] + glm::dvec3(m.displacements[i * n + k]) *
                                    (unit * (double(m.borders[k + 1]) - m.borders[k]));
        for (std::size_t k = z; k-- > 0;)
          off[k] = off[k + 1] - glm::dvec3(m.displacements[i * n + k]) *
                                    (unit * (double(m.borders[k + 1]) - m.borders[k]));
        // The prune test is on the grid values, not the exact offsets: re-coding a
        // reconstruction then drops exactly the same vertices (idempotence).
        double largest = 0;
        bool any = false;
        for (std::size_t k = 0; k < nb; ++k) {
          double sq = 0;
          for (int a = 0; a < 3; ++a) {
            const double c = std::nearbyint(off[k][a] / step);
            if (std::abs(c) > double(1 << 26))
              throw Error("Fat: FAP " + std::to_string(t.fap) +
                          " offset too large for the grid step");
            g[k * 3 + a] = static_cast<std::int32_t>(c);
            any = any || c != 0;
            sq += c * c;
          }
          largest = std::max(largest, std::sqrt(sq) * step);
        }
        if (!any || largest < prune) continue;
        e.vertices.push_back(m.vertices[i]);
        e.grid.insert(e.grid.end(), g.begin(), g.end());
      }
      // Ascending vertex order (the vertices are coded as gaps); rows follow their vertex.
      std::vector<std::size_t> idx(e.vertices.size());
      for (std::size_t i = 0; i < idx.size(); ++i) idx[i] = i;
      std::sort(idx.begin(), idx.end(),
                [&](std::size_t a, std::size_t b) { return e.vertices[a] < e.vertices[b]; });
      Entry sorted{&m, e.scale, {}, {}};
      for (std::size_t i : idx) {
        sorted.vertices.push_back(e.vertices[i]);
        sorted.grid.insert(sorted.grid.end(), e.grid.begin() + std::ptrdiff_t(i * nb * 3),
                           e.grid.begin() + std::ptrdiff_t((i + 1) * nb * 3));
      }
      if (!sorted.vertices.empty()) out.meshes.push_back(std::move(sorted));
    }
    if (!out.meshes.empty() || !t.rigids.empty()) tables.push_back(std::move(out));
  }

  // The basis on the FAT's grid (model units / step), vertices rounding to 0 dropped. It is
  // only a predictor: the decoded FAT is the grid values above whatever predicts them.
  struct Field {
    std::vector<std::uint32_t> vertices;
    std::vector<std::int32_t> grid;  // vertices x 3
  };
  std::vector<Field> fields;
  const double bstep = basis_step(fapu.ES0, q);
  for (std::size_t ti = 0; ti < targets.size(); ++ti) {
    const MorphTarget& t = targets[ti];
    const std::string who = "Fat: morph target " + std::to_string(ti);
    if (t.offsets.size() != t.vertices.size())
      throw Error(who + ": " + std::to_string(t.vertices.size()) + " vertices but " +
                  std::to_string(t.offsets.size()) + " offsets");
    Field f;
    for (std::size_t i = 0; i < t.vertices.size(); ++i) {
      if (t.vertices[i] >= vertex_count || (i > 0 && t.vertices[i] <= t.vertices[i - 1]))
        throw Error(who + ": vertex " + std::to_string(t.vertices[i]) +
                    " is not ascending or not below " + std::to_string(vertex_count));
      std::int32_t g[3];
      bool any = false;
      for (int a = 0; a < 3; ++a) {
        const double c = std::nearbyint(double(t.offsets[i][a]) / bstep);
        if (!(std::abs(c) <= double(1 << 26)))
          throw Error(who + ": offset not finite or too large for the grid step");
        g[a] = static_cast<std::int32_t>(c);
        any = any || c != 0;
      }
      if (!any) continue;
      f.vertices.push_back(t.vertices[i]);
      f.grid.insert(f.grid.end(), g, g + 3);
    }
    if (!f.vertices.empty()) fields.push_back(std::move(f));
  }

  Bytes bytes;
  ByteWriter w(bytes);
  w.u32(vertex_count);
  w.u32(static_cast<std::uint32_t>(tables.size()));
  FatContexts ctx;
  const Rings rings(triangles, vertex_count);
  NeighbourPredictor neighbours(rings, vertex_count);
  std::vector<Column> columns;
  rc::Encoder e(bytes);
  ctx.target_count.put(e, static_cast<std::uint32_t>(fields.size()));
  for (const Field& f : fields) {
    ctx.target_vertex_count.put(e, static_cast<std::uint32_t>(f.vertices.size() - 1));
    std::int64_t prev_v = -1;
    for (std::uint32_t v : f.vertices) {
      ctx.target_vertex_delta.put(e, static_cast<std::uint32_t>(v - prev_v - 1));
      prev_v = v;
    }
    neighbours.begin(f.vertices);
    std::int32_t pred[3], act[3];
    for (std::size_t i = 0; i < f.vertices.size(); ++i) {
      neighbours.predict(i, f.grid.data(), pred, act);
      for (int a = 0; a < 3; ++a) ctx.target[a][bucket(act[a])].put(e, f.grid[i * 3 + a] - pred[a]);
    }
    neighbours.end();
    Column col{f.vertices, std::make_unique<std::int32_t[]>(f.grid.size())};
    std::copy(f.grid.begin(), f.grid.end(), col.values.get());
    columns.push_back(std::move(col));
  }
  const std::size_t nbasis = columns.size();
  int prev_fap = 2;
  for (const Table& t : tables) {
    ctx.fap_delta.put(e, static_cast<std::uint32_t>(t.src->fap - prev_fap - 1));
    prev_fap = t.src->fap;
    ctx.mesh_count.put(e, static_cast<std::uint32_t>(t.meshes.size()));
    ctx.rigid_count.put(e, static_cast<std::uint32_t>(t.src->rigids.size()));
    for (const FatRigidEntry& r : t.src->rigids) {
      e.direct(r.first_vertex, 32);
      e.direct(r.vertex_count, 32);
      for (int k = 0; k < 3; ++k) e.direct(float_bits(r.pivot[k]), 32);
      for (int k = 0; k < 3; ++k) e.direct(float_bits(r.axis[k]), 32);
      e.direct(float_bits(r.angle_per_unit), 32);
    }
    for (const Entry& m : t.meshes) {
      const auto& borders = m.src->borders;
      ctx.border_count.put(e, static_cast<std::uint32_t>(borders.size() - 2));
      ctx.border_first.put(e, borders[0]);
      for (std::size_t k = 1; k < borders.size(); ++k)
        ctx.border_gap.put(
            e, static_cast<std::uint32_t>(std::int64_t{borders[k]} - borders[k - 1] - 1));
      for (float s : m.scale) e.direct(float_bits(s), 32);
      ctx.vertex_count.put(e, static_cast<std::uint32_t>(m.vertices.size() - 1));
      std::int64_t prev_v = -1;
      for (std::uint32_t v : m.vertices) {
        ctx.vertex_delta.put(e, static_cast<std::uint32_t>(v - prev_v - 1));
        prev_v = v;
      }
      const std::size_t nb = borders.size(), width = nb * 3, nv_e = m.vertices.size();
      const std::vector<BorderStep> order = border_order(borders);
      neighbours.begin(m.vertices);
      // Column by column (borders in coding order): the references, then per vertex the
      // increment over its in-row base minus the cross-column prediction, predicted again
      // by the mean of its known neighbours' such residuals.
      std::vector<std::int32_t> target(nv_e * 3), res(nv_e * 3);
      std::vector<std::int64_t> acc(nv_e * 3);
      std::int32_t pred[3], act[3];
      for (const BorderStep& s : order) {
        for (std::size_t i = 0; i < nv_e; ++i)
          for (int a = 0; a < 3; ++a) {
            const std::int32_t* g = m.grid.data() + i * width;
            // With a basis there is no in-row base: a column is a combination of targets,
            // and a base would add the rounding of the border it comes from (a reference to
            // that column with the ratio as gain does what the mirror base did).
            target[i * 3 + a] = static_cast<std::int32_t>(
                nbasis > 0 ? g[s.k * 3 + a]
                           : g[s.k * 3 + a] - s.base(g[s.toward * 3 + a], g[s.mirror * 3 + a]));
          }
        const std::vector<Ref> refs = choose_refs(columns, nbasis, neighbours, nv_e, target);
        ctx.ref_count.put(e, static_cast<std::uint32_t>(refs.size()));
        std::fill(acc.begin(), acc.end(), 0);
        for (const Ref& rf : refs) {
          ctx.ref_back.put(e, rf.back - 1);
          ctx.ref_gain.put(e, static_cast<std::int32_t>(rf.gain));
          gather_add(columns[columns.size() - rf.back], rf.gain, neighbours, acc.data());
        }
        for (std::size_t i = 0; i < nv_e; ++i) {
          neighbours.predict(i, res.data(), pred, act);
          for (int a = 0; a < 3; ++a) {
            const std::size_t k = i * 3 + a;
            res[k] = target[k] - cross_pred(acc[k], nbasis > 0 ? kGainShiftBasis : kGainShift);
            ctx.inc[s.side][s.dist - 1][a][bucket(act[a])].put(e, res[k] - pred[a]);
          }
        }
        Column col{m.vertices, std::make_unique<std::int32_t[]>(nv_e * 3)};
        for (std::size_t i = 0; i < nv_e; ++i)
          for (int a = 0; a < 3; ++a) col.values[i * 3 + a] = m.grid[i * width + s.k * 3 + a];
        columns.push_back(std::move(col));
      }
      neighbours.end();
    }
  }
  e.finish();
  if (bytes.size() > kMaxFatBytes) throw Error("Fat: coded FAT exceeds 256 MiB");
  return bytes;
}

}  // namespace

Bytes encode_fat_message(const Fat& fat, std::uint32_t vertex_count,
                         std::span<const Triangle> triangles, const FapuValues& fapu,
                         const PreambleQuant& q, std::span<const MorphTarget> targets) {
  return encode_fat_with(fat, vertex_count, triangles, fapu, q, targets);
}

namespace {

// The decoding state of one Fat payload. The decode runs as one call per mesh entry and two
// per column (its references, its offsets) rather than one long call: a WebAssembly engine
// that starts a module in its baseline compiler and uses optimised code for a function only
// from its next call on (V8: Liftoff, then TurboFan) then runs most of the payload optimised
// (docs/benchmarks.md §13). Hence noinline on the three: each has one call site.
struct FatReader {
  FatReader(std::span<const std::uint8_t> coded, std::size_t base, std::string_view source,
            std::uint64_t budget_, std::span<const Triangle> triangles, std::uint32_t stored_)
      : cr{rc::Decoder(coded), base, std::string(source)},
        stored(stored_),
        budget(budget_),
        rings(triangles, stored_),
        neighbours(rings, stored_) {}
  FatReader(const FatReader&) = delete;
  FatReader& operator=(const FatReader&) = delete;

  void spend(std::uint64_t n, const char* what) {
    if (n > budget) cr.fail(std::string(what) + " cannot fit in the coded bytes left");
    budget -= n;
  }

  CodedReader cr;
  std::uint32_t stored;  // the payload's vertex count
  std::uint64_t budget;  // coded decisions left to pay for what is allocated
  FatContexts ctx;
  Rings rings;
  NeighbourPredictor neighbours;
  std::vector<Column> columns;
  std::vector<std::vector<std::uint32_t>> target_vertices;  // the basis columns' vertex lists
  // The references' gain scale and bounds, and the bound on a column value: protocol 4's
  // without a basis, the finer ones with (set by decode_targets).
  int gain_shift = kGainShift;
  std::int64_t max_gain = kMaxGain, max_value = 1 << 30;
  // Per entry, reused (grown, never shrunk: no clearing per entry or column): the residuals
  // of the column being decoded and its cross-column sums, vertices x 3 each.
  std::vector<std::int32_t> res;
  std::vector<std::int64_t> acc;
};

// Reads one column's references and adds gain x reference into fr.acc (the entry's vertices
// x 3, zeroed here only when there is a reference). Returns false when there is none (the
// cross-column prediction is then 0 everywhere).
[[gnu::noinline]] bool decode_refs(FatReader& fr, std::size_t n, const std::string& who) {
  CodedReader& cr = fr.cr;
  const std::uint32_t nref = cr.uint(fr.ctx.ref_count, kMaxRefs, "reference count");
  if (nref == 0) return false;
  std::fill_n(fr.acc.begin(), n, 0);
  for (std::uint32_t j = 0; j < nref; ++j) {
    const std::uint32_t back =
        cr.uint(fr.ctx.ref_back, static_cast<std::uint32_t>(fr.columns.size()), "reference") + 1;
    if (back > fr.columns.size())
      cr.fail(who + ": reference to column -" + std::to_string(back) + " of " +
              std::to_string(fr.columns.size()));
    const std::int64_t gain = cr.sint(fr.ctx.ref_gain, "gain");  // |gain| <= 2^30
    if (gain < -fr.max_gain || gain > fr.max_gain)
      cr.fail(who + ": gain beyond " + (fr.max_gain == kMaxGain ? "2^24" : "2^30"));
    gather_add(fr.columns[fr.columns.size() - back], gain, fr.neighbours, fr.acc.data());
    cr.check_overrun("the references");
  }
  return true;
}

// Decodes one column's offsets into `out` (the entry's vertices x 3, grid units): per vertex
// in list order and axis, the residual r (the known neighbours' mean + the coded SInt; kept in
// fr.res for the next vertices) and the offset base + cross prediction + r. `toward` and
// `mirror` are the columns of the borders s.toward and s.mirror (null: the zero border).
[[gnu::noinline]] void decode_offsets(FatReader& fr, const BorderStep& s, std::uint32_t nvert,
                                      bool refs, const std::int32_t* toward,
                                      const std::int32_t* mirror, std::int32_t* out,
                                      const std::string& who) {
  rc::SInt(&inc)[3][kBuckets] = fr.ctx.inc[s.side][s.dist - 1];
  const NeighbourPredictor& nb = fr.neighbours;
  std::int32_t* res = fr.res.data();
  const std::int64_t* acc = fr.acc.data();
  // The coder's state as a local (kept in registers, or WebAssembly locals, through the loop);
  // written back before every failure, whose message names the coder's position.
  rc::Decoder d = fr.cr.d;
  auto fail = [&](const std::string& why) {
    fr.cr.d = d;
    fr.cr.fail(why);
  };
  std::int32_t pred[3], act[3];
  for (std::uint32_t i = 0; i < nvert; ++i) {
    nb.predict(i, res, pred, act);
    for (int a = 0; a < 3; ++a) {
      const std::size_t k = std::size_t{i} * 3 + a;
      std::int32_t coded = 0;
      if (!inc[a][bucket(act[a])].get(d, coded)) fail("offset exceeds 2^30 in magnitude");
      const std::int64_t r = std::int64_t{pred[a]} + coded;
      const std::int64_t c = s.base(toward ? toward[k] : 0, mirror ? mirror[k] : 0) +
                             (refs ? cross_pred(acc[k], fr.gain_shift) : 0) + r;
      if (r < -(1 << 30) || r > (1 << 30) || c < -fr.max_value || c > fr.max_value)
        fail(who + ": offset beyond " + (fr.max_value == (1 << 30) ? "2^30" : "2^26") +
             " grid steps");
      res[k] = static_cast<std::int32_t>(r);
      out[k] = static_cast<std::int32_t>(c);
    }
    if (d.overrun()) fail("coded data ends inside the vertex offsets (truncated?)");
  }
  fr.cr.d = d;
}

// The basis (the head's morph targets) before the tables: each becomes a column the FAT's
// columns may reference. Nothing of it is kept in the Fat.
[[gnu::noinline]] void decode_targets(FatReader& fr) {
  CodedReader& cr = fr.cr;
  FatContexts& ctx = fr.ctx;
  const std::uint32_t stored = fr.stored;
  const std::uint32_t count = cr.uint(ctx.target_count, kMaxTargets, "morph target count");
  if (count > 0 && stored == 0) cr.fail("morph target in a FAT for 0 vertices");
  fr.spend(count, "morph targets");
  fr.target_vertices.resize(count);
  for (std::uint32_t t = 0; t < count; ++t) {
    const std::string who = "morph target " + std::to_string(t);
    const std::uint32_t nvert =
        cr.uint(ctx.target_vertex_count, stored - 1, "morph target vertex count") + 1;
    fr.spend(std::uint64_t{nvert} * 4, "morph target vertices");
    std::vector<std::uint32_t>& vs = fr.target_vertices[t];
    vs.resize(nvert);
    std::int64_t prev_v = -1;
    for (std::uint32_t i = 0; i < nvert; ++i) {
      const std::int64_t v = prev_v + 1 + cr.uint(ctx.target_vertex_delta, stored, "vertex gap");
      if (v >= stored)
        cr.fail(who + ": vertex " + std::to_string(v) + " >= " + std::to_string(stored));
      vs[i] = static_cast<std::uint32_t>(v);
      prev_v = v;
      cr.check_overrun("a morph target's vertex list");
    }
    const std::size_t slots = std::size_t{nvert} * 3;
    Column col{vs, std::unique_ptr<std::int32_t[]>(new std::int32_t[slots])};
    std::int32_t* g = col.values.get();
    fr.neighbours.begin(vs);
    std::int32_t pred[3], act[3];
    for (std::uint32_t i = 0; i < nvert; ++i) {
      fr.neighbours.predict(i, g, pred, act);
      for (int a = 0; a < 3; ++a) {
        const std::int64_t c =
            std::int64_t{pred[a]} + cr.sint(ctx.target[a][bucket(act[a])], "morph target offset");
        if (c < -(1 << 26) || c > (1 << 26)) cr.fail(who + ": offset beyond 2^26 grid steps");
        g[std::size_t{i} * 3 + a] = static_cast<std::int32_t>(c);
      }
      cr.check_overrun("a morph target's offsets");
    }
    fr.neighbours.end();
    fr.columns.push_back(std::move(col));
  }
  if (count > 0) {
    fr.gain_shift = kGainShiftBasis;
    fr.max_gain = kMaxGainBasis;
    fr.max_value = kMaxValueBasis;
  }
}

// One mesh entry: borders, scales, vertex list, then its columns; fills m.
[[gnu::noinline]] void decode_mesh_entry(FatReader& fr, FatMeshEntry& m, const std::string& who) {
  CodedReader& cr = fr.cr;
  FatContexts& ctx = fr.ctx;
  const std::uint32_t stored = fr.stored;
  const std::uint32_t nb = cr.uint(ctx.border_count, kMaxFatBorders - 2, "border count") + 2;
  fr.spend(nb, "borders");
  m.borders.resize(nb);
  std::int64_t b = cr.sint(ctx.border_first, "border");
  int zeros = b == 0 ? 1 : 0;
  m.borders[0] = static_cast<std::int32_t>(b);
  for (std::uint32_t k = 1; k < nb; ++k) {
    b += std::int64_t{cr.uint(ctx.border_gap, 1u << 30, "border gap")} + 1;
    if (b > (std::int64_t{1} << 30)) cr.fail(who + ": border beyond 2^30");
    m.borders[k] = static_cast<std::int32_t>(b);
    zeros += b == 0 ? 1 : 0;
  }
  if (zeros != 1) cr.fail(who + ": borders do not hold exactly one 0");
  const std::size_t n = nb - 1;
  std::vector<float> scale(n);
  for (float& sc : scale) {
    sc = bits_float(cr.d.direct(32));
    if (!std::isfinite(sc)) cr.fail(who + ": interval scale is not finite");
  }
  const std::uint32_t nvert =
      cr.uint(ctx.vertex_count, stored == 0 ? 0 : stored - 1, "vertex count") + 1;
  if (stored == 0) cr.fail(who + ": mesh entry in a FAT for 0 vertices");
  fr.spend(nvert, "vertices");
  m.vertices.resize(nvert);
  std::int64_t prev_v = -1;
  for (std::uint32_t i = 0; i < nvert; ++i) {
    const std::int64_t v = prev_v + 1 + cr.uint(ctx.vertex_delta, stored, "vertex gap");
    if (v >= stored)
      cr.fail(who + ": vertex " + std::to_string(v) + " >= " + std::to_string(stored));
    m.vertices[i] = static_cast<std::uint32_t>(v);
    prev_v = v;
    cr.check_overrun("the vertex list");
  }
  const std::size_t slots = std::size_t{nvert} * 3;
  fr.spend(slots * n, "vertex offsets");
  if (fr.res.size() < slots) {
    fr.res.resize(slots);
    fr.acc.resize(slots);
  }
  // Each border's column (null for the zero border: 0 everywhere), filled in coding order.
  std::vector<const std::int32_t*> at(nb, nullptr);
  fr.neighbours.begin(m.vertices);
  for (const BorderStep& s : border_order(m.borders)) {
    const bool refs = decode_refs(fr, slots, who);
    // Every value is written before the column is read (or the decode fails first).
    Column col{m.vertices, std::unique_ptr<std::int32_t[]>(new std::int32_t[slots])};
    // With a basis, no in-row base (encode_fat_message): both borders count as 0.
    const bool base = fr.target_vertices.empty();
    decode_offsets(fr, s, nvert, refs, base ? at[s.toward] : nullptr,
                   base && s.mirrored ? at[s.mirror] : nullptr, col.values.get(), who);
    at[s.k] = col.values.get();
    fr.columns.push_back(std::move(col));
  }
  fr.neighbours.end();
  // D(m, k) = (c[k+1] - c[k]) x scale[k], vertex-major.
  m.displacements.reserve(std::size_t{nvert} * n);
  for (std::size_t i = 0; i < slots; i += 3)
    for (std::size_t k = 0; k < n; ++k) {
      glm::vec3 dv;
      for (int a = 0; a < 3; ++a) {
        const std::int64_t lo = at[k] ? at[k][i + a] : 0, hi = at[k + 1] ? at[k + 1][i + a] : 0;
        dv[a] = static_cast<float>(hi - lo) * scale[k];
      }
      m.displacements.push_back(dv);
    }
}

}  // namespace

Fat decode_fat_message(std::span<const std::uint8_t> payload, std::uint32_t vertex_count,
                       std::span<const Triangle> triangles, std::string_view source) {
  ByteReader r(payload, source);
  std::size_t at = r.offset();
  const std::uint32_t stored = r.u32();
  if (stored > kMaxVertices)
    fail(source, at, "vertex count " + std::to_string(stored) + " exceeds the limit");
  if (vertex_count > 0 && stored != vertex_count)
    fail(source, at,
         "FAT is for " + std::to_string(stored) + " vertices, the model has " +
             std::to_string(vertex_count));
  at = r.offset();
  const std::uint32_t ntables = r.u32();
  if (ntables > kNumFaps - 2)
    fail(source, at, std::to_string(ntables) + " tables (at most 66: FAPs 3..68)");
  const std::size_t base = r.offset();
  const auto coded = r.bytes(r.remaining());
  // What is allocated is paid for with coded decisions (a vertex's offsets cost at least one
  // each); the budget runs down as entries are allocated.
  std::uint64_t budget = rc::kMaxDecisionsPerByte * (coded.size() + 8);
  // The predictor keeps a slot per vertex: with the caller's (the Model's) count that is the
  // size of what was already received; a count only the payload states is paid for too.
  if (vertex_count == 0) {
    if (stored > budget)
      fail(source, 0,
           "FAT for " + std::to_string(stored) + " vertices cannot fit in " +
               std::to_string(coded.size()) + " coded bytes");
    budget -= stored;
  }
  FatReader fr(coded, base, source, budget, triangles, stored);
  CodedReader& cr = fr.cr;
  decode_targets(fr);
  Fat fat;
  fat.tables.reserve(ntables);
  int prev_fap = 2;
  for (std::uint32_t ti = 0; ti < ntables; ++ti) {
    FatTable t;
    const std::uint32_t gap = cr.uint(fr.ctx.fap_delta, 68, "FAP gap");
    if (prev_fap + 1 + std::int64_t{gap} > kNumFaps) cr.fail("table FAP beyond 68");
    t.fap = prev_fap + 1 + static_cast<int>(gap);
    prev_fap = t.fap;
    const std::string who = "FAP " + std::to_string(t.fap);
    const std::uint32_t nm = cr.uint(fr.ctx.mesh_count, 0xFFFF, "mesh entry count");
    const std::uint32_t nr = cr.uint(fr.ctx.rigid_count, 0xFFFF, "rigid entry count");
    fr.spend(std::uint64_t{nm} + nr, "entries");
    t.rigids.resize(nr);
    for (FatRigidEntry& rg : t.rigids) {
      rg.first_vertex = cr.d.direct(32);
      rg.vertex_count = cr.d.direct(32);
      for (int k = 0; k < 3; ++k) rg.pivot[k] = bits_float(cr.d.direct(32));
      for (int k = 0; k < 3; ++k) rg.axis[k] = bits_float(cr.d.direct(32));
      rg.angle_per_unit = bits_float(cr.d.direct(32));
      if (std::uint64_t{rg.first_vertex} + rg.vertex_count > stored)
        cr.fail(who + ": rigid vertex range exceeds " + std::to_string(stored) + " vertices");
      cr.check_overrun("a rigid entry");
    }
    // The entries' vertex lists stay where they are from here on (the columns point at them):
    // t.meshes is sized once and moving t into fat.tables moves the lists' buffers.
    t.meshes.resize(nm);
    for (FatMeshEntry& m : t.meshes) decode_mesh_entry(fr, m, who);
    fat.tables.push_back(std::move(t));
  }
  cr.expect_end();
  try {
    validate_fat(fat, stored, source);
  } catch (const Error& e) {
    fail(source, 0, e.what());
  }
  return fat;
}

CodedPreamble code_preamble(const FaceModel& model, const PreambleQuant& q) {
  CodedPreamble out{model, encode_model(model.mesh, model.fapu.ES0, q), {}};
  out.model.mesh = decode_model(out.model_payload);
  const auto nv = static_cast<std::uint32_t>(model.mesh.positions.size());
  out.fat_payload =
      encode_fat_message(model.fat, nv, model.mesh.triangles, model.fapu, q, model.targets);
  // With targets, both codings, the smaller kept: a FAT fitted outside their span (the `both`
  // FAT, a capture refitted with the drive) can cost more with the basis (docs/codec.md).
  if (!model.targets.empty()) {
    Bytes without = encode_fat_message(model.fat, nv, model.mesh.triangles, model.fapu, q);
    if (without.size() < out.fat_payload.size()) out.fat_payload = std::move(without);
  }
  out.model.fat = decode_fat_message(out.fat_payload, nv, model.mesh.triangles);
  return out;
}

FaceModel reconstruct_preamble(const FaceModel& model, const PreambleQuant& q) {
  return code_preamble(model, q).model;
}

}  // namespace fapstream
