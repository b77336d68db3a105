// FAP values fitted through the FAT (analysis.hpp, FapMeshFit): the encoder knows the table
// the decoder will apply, so each frame's FAPs can be moved to the values whose deformation
// is nearest the source mesh. All the work is in the FAT's column space (one column per
// (table, entry, interval)): the mesh error is quadratic in the interval weights, so a frame
// costs one projection of its mesh (or of its shape weights) and then a few small solves.
#include <algorithm>
#include <cmath>
#include <mutex>
#include <vector>

#include <Eigen/Dense>
#include <glm/geometric.hpp>

#include "fapstream/common/fat.hpp"
#include "fapstream/encoder/analysis.hpp"

namespace fapstream {

FapMeshFit::FapMeshFit(const FaceModel& model, const FapRefineOptions& options)
    : options_(options) {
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
    Eigen::LDLT<Eigen::MatrixXd> ldlt;
  };
  thread_local Scratch sc;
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
    // Gauss-Newton: H = S^T G S (gathered from G), gradient S^T (G a - b) + the prior's.
    for (std::size_t q = 0; q < free_; ++q) {
      double gr = 0;
      for (std::uint32_t z = sc.nz_first[q]; z < sc.nz_first[q + 1]; ++z)
        gr += sc.nz_val[z] * (sc.ga[sc.nz_col[z]] - b[sc.nz_col[z]]);
      sc.grad[Eigen::Index(q)] = gr;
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
    }
    std::size_t j = 0;
    for (const Table& t : tables_) {
      if (!t.free) continue;
      const auto jj = Eigen::Index(j++);
      const double d = sc.hess(jj, jj);
      sc.hess(jj, jj) = d > 0 ? d * (1 + options_.ridge) : 1;
      if (!(d > 0)) sc.grad[jj] = 0;
      // The prior keeps the FAP's FDP motion (value x FAPU) near the measured one.
      if (options_.prior > 0 && fr.has(t.fap)) {
        const double k = options_.prior * t.unit * t.unit;
        sc.hess(jj, jj) += k;
        sc.grad[jj] += k * (double(fr.get(t.fap)) - double(measured.get(t.fap)));
      }
    }
    sc.ldlt.compute(sc.hess);
    sc.step = sc.ldlt.solve(-sc.grad);
    if (!sc.step.allFinite()) break;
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
