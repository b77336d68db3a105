// FAP values fitted through the FAT (analysis.hpp, FapMeshFit): the encoder knows the table
// the decoder will apply, so each frame's FAPs can be moved to the values whose deformation
// is nearest the source mesh. All the work is in the FAT's column space (one column per
// (table, entry, interval)): the mesh error is quadratic in the interval weights, so a frame
// costs one projection of its mesh (or of its shape weights) and then a few small solves.
#include <algorithm>
#include <atomic>
#include <bit>
#include <cmath>
#include <mutex>
#include <vector>

#include <Eigen/Dense>
#include <glm/geometric.hpp>

#include "fapstream/common/fat.hpp"
#include "fapstream/encoder/analysis.hpp"

namespace fapstream {

namespace {

std::atomic<std::uint64_t> g_fit_ids{0};

// A factorised H = S^T G S (+ ridge and prior) for one interval pattern (refine's cache).
struct Factor {
  std::uint64_t hash = 0, used = 0;
  std::vector<std::uint32_t> key;  // the pattern: nonzeros of d a / d P, FAPs present
  std::vector<char> dead;          // per free FAP: moves no vertex (its gradient is zeroed)
  Eigen::LDLT<Eigen::MatrixXd> ldlt;
};
constexpr std::size_t kFactorCache = 32;  // patterns kept per thread

}  // namespace

FapMeshFit::FapMeshFit(const FaceModel& model, const FapRefineOptions& options)
    : options_(options), id_(++g_fit_ids) {
  const Fat& fat = model.fat;
  const std::size_t nv = model.mesh.vertex_count();
  by_vertex_.resize(nv);
  rigid_.assign(nv, 0);
  for (const FatTable& t : fat.tables)
    for (const FatRigidEntry& r : t.rigids) {
      const std::size_t end =
          std::min<std::size_t>(nv, std::size_t{r.first_vertex} + r.vertex_count);
      for (std::size_t v = r.first_vertex; v < end; ++v) rigid_[v] = 1;
    }
  for (std::size_t t = 0; t < fat.tables.size(); ++t) {
    const FatTable& tab = fat.tables[t];
    Table out;
    out.fap = tab.fap;
    out.unit = model.fapu.unit_of_fap(tab.fap);
    const FatRange r = fat_range(tab);
    out.covered = r.covered;
    out.lo = float(r.lo);
    out.hi = float(r.hi);
    // Free: every table with mesh entries but the eyeballs' (their angles are the rigid fit's,
    // the gaze a viewer sees) and the head's.
    out.free = !tab.meshes.empty() && !(tab.fap >= 23 && tab.fap <= 26) &&
               !(tab.fap >= 48 && tab.fap <= 50);
    for (const FatMeshEntry& e : tab.meshes) {
      out.entries.push_back({columns_, e.borders});
      for (std::size_t k = 0; k < e.intervals(); ++k) {
        const std::size_t n = e.intervals();
        for (std::size_t i = 0; i < e.vertices.size(); ++i)
          if (e.vertices[i] < nv)
            by_vertex_[e.vertices[i]].push_back(
                {static_cast<std::uint32_t>(columns_ + k),
                 glm::vec3(out.unit * glm::dvec3(e.displacements[i * n + k]))});
      }
      columns_ += e.intervals();
    }
    if (out.free) ++free_;
    tables_.push_back(std::move(out));
  }
  // Gram matrix of the columns over the vertices.
  gram_.assign(columns_ * columns_, 0.0);
  for (const auto& list : by_vertex_)
    for (const auto& [ci, di] : list)
      for (const auto& [cj, dj] : list)
        gram_[std::size_t(cj) * columns_ + ci] +=
            double(di.x) * dj.x + double(di.y) * dj.y + double(di.z) * dj.z;
}

void FapMeshFit::weights(const FapFrame& fr, std::vector<double>& a, std::vector<float>& w) const {
  a.assign(columns_, 0.0);
  for (const Table& t : tables_) {
    if (!fr.has(t.fap)) continue;
    const float p = fr.get(t.fap);
    for (const Entry& e : t.entries) {
      w.assign(e.borders.size() - 1, 0.f);
      fat_interval_weights(e.borders, p, w);
      for (std::size_t k = 0; k < w.size(); ++k) a[e.first + k] = w[k];
    }
  }
}

FapMeshFit::Result FapMeshFit::refine(FapFrame& fr, std::span<const double> b, double yy) const {
  Result res;
  const std::size_t nc = columns_;
  if (b.size() != nc || free_ == 0) return res;
  // Per-thread scratch: a live packet must not allocate (the sizes stay those of one model).
  struct Scratch {
    std::vector<float> w, wp, wm;
    std::vector<double> a, ga, ta, tga;
    std::vector<std::uint32_t> nz_first, nz_col;  // per free FAP, its nonzero d a / d P
    std::vector<double> nz_val;
    Eigen::MatrixXd hess;
    Eigen::VectorXd grad, step;
    std::vector<std::uint32_t> key;
    // Factorised normal equations by interval pattern, for the fit that owns them (id_).
    std::uint64_t owner = 0, clock = 0;
    std::vector<Factor> factors;
  };
  thread_local Scratch sc;
  if (sc.owner != id_) {
    sc.owner = id_;
    sc.factors.clear();
    sc.factors.reserve(kFactorCache);  // no factor moves while the cache fills
  }
  const FapFrame measured = fr;
  const double* g = gram_.data();  // column-major: G(r, c) = g[c * nc + r]
  const Eigen::Map<const Eigen::MatrixXd> gm(g, Eigen::Index(nc), Eigen::Index(nc));
  auto times_gram = [&](const std::vector<double>& x, std::vector<double>& out) {
    out.resize(nc);
    Eigen::Map<Eigen::VectorXd>(out.data(), Eigen::Index(nc)).noalias() =
        gm * Eigen::Map<const Eigen::VectorXd>(x.data(), Eigen::Index(nc));
  };
  // Squared mesh error a^T G a - 2 a^T b + |y|^2 (with G a known), plus the prior.
  auto energy = [&](const std::vector<double>& x, const std::vector<double>& gx,
                    const FapFrame& f) {
    double e = yy;
    for (std::size_t c = 0; c < nc; ++c) e += x[c] * (gx[c] - 2 * b[c]);
    if (options_.prior > 0)
      for (const Table& t : tables_)
        if (t.free && f.has(t.fap)) {
          const double d = (double(f.get(t.fap)) - double(measured.get(t.fap))) * t.unit;
          e += options_.prior * d * d;
        }
    return e;
  };
  weights(fr, sc.a, sc.w);
  times_gram(sc.a, sc.ga);
  res.before = energy(sc.a, sc.ga, fr);
  double e = res.before;
  const auto nfree = static_cast<Eigen::Index>(free_);
  sc.hess.resize(nfree, nfree);
  sc.grad.resize(nfree);
  for (int it = 0; it < options_.iterations; ++it) {
    // d a / d P, nonzero only in the interval holding P of each entry; central difference:
    // borders are whole units and values often sit on them, and the step test below keeps only
    // what lowers the error.
    sc.nz_first.clear();
    sc.nz_col.clear();
    sc.nz_val.clear();
    for (const Table& t : tables_) {
      if (!t.free) continue;
      sc.nz_first.push_back(static_cast<std::uint32_t>(sc.nz_col.size()));
      if (!fr.has(t.fap)) continue;
      const float p = fr.get(t.fap);
      constexpr float h = 0.25f;
      for (const Entry& en : t.entries) {
        const std::size_t n = en.borders.size() - 1;
        sc.wp.assign(n, 0.f);
        sc.wm.assign(n, 0.f);
        fat_interval_weights(en.borders, p + h, sc.wp);
        fat_interval_weights(en.borders, p - h, sc.wm);
        for (std::size_t k = 0; k < n; ++k)
          if (sc.wp[k] != sc.wm[k]) {
            sc.nz_col.push_back(static_cast<std::uint32_t>(en.first + k));
            sc.nz_val.push_back(double(sc.wp[k] - sc.wm[k]) / (2.0 * h));
          }
      }
    }
    sc.nz_first.push_back(static_cast<std::uint32_t>(sc.nz_col.size()));
    // H depends only on which intervals hold the values (and which FAPs are present), so its
    // factor is looked up by that pattern: a live face stays within a few patterns for many
    // frames, and the factorisation is most of a step's cost.
    sc.key.assign(sc.nz_first.begin(), sc.nz_first.end());
    sc.key.insert(sc.key.end(), sc.nz_col.begin(), sc.nz_col.end());
    for (double v : sc.nz_val) {
      const auto u = std::bit_cast<std::uint64_t>(v);
      sc.key.push_back(static_cast<std::uint32_t>(u));
      sc.key.push_back(static_cast<std::uint32_t>(u >> 32));
    }
    for (const Table& t : tables_)
      if (t.free) sc.key.push_back(fr.has(t.fap) ? 1u : 0u);
    std::uint64_t hash = 1469598103934665603ull;  // FNV-1a
    for (std::uint32_t k : sc.key) hash = (hash ^ k) * 1099511628211ull;
    Factor* f = nullptr;
    for (Factor& c : sc.factors)
      if (c.hash == hash && c.key == sc.key) f = &c;
    if (!f) {
      if (sc.factors.size() < kFactorCache) {
        f = &sc.factors.emplace_back();
      } else {
        f = &*std::min_element(sc.factors.begin(), sc.factors.end(),
                               [](const Factor& x, const Factor& y) { return x.used < y.used; });
      }
      f->hash = hash;
      f->key = sc.key;
      // Gauss-Newton: H = S^T G S (gathered from G) + the prior's diagonal.
      for (std::size_t q = 0; q < free_; ++q)
        for (std::size_t r = q; r < free_; ++r) {
          double h = 0;
          for (std::uint32_t z = sc.nz_first[q]; z < sc.nz_first[q + 1]; ++z) {
            const double* col = g + std::size_t(sc.nz_col[z]) * nc;
            for (std::uint32_t y = sc.nz_first[r]; y < sc.nz_first[r + 1]; ++y)
              h += sc.nz_val[z] * sc.nz_val[y] * col[sc.nz_col[y]];
          }
          sc.hess(Eigen::Index(r), Eigen::Index(q)) = h;
          sc.hess(Eigen::Index(q), Eigen::Index(r)) = h;
        }
      f->dead.assign(free_, 0);
      std::size_t j = 0;
      for (const Table& t : tables_) {
        if (!t.free) continue;
        const auto jj = Eigen::Index(j);
        const double d = sc.hess(jj, jj);
        sc.hess(jj, jj) = d > 0 ? d * (1 + options_.ridge) : 1;
        f->dead[j++] = !(d > 0);
        if (options_.prior > 0 && fr.has(t.fap))
          sc.hess(jj, jj) += options_.prior * t.unit * t.unit;
      }
      f->ldlt.compute(sc.hess);
    }
    f->used = ++sc.clock;
    // The gradient S^T (G a - b), zero where the FAP moves nothing, + the prior's.
    {
      std::size_t j = 0;
      for (const Table& t : tables_) {
        if (!t.free) continue;
        double gr = 0;
        for (std::uint32_t z = sc.nz_first[j]; z < sc.nz_first[j + 1]; ++z)
          gr += sc.nz_val[z] * (sc.ga[sc.nz_col[z]] - b[sc.nz_col[z]]);
        if (f->dead[j]) gr = 0;
        // The prior keeps the FAP's FDP motion (value x FAPU) near the measured one.
        if (options_.prior > 0 && fr.has(t.fap))
          gr += options_.prior * t.unit * t.unit *
                (double(fr.get(t.fap)) - double(measured.get(t.fap)));
        sc.grad[Eigen::Index(j++)] = gr;
      }
    }
    sc.step = f->ldlt.solve(-sc.grad);
    if (!sc.step.allFinite()) break;
    // The error is quadratic in the values while they stay in their intervals, so the step
    // lowers it by about -grad.step / 2: below the acceptance margin (a step from the last
    // iteration's minimum) the five trials would move nothing worth a bit, so none is made.
    if (!(-sc.grad.dot(sc.step) > 2e-12 * yy)) break;
    bool better = false;
    for (double scale = 1; scale >= 1.0 / 16 && !better; scale /= 2) {
      FapFrame trial = fr;
      std::size_t q = 0;
      for (const Table& t : tables_) {
        if (!t.free) continue;
        const auto qq = Eigen::Index(q++);
        if (!trial.has(t.fap)) continue;
        float p = trial.get(t.fap) + static_cast<float>(scale * sc.step[qq]);
        // Never further out than the fitted range or the reading: the FAT knows nothing
        // beyond its range, and a reading already outside stays counted as outside.
        if (t.covered) {
          const float m = measured.get(t.fap);
          p = std::clamp(p, std::min(t.lo, m), std::max(t.hi, m));
        }
        trial.set(t.fap, p);
      }
      weights(trial, sc.ta, sc.w);
      times_gram(sc.ta, sc.tga);
      const double e2 = energy(sc.ta, sc.tga, trial);
      // Lower by more than rounding: an exact frame stays as it is.
      if (e2 < e - 1e-12 * yy) {
        e = e2;
        fr = trial;
        sc.a.swap(sc.ta);
        sc.ga.swap(sc.tga);
        better = true;
      }
    }
    if (!better) break;
  }
  res.after = e;
  for (const Table& t : tables_)
    if (t.free && fr.has(t.fap)) {
      const double d = (double(fr.get(t.fap)) - double(measured.get(t.fap))) * t.unit;
      const double v = double(measured.get(t.fap)) * t.unit;
      res.shift2 += d * d;
      res.value2 += v * v;
      ++res.values;
    }
  return res;
}

FapRefineStats refine_faps_in_mesh(const FaceModel& model, FapSequence& faps,
                                   const AnimatedMesh& frames, const FapRefineOptions& options) {
  FapRefineStats stats;
  const std::size_t nv = std::min(model.mesh.vertex_count(), frames.vertex_count());
  const std::size_t nf = std::min(frames.frame_count(), faps.frames.size());
  if (nv != model.mesh.vertex_count() || nf == 0) return stats;
  const FapMeshFit fit(model, options);
  if (fit.columns() == 0 || fit.free_faps() == 0) return stats;
  const auto& by_vertex = fit.by_vertex();
  std::mutex mu;
  double before = 0, after = 0, shift = 0, value = 0;
  std::size_t moved = 0, values = 0;
  parallel_for(nf, std::max(options.threads, 1), [&](std::size_t b0, std::size_t b1) {
    std::vector<glm::vec3> rest(nv);
    std::vector<double> b(fit.columns());
    double sb = 0, sa = 0, ss = 0, sv = 0;
    std::size_t nm = 0, nvals = 0;
    for (std::size_t f = b0; f < b1; ++f) {
      FapFrame& fr = faps.frames[f];
      // The rigid entries first (deform_reference's order): y = source - rigidly turned neutral.
      std::copy(model.mesh.positions.begin(), model.mesh.positions.end(), rest.begin());
      apply_rigid_entries(model, fr, rest, /*head_faps=*/false);
      const auto src = frames.frame(f);
      std::fill(b.begin(), b.end(), 0.0);
      double yy = 0;
      for (std::size_t v = 0; v < nv; ++v) {
        if (by_vertex[v].empty()) continue;
        const glm::dvec3 y = glm::dvec3(src[v]) - glm::dvec3(rest[v]);
        yy += glm::dot(y, y);
        for (const auto& [c, d] : by_vertex[v]) b[c] += glm::dot(glm::dvec3(d), y);
      }
      const FapMeshFit::Result r = fit.refine(fr, b, yy);
      sb += std::max(r.before, 0.0);
      sa += std::max(r.after, 0.0);
      ss += r.shift2;
      sv += r.value2;
      nvals += r.values;
      if (r.after < r.before) ++nm;
    }
    const std::lock_guard<std::mutex> lock(mu);
    before += sb;
    after += sa;
    shift += ss;
    value += sv;
    values += nvals;
    moved += nm;
  });
  const double n = static_cast<double>(nv) * static_cast<double>(nf);
  stats.rms_before = std::sqrt(before / n);
  stats.rms_after = std::sqrt(after / n);
  stats.frames_moved = moved;
  stats.shift_rms = values ? std::sqrt(shift / double(values)) : 0;
  stats.value_rms = values ? std::sqrt(value / double(values)) : 0;
  return stats;
}

}  // namespace fapstream
