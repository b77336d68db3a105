#include "fapstream/encoder/tuning.hpp"

#include <algorithm>
#include <array>
#include <cmath>
#include <vector>

#include <Eigen/Dense>

#include <glm/geometric.hpp>

#include "fapstream/common/fap_table.hpp"
#include "fapstream/common/fat.hpp"
#include "fapstream/protocol/messages.hpp"

namespace fapstream {

double fap_step_motion(const FaceModel& model, int fap, int fap_quant) {
  const FatTable* t = model.fat.find(fap);
  if (!t) return 0;
  const double step = fap_step(fap, fap_quant) * model.fapu.unit_of_fap(fap);
  double worst = 0;
  for (const FatMeshEntry& e : t->meshes)
    for (const glm::vec3& d : e.displacements)
      worst = std::max(worst, static_cast<double>(glm::length(d)) * step);
  const auto& pos = model.mesh.positions;
  for (const FatRigidEntry& r : t->rigids) {
    // A small angle moves a point by about its distance from the pivot times the angle.
    double radius = 0;
    const std::size_t end =
        std::min<std::size_t>(pos.size(), std::size_t{r.first_vertex} + r.vertex_count);
    for (std::size_t v = r.first_vertex; v < end; ++v)
      radius = std::max(radius, static_cast<double>(glm::length(pos[v] - r.pivot)));
    worst = std::max(worst, radius * std::abs(static_cast<double>(r.angle_per_unit)) * step);
  }
  return worst;
}

QuantTuning hold_tuning(const FaceModel& model, int fap_quant, double hold,
                        double max_step_pct_es0) {
  QuantTuning t;
  t.hold = hold;
  check_tuning(t);
  const double es0 = model.fapu.ES0;
  if (!(es0 > 0)) return t;
  // Why: the hold may leave a FAP one step off for many frames; where one step is a visible
  // move of the mesh, plain rounding's half step is the better trade.
  for (int fap = 3; fap <= kNumFaps; ++fap)
    if (fap_step_motion(model, fap, fap_quant) > max_step_pct_es0 / 100.0 * es0)
      t.exempt.set(static_cast<std::size_t>(fap - 1));
  return t;
}

namespace {

// fit_transform, and the mesh metric it fitted (n x n, row-major, FAPs = p.transform.faps) in
// `metric_out` when given.
bool fit_transform_with(CodecParams& p, const FaceModel& model, std::span<const FapFrame> frames,
                        std::vector<double>* metric_out) {
  p.transform = FapTransform{};
  const double es0 = model.fapu.ES0;
  if (p.codec != CodecId::kFapstream || !(es0 > 0) || frames.empty()) return false;
  std::vector<int> faps;
  for (int fap = 3; fap <= kNumFaps; ++fap)
    if (p.mask.test(static_cast<std::size_t>(fap - 1)) && (fap < 48 || fap > 50) &&
        model.fat.find(fap))
      faps.push_back(fap);
  const auto n = static_cast<Eigen::Index>(faps.size());
  if (n < 2) return false;
  // The session's FAP vectors, frame by frame (an absent FAP keeps its last value, as the
  // quantiser does), and their second moment.
  const auto nf = static_cast<Eigen::Index>(frames.size());
  Eigen::MatrixXd held(nf, n);
  for (Eigen::Index t = 0; t < nf; ++t)
    for (Eigen::Index k = 0; k < n; ++k) {
      const FapFrame& fr = frames[static_cast<std::size_t>(t)];
      const int fap = faps[static_cast<std::size_t>(k)];
      held(t, k) = fr.has(fap) ? fr.get(fap) : (t > 0 ? held(t - 1, k) : 0.0);
    }
  const Eigen::MatrixXd second = held.transpose() * held / static_cast<double>(nf);
  // The mesh metric of a FAP change where the session's FAPs are: the FAT is piecewise linear,
  // so its slope depends on the value. Each FAP's values fall in kBins bins (quantiles of the
  // session); the slope at each bin's centre comes from central differences of the FAP's own
  // table, and M = mean over frames of J(f_t)^T J(f_t), J(f_t) taking each FAP's slope at its
  // bin in that frame.
  constexpr int kBins = 5;
  const std::size_t nv = model.mesh.positions.size();
  // The vertices the FAT moves (at most ~8192 of them, every stride-th, estimate their sum:
  // bounded memory and time on a large head); each table is evaluated on its own vertices.
  std::vector<std::uint32_t> touched;
  for (const int fap : faps) {
    const FatTable& t = *model.fat.find(fap);
    for (const FatMeshEntry& e : t.meshes)
      for (const std::uint32_t v : e.vertices)
        if (v < nv) touched.push_back(v);
    for (const FatRigidEntry& r : t.rigids)
      for (std::uint32_t v = r.first_vertex; v < r.first_vertex + r.vertex_count && v < nv; ++v)
        touched.push_back(v);
  }
  std::sort(touched.begin(), touched.end());
  touched.erase(std::unique(touched.begin(), touched.end()), touched.end());
  if (touched.empty()) return false;
  const std::size_t stride = (touched.size() + 8191) / 8192;
  std::vector<std::int32_t> row(nv, -1);
  std::size_t ns = 0;
  for (std::size_t k = 0; k < touched.size(); k += stride)
    row[touched[k]] = static_cast<std::int32_t>(ns++);
  const double weight = static_cast<double>(touched.size()) / static_cast<double>(ns) /
                        static_cast<double>(nv);  // sampled sum -> mean over the mesh
  const auto nb = n * kBins;
  std::vector<std::array<double, kBins>> centre(static_cast<std::size_t>(n));
  for (std::size_t k = 0; k < centre.size(); ++k) {
    const auto col = held.col(static_cast<Eigen::Index>(k));
    std::vector<double> v(col.begin(), col.end());
    std::sort(v.begin(), v.end());
    for (int b = 0; b < kBins; ++b)
      centre[k][static_cast<std::size_t>(b)] =
          v[std::min(v.size() - 1, static_cast<std::size_t>((b + 0.5) / kBins * v.size()))];
  }
  auto bin_of = [&](std::size_t k, double x) {
    int best = 0;
    for (int b = 1; b < kBins; ++b)
      if (std::abs(x - centre[k][static_cast<std::size_t>(b)]) <
          std::abs(x - centre[k][static_cast<std::size_t>(best)]))
        best = b;
    return best;
  };
  // Slope of one table at `value` (model units per FAP unit) into column `col`: its FaceDefMesh
  // entries by central differences of fat_eval, its rotations by those of the turned vertex.
  Eigen::MatrixXd slopes = Eigen::MatrixXd::Zero(3 * static_cast<Eigen::Index>(ns), nb);
  auto add_slope = [&](const FatTable& t, double value, double h, Eigen::Index col) {
    const double unit = model.fapu.unit_of_fap(t.fap);
    for (const FatMeshEntry& e : t.meshes)
      for (std::size_t m = 0; m < e.vertices.size(); ++m) {
        if (e.vertices[m] >= nv || row[e.vertices[m]] < 0) continue;
        const glm::vec3 d = fat_eval(e, m, static_cast<float>(value + h), unit) -
                            fat_eval(e, m, static_cast<float>(value - h), unit);
        for (int c = 0; c < 3; ++c) slopes(3 * row[e.vertices[m]] + c, col) += d[c] / (2 * h);
      }
    for (const FatRigidEntry& r : t.rigids) {
      const auto angle = [&](double x) {
        return static_cast<float>(double(r.angle_per_unit) * x * unit);
      };
      const glm::mat3 rp = axis_angle(r.axis, angle(value + h));
      const glm::mat3 rm = axis_angle(r.axis, angle(value - h));
      for (std::uint32_t v = r.first_vertex; v < r.first_vertex + r.vertex_count && v < nv; ++v) {
        if (row[v] < 0) continue;
        const glm::vec3 q = model.mesh.positions[v] - r.pivot;
        const glm::vec3 d = rp * q - rm * q;
        for (int c = 0; c < 3; ++c) slopes(3 * row[v] + c, col) += d[c] / (2 * h);
      }
    }
  };
  for (Eigen::Index k = 0; k < n; ++k) {
    const FatTable& t = *model.fat.find(faps[static_cast<std::size_t>(k)]);
    const double h = std::max(1.0, 0.05 * std::sqrt(second(k, k)));
    for (int b = 0; b < kBins; ++b)
      add_slope(t, centre[static_cast<std::size_t>(k)][static_cast<std::size_t>(b)], h,
                k * kBins + b);
  }
  const Eigen::MatrixXd gram = slopes.transpose() * slopes * weight;
  Eigen::MatrixXd together = Eigen::MatrixXd::Zero(nb, nb);  // frames with bins (k,a) and (l,b)
  std::vector<Eigen::Index> at(static_cast<std::size_t>(n));
  for (std::size_t t = 0; t < frames.size(); ++t) {
    for (std::size_t k = 0; k < at.size(); ++k)
      at[k] = static_cast<Eigen::Index>(k) * kBins +
              bin_of(k, held(static_cast<Eigen::Index>(t), static_cast<Eigen::Index>(k)));
    for (const Eigen::Index a : at)
      for (const Eigen::Index b : at) together(a, b) += 1;
  }
  Eigen::MatrixXd metric(n, n);
  for (Eigen::Index k = 0; k < n; ++k)
    for (Eigen::Index l = 0; l < n; ++l)
      metric(k, l) = (together.block(k * kBins, l * kBins, kBins, kBins).array() *
                      gram.block(k * kBins, l * kBins, kBins, kBins).array())
                         .sum() /
                     static_cast<double>(frames.size());
  // Why the floor: a FAP combination the linearisation says moves nothing would otherwise get
  // an unbounded step, and the piecewise-linear FAT is not linear that far out. It is absolute
  // (one level of such a combination moves the FAPs by at most kTransformFloorFapUnits at q1),
  // not a share of the trace: a FAT with steep, cancelling columns (the in-span refit) has a
  // trace 500x its median eigenvalue, and a floor scaled by it made every gentle direction's
  // levels finer than the mesh needs (S07 on the default model: 58.8 -> 33.0 bits at equal
  // error, docs/codec.md).
  const double floor = kTransformStepEs0 * es0 / kTransformFloorFapUnits;
  metric.diagonal().array() += floor * floor;
  const Eigen::LLT<Eigen::MatrixXd> llt(metric);
  if (llt.info() != Eigen::Success) return false;
  const Eigen::MatrixXd u = llt.matrixU();
  const Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> es(u * second * u.transpose());
  if (es.info() != Eigen::Success) return false;
  // Largest variance first: the first slots carry the coefficients that move most.
  const Eigen::MatrixXd e = es.eigenvectors().rowwise().reverse();
  const double step = kTransformStepEs0 * p.fap_quant * es0;
  const Eigen::MatrixXd analysis = e.transpose() * u / step;
  const Eigen::MatrixXd basis = analysis.inverse() * double(1 << kTransformShift);
  FapTransform t;
  // Column k moves the FAPs per level of coefficient k, whose second moment in levels^2 is its
  // eigenvalue / step^2. The analysis is the exact inverse of what is sent, so rounding a
  // column by d changes no reconstruction, but it leaks mesh motion |U d|^2 x that moment into
  // the other coefficients, which then cost bits. Each column is rounded to the coarsest power
  // of two whose leak stays under kTransformBasisError of one level's quantisation noise
  // (step^2 / 12): rarely moving coefficients need few bits, the first ones all of theirs.
  // Face Cap q1 / q16: 3,579 / 4,853 -> 3,190 / 2,509 B at equal bits and error (docs/codec.md
  // "The basis in SessionInfo").
  const Eigen::VectorXd lambda = es.eigenvalues().reverse();
  Eigen::MatrixXd rounded(n, n);
  const double unit = double(1 << kTransformShift);
  const double budget = kTransformBasisError * step * step / 12.0;
  for (Eigen::Index k = 0; k < n; ++k) {
    const double moment = std::max(0.0, lambda(k)) / (step * step);  // levels^2
    Eigen::VectorXd col(n), best(n);
    for (Eigen::Index j = 0; j < n; ++j)
      best(j) = std::clamp(std::round(basis(j, k)), -double(kMaxTransformEntry),
                           double(kMaxTransformEntry));
    // Every column keeps kTransformBasisMinBits of its largest entry, so the basis stays
    // invertible and well conditioned whatever its coefficient's moment.
    const double top = basis.col(k).cwiseAbs().maxCoeff();
    const int width = static_cast<int>(std::floor(std::log2(std::max(top, 1.0)))) + 1;
    const int max_shift = std::min(kMaxBasisShift, std::max(0, width - kTransformBasisMinBits));
    for (int sh = 1; sh <= max_shift; ++sh) {
      const double q = std::ldexp(1.0, sh);
      for (Eigen::Index j = 0; j < n; ++j)
        col(j) = std::clamp(std::round(basis(j, k) / q) * q, -double(kMaxTransformEntry),
                            double(kMaxTransformEntry));
      const double added = moment * (u * ((col - basis.col(k)) / unit)).squaredNorm();
      if (added > budget) break;
      best = col;
    }
    rounded.col(k) = best;
  }
  for (Eigen::Index j = 0; j < n; ++j)
    for (Eigen::Index k = 0; k < n; ++k)
      t.basis.push_back(static_cast<std::int32_t>(rounded(j, k)));
  // The encoder analyses with the exact inverse of what the decoder reconstructs with.
  const Eigen::FullPivLU<Eigen::MatrixXd> lu(rounded / double(1 << kTransformShift));
  if (!lu.isInvertible()) return false;
  const Eigen::MatrixXd exact = lu.inverse();
  for (Eigen::Index k = 0; k < n; ++k)
    for (Eigen::Index j = 0; j < n; ++j) t.analysis.push_back(exact(k, j));
  for (const int fap : faps) t.faps.push_back(static_cast<std::uint8_t>(fap));
  p.predict.fill(FapPredictor{});
  for (const int fap : faps) {
    p.intra_max[static_cast<std::size_t>(fap - 1)] = kMaxCoefRange;
    p.inter_max[static_cast<std::size_t>(fap - 1)] = kMaxCoefRange;
  }
  p.transform = std::move(t);
  if (metric_out) {
    metric_out->clear();
    for (Eigen::Index j = 0; j < n; ++j)
      for (Eigen::Index k = 0; k < n; ++k) metric_out->push_back(metric(j, k));
  }
  return true;
}

// Zeroes the basis column and the analysis row of every coefficient that coding `frames` with
// `p` never gives a level (intra or inter): it stays 0 all the same, so every reconstruction is
// unchanged, and its column costs a few bits in SessionInfo instead of ~30 bytes (about half of
// a clip's coefficients: the last ones, whose motion the hold never codes).
void drop_silent_coefficients(CodecParams& p, std::span<const FapFrame> frames,
                              const QuantTuning& tuning) {
  FapTransform& t = p.transform;
  const std::size_t n = t.faps.size();
  std::vector<bool> used(n, false);
  ReconState st;
  std::array<std::int32_t, kNumFaps> levels{};
  for (std::size_t k = 0; k < frames.size(); ++k) {
    reconstruct(p, frames[k], is_intra_index(k, p.intra_period), st, &levels, tuning);
    for (std::size_t c = 0; c < n; ++c)
      if (levels[static_cast<std::size_t>(t.faps[c] - 1)] != 0) used[c] = true;
  }
  for (std::size_t c = 0; c < n; ++c) {
    if (used[c]) continue;
    for (std::size_t j = 0; j < n; ++j) {
      t.basis[j * n + c] = 0;
      t.analysis[c * n + j] = 0;
    }
  }
}

}  // namespace

bool fit_transform(CodecParams& p, const FaceModel& model, std::span<const FapFrame> frames) {
  return fit_transform_with(p, model, frames, nullptr);
}

bool choose_transform(CodecParams& p, const FaceModel& model, std::span<const FapFrame> frames,
                      const QuantTuning& tuning) {
  CodecParams scalar = p;  // fit_codec refits ranges and predictors from scratch
  scalar.transform = FapTransform{};
  scalar.intra_max.fill(0);
  scalar.inter_max.fill(0);
  scalar.predict.fill(FapPredictor{});
  fit_codec(scalar, frames, tuning);
  CodecParams trans = p;
  std::vector<double> metric;
  if (!fit_transform_with(trans, model, frames, &metric)) {
    p = scalar;
    return false;
  }
  // Dropping silent coefficients changes no level, so ranges and predictors stand; only the
  // priors, trained on the bits, are fitted after it.
  fit_codec(trans, frames, tuning, false);
  drop_silent_coefficients(trans, frames, tuning);
  fit_priors(trans, frames, tuning);
  // Each candidate coded once over the clip: its bits, and its error in the fitted metric
  // (mean squared vertex motion between the frames and their reconstruction, model units).
  const std::vector<std::uint8_t>& faps = trans.transform.faps;
  const std::size_t n = faps.size();
  auto trial = [&](const CodecParams& c, double& bits, double& err) {
    FapFrameEncoder enc(c, tuning);
    std::vector<std::uint8_t> out;
    std::vector<double> x(n, 0.0), d(n);
    bits = err = 0;
    for (std::size_t k = 0; k < frames.size(); ++k) {
      enc.encode(frames[k], is_intra_index(k, c.intra_period), out);
      bits += 8.0 * static_cast<double>(out.size());
      for (std::size_t j = 0; j < n; ++j) {
        if (frames[k].has(faps[j])) x[j] = frames[k].get(faps[j]);
        d[j] = enc.reconstructed().get(faps[j]) - x[j];
      }
      for (std::size_t j = 0; j < n; ++j)
        for (std::size_t l = 0; l < n; ++l) err += d[j] * metric[j * n + l] * d[l];
    }
  };
  double bits_s = 0, err_s = 0, bits_t = 0, err_t = 0;
  trial(scalar, bits_s, err_s);
  trial(trans, bits_t, err_t);
  // Each travels in SessionInfo once per session (docs/protocol.md), the transform with its
  // basis: a short clip may not pay that back.
  SessionInfo info;
  info.codec = trans;
  bits_t += 8.0 * static_cast<double>(encode_session_info(info).size());
  info.codec = scalar;
  bits_s += 8.0 * static_cast<double>(encode_session_info(info).size());
  // Why a product: along these codecs' curves halving the RMS error costs about twice the
  // bits, so bits x RMS error compares two points that sit at different errors.
  const bool take = bits_t * std::sqrt(err_t) < bits_s * std::sqrt(err_s);
  p = take ? trans : scalar;
  return take;
}

}  // namespace fapstream
