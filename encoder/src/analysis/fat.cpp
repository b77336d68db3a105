// FAT construction: stage 1 (co-activation), stage 2 (locality), borders, displacement fits.
#include <algorithm>
#include <atomic>
#include <bit>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <functional>
#include <map>
#include <mutex>
#include <thread>
#include <vector>

#include <Eigen/Dense>
#include <glm/geometric.hpp>

#include "fapstream/common/fap_file.hpp"
#include "fapstream/common/fap_table.hpp"
#include "fapstream/common/progress.hpp"
#include "fapstream/encoder/analysis.hpp"

namespace fapstream {
namespace {

using Clock = std::chrono::steady_clock;
double since(Clock::time_point t) {
  return std::chrono::duration<double>(Clock::now() - t).count();
}

constexpr double kDisplacedPctEs0 = 0.05;  // stage 1: "displaced" above this % of ES0
constexpr double kActiveFraction = 0.3;    // a FAP is "active" above this share of its peak
constexpr double kCoverage = 0.8;      // ... and the vertex displaced in this share of those frames
constexpr double kMovingPctEs0 = 0.1;  // a FAP moves when its FDP's peak motion exceeds this

struct FapColumns {
  int fap = 0;
  std::uint32_t fdp_vertex = 0;
  double unit = 0;
  float peak_pos = 0, peak_neg = 0;  // largest positive value, most negative value (<= 0)
  std::vector<std::int32_t> borders;
  std::size_t col = 0;                 // first global column
  std::vector<std::uint32_t> support;  // ascending vertices
};

std::vector<std::int32_t> make_borders(std::vector<float> pos, std::vector<float> neg,
                                       int per_side) {
  std::vector<std::int32_t> b{0};
  auto side = [&](std::vector<float>& v, int sign) {
    if (v.empty()) return;
    std::sort(v.begin(), v.end());
    for (int j = 1; j <= per_side; ++j) {
      const std::size_t k = std::min(
          v.size() - 1,
          static_cast<std::size_t>(std::ceil(static_cast<double>(v.size()) * j / per_side)) - 1);
      const auto q = static_cast<std::int32_t>(std::lround(v[k]));
      if (q != 0) b.push_back(sign * q);
    }
  };
  for (float& x : neg) x = -x;
  side(pos, 1);
  side(neg, -1);
  std::sort(b.begin(), b.end());
  b.erase(std::unique(b.begin(), b.end()), b.end());
  return b;
}

// Runs fn(block, worker) for blocks 0..n_blocks-1 handed out dynamically, so that the dense
// face front (many FAPs per vertex) does not all land on one worker.
void parallel_blocks(std::size_t n_blocks, int threads,
                     const std::function<void(std::size_t, int)>& fn) {
  const int t = static_cast<int>(std::clamp<std::size_t>(
      static_cast<std::size_t>(std::max(threads, 1)), 1, std::max<std::size_t>(n_blocks, 1)));
  std::atomic<std::size_t> next{0};
  auto work = [&](int worker) {
    for (std::size_t b = next++; b < n_blocks; b = next++) fn(b, worker);
  };
  std::vector<std::thread> pool;
  for (int i = 1; i < t; ++i) pool.emplace_back(work, i);
  work(0);
  for (auto& th : pool) th.join();
}

// Per-vertex design: the columns of every FAP whose support holds it.
struct VertexSet {
  std::vector<std::uint32_t> vertices;
  std::vector<int> faps;          // indices into the FapColumns array
  std::vector<std::size_t> cols;  // global columns, FAP by FAP
};

// Joint least-squares fit with support selection (docs/extraction.md, FAT step 5).
// One streaming pass over the frames accumulates, for every vertex and every column of the
// FAPs whose stage-2 (candidate) support holds it, the right-hand side sum_f A[f][col] d_f(v);
// the Gram matrix of all columns is built once. Supports are then refined in memory only:
// solve, drop (vertex, FAP) pairs whose fitted motion at the FAP's extreme values is below
// AnalysisOptions::fat_keep_pct_es0 (0.5 is the test that defines the truth on the built-in face),
// keep only what stays connected to the FAP's FDP inside its connected component, refit from the
// same sums, repeat.
struct LsqOut {
  std::vector<std::vector<std::uint32_t>> vertices;   // per FapColumns entry, ascending
  std::vector<std::vector<glm::vec3>> displacements;  // vertex-major, intervals per vertex
};

LsqOut fit_lsq(const AnimatedMesh& frames, std::span<const glm::vec3> neutral,
               std::span<const std::uint32_t> component, const Adjacency& adj,
               const std::vector<FapColumns>& cols, const std::vector<float>& design,
               std::size_t total_cols, double es0, double keep_pct, bool locality, double ridge,
               double foreign_ridge, double foreign_below, int threads) {
  const std::size_t nv = neutral.size();
  const std::size_t nf = frames.frame_count();
  const std::size_t nc = cols.size();
  // Candidate layout, CSR over the vertices that any candidate support holds.
  std::vector<std::uint32_t> count(nv, 0);
  for (const FapColumns& c : cols)
    for (std::uint32_t v : c.support) ++count[v];
  std::vector<std::uint32_t> cand_v;
  std::vector<std::int32_t> cand_of(nv, -1);
  for (std::uint32_t v = 0; v < nv; ++v)
    if (count[v]) {
      cand_of[v] = static_cast<std::int32_t>(cand_v.size());
      cand_v.push_back(v);
    }
  const std::size_t ncand = cand_v.size();
  std::vector<std::uint32_t> fap_off(ncand + 1, 0), col_off(ncand + 1, 0);
  for (std::size_t i = 0; i < ncand; ++i) fap_off[i + 1] = fap_off[i] + count[cand_v[i]];
  std::vector<std::uint16_t> fap_list(fap_off.back());
  std::vector<std::uint32_t> slot_col(
      fap_off.back());  // first rhs column slot of each (vertex, FAP)
  {
    std::vector<std::uint32_t> fill(ncand, 0);
    for (std::size_t c = 0; c < nc; ++c)
      for (std::uint32_t v : cols[c].support) {
        const auto i = static_cast<std::size_t>(cand_of[v]);
        fap_list[fap_off[i] + fill[i]++] = static_cast<std::uint16_t>(c);
      }
  }
  for (std::size_t i = 0; i < ncand; ++i) {
    std::uint32_t n = 0;
    for (std::uint32_t j = fap_off[i]; j < fap_off[i + 1]; ++j) {
      slot_col[j] = col_off[i] + n;
      n += static_cast<std::uint32_t>(cols[fap_list[j]].borders.size() - 1);
    }
    col_off[i + 1] = col_off[i] + n;
  }
  std::vector<std::uint16_t> col_list(col_off.back());
  for (std::size_t i = 0; i < ncand; ++i)
    for (std::uint32_t j = fap_off[i]; j < fap_off[i + 1]; ++j) {
      const FapColumns& c = cols[fap_list[j]];
      for (std::size_t k = 0; k + 1 < c.borders.size(); ++k)
        col_list[slot_col[j] + k] = static_cast<std::uint16_t>(c.col + k);
    }

  // The streaming pass: blocks of consecutive candidate vertices, all frames per block (the
  // block's right-hand sides stay in cache while its positions stream by).
  std::vector<double> rhs(3 * col_list.size(), 0.0);
  {
    constexpr std::size_t kBlock = 256;
    const std::size_t n_blocks = (ncand + kBlock - 1) / kBlock;
    Progress progress("FAT fit", n_blocks);
    std::atomic<std::size_t> done{0};
    // Per frame and FAP, the non-zero interval weights are one run (the intervals from 0 to
    // the value); FAPs at rest contribute nothing. Skipping the zeros saves most of the work.
    std::vector<std::uint8_t> nz_first(nf * nc, 0), nz_end(nf * nc, 0);
    for (std::size_t f = 0; f < nf; ++f)
      for (std::size_t c = 0; c < nc; ++c) {
        const float* a = design.data() + f * total_cols + cols[c].col;
        const std::size_t n = cols[c].borders.size() - 1;
        std::size_t b = 0;
        while (b < n && a[b] == 0.f) ++b;
        std::size_t e = n;
        while (e > b && a[e - 1] == 0.f) --e;
        nz_first[f * nc + c] = static_cast<std::uint8_t>(b);
        nz_end[f * nc + c] = static_cast<std::uint8_t>(e);
      }
    parallel_blocks(n_blocks, threads, [&](std::size_t blk, int worker) {
      const std::size_t bb = blk * kBlock, be = std::min(ncand, bb + kBlock);
      for (std::size_t f = 0; f < nf; ++f) {
        const float* a = design.data() + f * total_cols;
        const std::uint8_t* fb = nz_first.data() + f * nc;
        const std::uint8_t* fe = nz_end.data() + f * nc;
        const glm::vec3* p = frames.frames.data() + f * nv;
        for (std::size_t i = bb; i < be; ++i) {
          const std::uint32_t v = cand_v[i];
          const glm::dvec3 d(p[v] - neutral[v]);
          for (std::uint32_t j = fap_off[i]; j < fap_off[i + 1]; ++j) {
            const std::uint16_t c = fap_list[j];
            const float* ac = a + cols[c].col;
            double* r = rhs.data() + 3 * static_cast<std::size_t>(slot_col[j]);
            for (std::size_t k = fb[c]; k < fe[c]; ++k) {
              const double w = ac[k];
              r[3 * k] += w * d.x;
              r[3 * k + 1] += w * d.y;
              r[3 * k + 2] += w * d.z;
            }
          }
        }
      }
      const std::size_t n_done = ++done;
      if (worker == 0) progress.update(n_done);
    });
  }
  // Gram matrix of all columns (frames x columns is small).
  Eigen::MatrixXd gram = Eigen::MatrixXd::Zero(static_cast<Eigen::Index>(total_cols),
                                               static_cast<Eigen::Index>(total_cols));
  {
    std::vector<std::size_t> nz;
    for (std::size_t f = 0; f < nf; ++f) {
      const float* a = design.data() + f * total_cols;
      nz.clear();
      for (std::size_t j = 0; j < total_cols; ++j)
        if (a[j] != 0.f) nz.push_back(j);
      for (std::size_t x : nz)
        for (std::size_t y : nz)
          gram(static_cast<Eigen::Index>(x), static_cast<Eigen::Index>(y)) +=
              static_cast<double>(a[x]) * a[y];
    }
  }

  std::vector<char> in(fap_list.size(), 1);  // (vertex, FAP) still in the support
  // A vertex's solution depends only on its own FAP set: re-solve only those that changed.
  std::vector<char> dirty(ncand, 1);
  std::vector<double> sol(3 * col_list.size(), 0.0);
  const double keep_full = keep_pct * 0.01 * es0;
  constexpr int kMaxRounds = 8;
  for (int round = 0;; ++round) {
    // Vertices with the same FAP set share one factorisation of their Gram sub-block.
    std::map<std::vector<std::uint16_t>, std::size_t> index;
    std::vector<std::vector<std::uint16_t>> set_faps;
    std::vector<std::int32_t> set_of(ncand, -1);
    std::vector<std::uint16_t> key;
    for (std::size_t i = 0; i < ncand; ++i) {
      if (!dirty[i]) continue;
      key.clear();
      for (std::uint32_t j = fap_off[i]; j < fap_off[i + 1]; ++j)
        if (in[j]) key.push_back(fap_list[j]);
      if (key.empty()) continue;
      auto [it, fresh] = index.emplace(key, set_faps.size());
      if (fresh) set_faps.push_back(key);
      set_of[i] = static_cast<std::int32_t>(it->second);
    }
    std::vector<Eigen::LDLT<Eigen::MatrixXd>> solvers(set_faps.size());
    parallel_blocks(set_faps.size(), threads, [&](std::size_t s, int) {
      std::vector<std::size_t> gc;
      for (std::uint16_t c : set_faps[s])
        for (std::size_t k = 0; k + 1 < cols[c].borders.size(); ++k) gc.push_back(cols[c].col + k);
      const auto k = static_cast<Eigen::Index>(gc.size());
      Eigen::MatrixXd g(k, k);
      for (Eigen::Index x = 0; x < k; ++x)
        for (Eigen::Index y = 0; y < k; ++y)
          g(x, y) = gram(static_cast<Eigen::Index>(gc[static_cast<std::size_t>(x)]),
                         static_cast<Eigen::Index>(gc[static_cast<std::size_t>(y)]));
      // Ridge: 1e-4 of the diagonal keeps rarely-excited intervals and FAPs that always
      // move together in the performance well posed.
      // Scaled per column (FAP columns differ in scale by orders of magnitude).
      // Foreign directions: combinations of this set's columns that the training motion hardly
      // excites (eigenvalues of the diagonal-normalised Gram below foreign_below x the largest) are
      // where a near-exact fit puts large entries that another head's stream amplifies; only
      // those are damped, the head's own motion keeps the small ridge. One-column blocks too:
      // their one direction is the largest, foreign only for a threshold above 1.
      if (foreign_ridge > 0 && k > 0) {
        Eigen::VectorXd d(k);
        for (Eigen::Index x = 0; x < k; ++x) d(x) = std::sqrt(std::max(g(x, x), 1e-30));
        const Eigen::MatrixXd gn = d.asDiagonal().inverse() * g * d.asDiagonal().inverse();
        Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> es(gn);
        const double top = es.eigenvalues().maxCoeff();
        Eigen::VectorXd add = Eigen::VectorXd::Zero(k);
        for (Eigen::Index x = 0; x < k; ++x)
          if (es.eigenvalues()(x) < foreign_below * top) add(x) = foreign_ridge;
        const Eigen::MatrixXd extra =
            es.eigenvectors() * add.asDiagonal() * es.eigenvectors().transpose();
        g += d.asDiagonal() * extra * d.asDiagonal();
      }
      for (Eigen::Index x = 0; x < k; ++x) g(x, x) += ridge * std::max(g(x, x), 1e-30);
      solvers[s].compute(g);
    });
    constexpr std::size_t kSolveBlock = 512;
    parallel_blocks((ncand + kSolveBlock - 1) / kSolveBlock, threads, [&](std::size_t blk, int) {
      Eigen::MatrixXd b, x;
      for (std::size_t i = blk * kSolveBlock; i < std::min(ncand, (blk + 1) * kSolveBlock); ++i) {
        if (!dirty[i]) continue;
        for (std::uint32_t c = 3 * col_off[i]; c < 3 * col_off[i + 1]; ++c) sol[c] = 0.0;
        if (set_of[i] < 0) continue;
        Eigen::Index rows = 0;
        for (std::uint32_t j = fap_off[i]; j < fap_off[i + 1]; ++j)
          if (in[j]) rows += static_cast<Eigen::Index>(cols[fap_list[j]].borders.size() - 1);
        b.resize(rows, 3);
        Eigen::Index r = 0;
        for (std::uint32_t j = fap_off[i]; j < fap_off[i + 1]; ++j) {
          if (!in[j]) continue;
          for (std::size_t k = 0; k + 1 < cols[fap_list[j]].borders.size(); ++k, ++r)
            for (int xyz = 0; xyz < 3; ++xyz)
              b(r, xyz) = rhs[3 * (slot_col[j] + k) + static_cast<std::size_t>(xyz)];
        }
        x = solvers[static_cast<std::size_t>(set_of[i])].solve(b);
        r = 0;
        for (std::uint32_t j = fap_off[i]; j < fap_off[i + 1]; ++j) {
          if (!in[j]) continue;
          for (std::size_t k = 0; k + 1 < cols[fap_list[j]].borders.size(); ++k, ++r)
            for (int xyz = 0; xyz < 3; ++xyz)
              sol[3 * (slot_col[j] + k) + static_cast<std::size_t>(xyz)] = x(r, xyz);
        }
      }
    });
    if (round + 1 >= kMaxRounds) break;
    std::fill(dirty.begin(), dirty.end(), 0);
    // Prune by fitted motion at the FAP's extremes...
    // The threshold ramps up (25%, 50%, then 100% of the keep threshold): the first fits share
    // motion among many co-active candidate FAPs and under-estimate each, so only the clearly
    // spurious pairs go before the supports are clean enough to judge the rest.
    const double keep =
        keep_full * std::min(1.0, 0.25 * static_cast<double>(1 << std::min(round, 2)));
    bool changed = round < 2;
    std::vector<float> w;
    for (std::size_t i = 0; i < ncand; ++i)
      for (std::uint32_t j = fap_off[i]; j < fap_off[i + 1]; ++j) {
        if (!in[j]) continue;
        const FapColumns& c = cols[fap_list[j]];
        if (cand_v[i] == c.fdp_vertex) continue;
        w.resize(c.borders.size() - 1);
        double peak = 0;
        for (float pv : {c.peak_pos, c.peak_neg}) {
          if (pv == 0) continue;
          fat_interval_weights(c.borders, pv, w);
          glm::dvec3 m(0.0);
          for (std::size_t k = 0; k < w.size(); ++k) {
            const double* s = sol.data() + 3 * (slot_col[j] + k);
            m += static_cast<double>(w[k]) * glm::dvec3(s[0], s[1], s[2]);
          }
          peak = std::max(peak, glm::length(m) * c.unit);
        }
        if (peak < keep) {
          in[j] = 0;
          dirty[i] = 1;
          changed = true;
        }
      }
    // ... then by connection to the FDP: within the FDP's connected component a support is one
    // patch around it (what is cut off moved with the FAP only by co-activation). Other
    // components (lower teeth inside the head mesh) were joined whole by stage 2 and stay.
    auto slot_of = [&](std::uint32_t v, std::size_t c) -> std::int64_t {
      const std::int32_t i = cand_of[v];
      if (i < 0) return -1;
      for (std::uint32_t j = fap_off[static_cast<std::size_t>(i)];
           j < fap_off[static_cast<std::size_t>(i) + 1]; ++j)
        if (fap_list[j] == c) return j;
      return -1;
    };
    std::vector<char> reached(nv);
    std::vector<std::uint32_t> queue;
    for (std::size_t c = 0; c < nc && locality; ++c) {
      std::fill(reached.begin(), reached.end(), 0);
      queue.assign(1, cols[c].fdp_vertex);
      reached[cols[c].fdp_vertex] = 1;
      for (std::size_t q = 0; q < queue.size(); ++q)
        for (std::uint32_t n : adj.of(queue[q])) {
          if (reached[n]) continue;
          const std::int64_t j = slot_of(n, c);
          if (j >= 0 && in[static_cast<std::size_t>(j)]) {
            reached[n] = 1;
            queue.push_back(n);
          }
        }
      const std::uint32_t home = component[cols[c].fdp_vertex];
      for (std::uint32_t v : cols[c].support) {
        if (reached[v] || component[v] != home) continue;
        const auto j = static_cast<std::size_t>(slot_of(v, c));
        if (in[j]) {
          in[j] = 0;
          dirty[static_cast<std::size_t>(cand_of[v])] = 1;
          changed = true;
        }
      }
    }
    if (!changed) break;
  }

  LsqOut out;
  out.vertices.resize(nc);
  out.displacements.resize(nc);
  for (std::size_t i = 0; i < ncand; ++i)
    for (std::uint32_t j = fap_off[i]; j < fap_off[i + 1]; ++j) {
      if (!in[j]) continue;
      const std::size_t c = fap_list[j];
      out.vertices[c].push_back(cand_v[i]);
      for (std::size_t k = 0; k + 1 < cols[c].borders.size(); ++k) {
        const double* s = sol.data() + 3 * (slot_col[j] + k);
        out.displacements[c].emplace_back(static_cast<float>(s[0]), static_cast<float>(s[1]),
                                          static_cast<float>(s[2]));
      }
    }
  return out;
}

}  // namespace

Fat build_fat(const AnimatedMesh& frames, std::span<const glm::vec3> neutral, const Mesh& mesh,
              const FdpMap& fdps, const FapuValues& fapu, const FapSequence& measured,
              std::span<const EyeInfo> eyes, const AnalysisOptions& options,
              StageSeconds& seconds) {
  // Fitted on whole units: a fit on the fractions leans on small FAP differences that a
  // whole-unit stream rounds away (measured: the scalar codec's error on a shapes FAT 2.3x),
  // while a whole-unit fit played with the fractions loses next to nothing (R 0.014 against
  // 0.010 on S88): docs/extraction.md, "Fractional FAP values".
  const FapSequence faps = whole_units(measured);
  const std::size_t nv = neutral.size();
  const std::size_t nf = frames.frame_count();
  const int threads = std::max(options.threads, 1);
  const double es0 = fapu.ES0;
  Fat fat;
  if (nf == 0 || nv == 0) return fat;

  auto t_start = Clock::now();
  std::vector<char> eye_vertex(nv, 0);
  for (const EyeInfo& e : eyes) {
    const SubMesh& sm = mesh.submeshes[static_cast<std::size_t>(e.submesh)];
    std::fill(eye_vertex.begin() + sm.first_vertex,
              eye_vertex.begin() + sm.first_vertex + sm.vertex_count, 1);
  }
  // FAPs that move: one column block per FAP, seeded at `fdp_vertex`, kept when its peak
  // (value x unit: model units, or radians for the eyeballs) reaches `moving`.
  std::vector<FapColumns> cols;
  auto add_column = [&](int fap, std::uint32_t fdp_vertex, double moving) {
    if (!faps.frames[0].has(fap)) return;
    FapColumns c;
    c.fap = fap;
    c.fdp_vertex = fdp_vertex;
    c.unit = fapu.unit_of_fap(fap);
    std::vector<float> pos, neg;
    for (const FapFrame& fr : faps.frames) {
      const float p = fr.get(fap);
      if (p > 0) pos.push_back(p);
      if (p < 0) neg.push_back(p);
      c.peak_pos = std::max(c.peak_pos, p);
      c.peak_neg = std::min(c.peak_neg, p);
    }
    if (std::max<double>(c.peak_pos, -c.peak_neg) * c.unit < moving) return;
    c.borders = make_borders(pos, neg, std::clamp(options.intervals_per_side, 1, 64));
    if (c.borders.size() >= 2) cols.push_back(std::move(c));
  };
  for (const FapInfo& info : fap_table()) {
    if (info.motion != FapMotion::kTranslation || info.fdp.empty()) continue;
    const auto id = FdpId::parse(info.fdp);
    const auto v = id ? fdps.vertex(*id) : std::nullopt;
    if (!v || *v >= nv || eye_vertex[*v]) continue;
    add_column(info.number, *v, kMovingPctEs0 * 0.01 * es0);
  }
  // Eyeball FAPs also move skin: the lids and the skin around the eye follow the gaze (ARKit's
  // eyeLook shapes, which a capture sets with the eye angles). Their columns grow from the
  // eye's upper-lid FDP; the eyeball itself stays a rigid entry (below). Moving: 1 degree.
  for (const EyeInfo& eye : eyes) {
    const auto lid = fdps.vertex(eye.yaw_fap == 23 ? "3.1" : "3.2");
    if (!lid || *lid >= nv || eye_vertex[*lid]) continue;
    for (const int fap : {eye.yaw_fap, eye.pitch_fap})
      add_column(fap, *lid, 3.14159265358979 / 180);
  }

  // Stage 1: per vertex, a bit per frame for "displaced"; per FAP, a bit per frame for
  // "active". A vertex depends on a FAP when it is displaced in >= 90% of the active frames.
  const std::size_t words = (nf + 63) / 64;
  std::vector<std::uint64_t> displaced(nv * words, 0);
  const float tau = static_cast<float>(kDisplacedPctEs0 * 0.01 * es0);
  const float tau2 = tau * tau;
  {
    Progress progress("FAT stage 1", nf);
    parallel_for(nv, threads, [&](std::size_t b, std::size_t e) {
      for (std::size_t f = 0; f < nf; ++f) {
        const glm::vec3* p = frames.frames.data() + f * nv;
        const std::uint64_t bit = std::uint64_t{1} << (f % 64);
        const std::size_t w = f / 64;
        for (std::size_t v = b; v < e; ++v) {
          const glm::vec3 d = p[v] - neutral[v];
          if (glm::dot(d, d) > tau2) displaced[v * words + w] |= bit;
        }
        if (b == 0) progress.update(f + 1);
      }
    });
  }
  std::vector<std::vector<char>> stage1(cols.size());
  for (std::size_t c = 0; c < cols.size(); ++c) {
    std::vector<std::uint64_t> active(words, 0);
    const double peak = std::max<double>(cols[c].peak_pos, -cols[c].peak_neg);
    std::size_t n_active = 0;
    for (std::size_t f = 0; f < nf; ++f)
      if (std::abs(faps.frames[f].get(cols[c].fap)) >= kActiveFraction * peak) {
        active[f / 64] |= std::uint64_t{1} << (f % 64);
        ++n_active;
      }
    const auto need =
        static_cast<std::size_t>(std::ceil(options.fat_coverage * static_cast<double>(n_active)));
    stage1[c].assign(nv, 0);
    for (std::size_t v = 0; v < nv; ++v) {
      if (eye_vertex[v]) continue;
      std::size_t n = 0;
      for (std::size_t w = 0; w < words; ++w)
        n += static_cast<std::size_t>(std::popcount(active[w] & displaced[v * words + w]));
      stage1[c][v] = n_active > 0 && n >= need;
    }
  }
  displaced = {};
  seconds.fat_stage1 += since(t_start);

  // Stage 2: locality. Grow from the FDP over mesh edges through stage-1 vertices. A part not
  // connected to the FDP (teeth under the jaw) joins whole when nearly all of it is stage 1,
  // and its stage-1 vertices join anyway (a mouth floor that the jaw bends, not carries):
  // connectivity says nothing there, and the fit's magnitude pruning drops what stays put.
  t_start = Clock::now();
  const Adjacency adj = build_adjacency(mesh);
  // Parts are connected components, not sub-meshes: one "teeth" sub-mesh often holds both
  // rows, and only the lower one rides on the jaw.
  std::vector<std::uint32_t> component;
  const std::uint32_t n_components = connected_components(mesh, component);
  std::vector<std::uint32_t> component_size(n_components, 0);
  for (std::uint32_t v = 0; v < nv; ++v) ++component_size[component[v]];
  std::vector<std::uint32_t> component_hits(n_components);
  for (std::size_t c = 0; c < cols.size(); ++c) {
    std::vector<char> in(nv, 0);
    std::vector<std::uint32_t> queue{cols[c].fdp_vertex};
    in[cols[c].fdp_vertex] = 1;
    for (std::size_t q = 0; q < queue.size(); ++q)
      for (std::uint32_t n : adj.of(queue[q]))
        if (!in[n] && stage1[c][n]) {
          in[n] = 1;
          queue.push_back(n);
        }
    const std::uint32_t home = component[cols[c].fdp_vertex];
    std::fill(component_hits.begin(), component_hits.end(), 0);
    for (std::uint32_t v = 0; v < nv; ++v)
      if (stage1[c][v] && !eye_vertex[v]) ++component_hits[component[v]];
    for (std::uint32_t v = 0; v < nv; ++v) {
      const std::uint32_t k = component[v];
      if (k != home && !eye_vertex[v] &&
          (stage1[c][v] || static_cast<double>(component_hits[k]) >= kCoverage * component_size[k]))
        in[v] = 1;
    }
    for (std::uint32_t v = 0; v < nv; ++v)
      if (in[v] || (!options.fat_locality && stage1[c][v] && !eye_vertex[v]))
        cols[c].support.push_back(v);
  }
  stage1 = {};
  seconds.fat_stage2 += since(t_start);

  // Displacement fits.
  t_start = Clock::now();
  std::size_t total_cols = 0;
  for (FapColumns& c : cols) {
    c.col = total_cols;
    total_cols += c.borders.size() - 1;
  }
  // Design rows: A[f][col] = unit * w_k(P_f) for every frame (frames x columns, small).
  std::vector<float> design(nf * total_cols, 0.f);
  for (std::size_t f = 0; f < nf; ++f)
    for (const FapColumns& c : cols)
      fat_interval_weights(
          c.borders, faps.frames[f].get(c.fap),
          std::span<float>(design.data() + f * total_cols + c.col, c.borders.size() - 1));
  for (std::size_t f = 0; f < nf; ++f)
    for (const FapColumns& c : cols)
      for (std::size_t k = 0; k + 1 < c.borders.size(); ++k)
        design[f * total_cols + c.col + k] *= static_cast<float>(c.unit);

  // D[v][fap index] per column block, filled by either fit.
  std::vector<std::vector<glm::vec3>> disp(cols.size());
  std::vector<std::vector<std::uint32_t>> support(cols.size());
  for (std::size_t c = 0; c < cols.size(); ++c) support[c] = cols[c].support;

  auto group_vertices = [&]() {
    std::vector<std::vector<int>> of_vertex(nv);
    for (std::size_t c = 0; c < cols.size(); ++c)
      for (std::uint32_t v : support[c]) of_vertex[v].push_back(static_cast<int>(c));
    std::map<std::vector<int>, std::size_t> index;
    std::vector<VertexSet> sets;
    for (std::uint32_t v = 0; v < nv; ++v) {
      if (of_vertex[v].empty()) continue;
      auto [it, fresh] = index.emplace(of_vertex[v], sets.size());
      if (fresh) {
        VertexSet s;
        s.faps = of_vertex[v];
        for (int c : s.faps)
          for (std::size_t k = 0; k + 1 < cols[static_cast<std::size_t>(c)].borders.size(); ++k)
            s.cols.push_back(cols[static_cast<std::size_t>(c)].col + k);
        sets.push_back(std::move(s));
      }
      sets[it->second].vertices.push_back(v);
    }
    return sets;
  };

  // Result per (vertex, FAP): displacement vectors, keyed through a per-FAP map (paper fit).
  std::vector<std::map<std::uint32_t, std::vector<glm::vec3>>> result(cols.size());
  LsqOut lsq;

  if (options.fat_fit == FatFitMethod::kPaper) {
    // The paper: for each vertex and FAP, the frames of its largest displacement with the
    // FAP positive and negative give one vector per side (same in every interval of a side).
    const std::vector<VertexSet> sets = group_vertices();
    std::mutex mu;
    std::vector<const VertexSet*> work;
    std::vector<std::uint32_t> flat_v;
    std::vector<std::size_t> flat_set;
    for (std::size_t s = 0; s < sets.size(); ++s)
      for (std::uint32_t v : sets[s].vertices) {
        flat_v.push_back(v);
        flat_set.push_back(s);
      }
    parallel_for(flat_v.size(), threads, [&](std::size_t b, std::size_t e) {
      for (std::size_t i = b; i < e; ++i) {
        const std::uint32_t v = flat_v[i];
        const VertexSet& s = sets[flat_set[i]];
        std::vector<std::vector<glm::vec3>> vecs;
        for (int ci : s.faps) {
          const FapColumns& c = cols[static_cast<std::size_t>(ci)];
          float best_pos = -1, best_neg = -1;
          glm::vec3 dpos(0.f), dneg(0.f);
          // Extreme frames among those where the FAP is well active (>= 30% of its peak):
          // dividing by a near-zero value would blow the vector up.
          for (std::size_t f = 0; f < nf; ++f) {
            const float p = faps.frames[f].get(c.fap);
            if (p == 0 ||
                (p > 0 ? p < kActiveFraction * c.peak_pos : p > kActiveFraction * c.peak_neg))
              continue;
            const glm::vec3 d = frames.frames[f * nv + v] - neutral[v];
            const float m = glm::dot(d, d);
            if (p > 0 && m > best_pos) {
              best_pos = m;
              dpos = d / static_cast<float>(p * c.unit);
            }
            if (p < 0 && m > best_neg) {
              best_neg = m;
              dneg = d / static_cast<float>(p * c.unit);
            }
          }
          std::vector<glm::vec3> dv(c.borders.size() - 1);
          for (std::size_t k = 0; k + 1 < c.borders.size(); ++k)
            dv[k] = c.borders[k] >= 0 ? dpos : dneg;
          vecs.push_back(std::move(dv));
        }
        const std::lock_guard<std::mutex> lock(mu);
        for (std::size_t j = 0; j < s.faps.size(); ++j)
          result[static_cast<std::size_t>(s.faps[j])][v] = std::move(vecs[j]);
      }
    });
  } else {
    lsq = fit_lsq(frames, neutral, component, adj, cols, design, total_cols, es0,
                  options.fat_keep_pct_es0, options.fat_locality, options.fat_ridge,
                  options.fat_foreign_ridge, options.fat_foreign_below, threads);
  }

  for (std::size_t c = 0; c < cols.size(); ++c) {
    FatTable& t = fat.get_or_add(cols[c].fap);
    FatMeshEntry e;
    e.borders = cols[c].borders;
    const std::size_t n = e.intervals();
    if (options.fat_fit != FatFitMethod::kPaper) {
      e.vertices = std::move(lsq.vertices[c]);
      e.displacements = std::move(lsq.displacements[c]);
      if (!e.vertices.empty()) t.meshes.push_back(std::move(e));
      continue;
    }
    for (std::uint32_t v : support[c]) {
      auto it = result[c].find(v);
      if (it == result[c].end()) continue;
      e.vertices.push_back(v);
      e.displacements.insert(e.displacements.end(), it->second.begin(),
                             it->second.begin() + static_cast<std::ptrdiff_t>(n));
    }
    if (!e.vertices.empty()) t.meshes.push_back(std::move(e));
  }
  // Eyeballs turn rigidly about their centres (FaceDefTransform), yaw about the eye's own
  // y' axis and pitch about its x' (EyeInfo::axes: the head's y and x unless fitted).
  for (const EyeInfo& eye : eyes) {
    const SubMesh& sm = mesh.submeshes[static_cast<std::size_t>(eye.submesh)];
    for (const auto& [fap, axis] : {std::pair{eye.yaw_fap, glm::normalize(eye.axes[1])},
                                    std::pair{eye.pitch_fap, glm::normalize(eye.axes[0])}}) {
      bool moves = false;
      for (const FapFrame& fr : faps.frames) moves = moves || (fr.has(fap) && fr.get(fap) != 0);
      if (!moves) continue;
      FatRigidEntry r;
      r.first_vertex = sm.first_vertex;
      r.vertex_count = sm.vertex_count;
      r.pivot = eye.centre;
      r.axis = axis;
      r.angle_per_unit = 1.f;
      fat.get_or_add(fap).rigids.push_back(r);
    }
  }
  // Drop tables left empty.
  fat.tables.erase(
      std::remove_if(fat.tables.begin(), fat.tables.end(),
                     [](const FatTable& t) { return t.meshes.empty() && t.rigids.empty(); }),
      fat.tables.end());
  seconds.fat_fit += since(t_start);
  return fat;
}

}  // namespace fapstream
