// The built-in head's geometry and FDPs: a deformed lat-long grid (rows and columns dense on
// the face) with slits cut for the mouth and the eyes, and two UV-sphere eyeballs.
#include <algorithm>
#include <cmath>
#include <string>

#include <glm/geometric.hpp>
#include <glm/vec3.hpp>

#include "builtin_face_internal.hpp"
#include "fapstream/common/builtin_face.hpp"
#include "fapstream/common/error.hpp"
#include "fapstream/common/fapu.hpp"
#include "fapstream/common/fat.hpp"

namespace fapstream {
namespace {

using namespace builtin_detail;
using glm::dvec3;
constexpr double kPi = 3.14159265358979323846;

double sq(double x) { return x * x; }
double gauss2(double x, double y, double sx, double sy) {
  return std::exp(-sq(x / sx) - sq(y / sy));
}
dvec3 dir_of(double th, double ph) {
  return {std::sin(th) * std::sin(ph), std::cos(th), std::sin(th) * std::cos(ph)};
}

// Shape parameters; the seed varies them by a few percent.
struct Params {
  dvec3 o{0.0, 0.012, -0.008};  // origin of the radial parametrisation
  double a, b, c, jaw_narrow;
  double eye_x, eye_y, mouth_y, nose_len, lip_full, mouth_outer_x, brow_h, chin_h, ear_size,
      cheek_h;
  struct Bump {
    dvec3 dir;
    double width, amp;
  };
  Bump cranium[6];
};

Params make_params(std::uint64_t seed) {
  SplitMix rng(seed * 0x9E3779B97F4A7C15ull + 0x1234567ull);
  Params p;
  p.a = 0.074 * (1 + 0.04 * rng.sym());
  p.b = 0.108 * (1 + 0.03 * rng.sym());
  p.c = 0.097 * (1 + 0.03 * rng.sym());
  p.jaw_narrow = 0.16 * (1 + 0.2 * rng.sym());
  p.eye_x = 0.031 * (1 + 0.03 * rng.sym());
  p.eye_y = 0.030 + 0.002 * rng.sym();
  p.mouth_y = -0.030 + 0.0015 * rng.sym();
  p.nose_len = 0.021 * (1 + 0.1 * rng.sym());
  p.lip_full = 0.0055 * (1 + 0.15 * rng.sym());
  p.mouth_outer_x = 0.0245 * (1 + 0.05 * rng.sym());
  p.brow_h = 0.006 * (1 + 0.15 * rng.sym());
  p.chin_h = 0.010 * (1 + 0.15 * rng.sym());
  p.ear_size = 1 + 0.06 * rng.sym();
  p.cheek_h = 0.005 * (1 + 0.2 * rng.sym());
  for (auto& bump : p.cranium) {
    // Somewhere on the upper / back skull, symmetric pairs are not needed there.
    const double th = rng.range(0.2, 1.6), ph = rng.range(kPi * 0.55, kPi * 1.45);
    bump.dir = dir_of(th, ph);
    bump.width = rng.range(0.35, 0.6);
    bump.amp = 0.002 * rng.sym();
  }
  return p;
}

// Skin radius along unit direction d from P.o, without the eye sockets.
double skin_radius(const Params& P, dvec3 d) {
  const double narrow = 1 - P.jaw_narrow * smooth01((-d.y - 0.1) / 0.7);
  const double ax = P.a * narrow;
  double r = 1 / std::sqrt(sq(d.x / ax) + sq(d.y / P.b) + sq(d.z / P.c));
  const dvec3 q = P.o + d * r;
  const double x = q.x, y = q.y, ax_ = std::abs(x);
  const double front = smooth01(d.z / 0.45);
  double h = 0;
  // Nose: a ridge from the nose-lip junction (9.15) over the tip up to the bridge.
  const double y_b = P.mouth_y + 0.020, y_t = y_b + 0.010, y_r = P.eye_y + 0.004;
  double H = 0;
  if (y < y_b - 0.005) {
    H = 0;
  } else if (y < y_b) {
    H = 0.12 * P.nose_len * smooth01((y - (y_b - 0.005)) / 0.005);
  } else if (y < y_t) {
    const double t = (y - y_b) / (y_t - y_b);
    H = P.nose_len * (0.12 + 0.88 * (1 - sq(1 - t)));
  } else if (y < y_r) {
    H = P.nose_len * (1 - 0.8 * (y - y_t) / (y_r - y_t));
  } else {
    H = 0.2 * P.nose_len * (1 - smooth01((y - y_r) / 0.012));
  }
  const double sx =
      y < y_t ? 0.0095 : 0.0085 - 0.002 * std::clamp((y - y_t) / (y_r - y_t), 0.0, 1.0);
  h += H * std::exp(-sq(x / sx));
  h += 0.0075 * gauss2(ax_ - 0.0125, y - (y_b + 0.0035), 0.0055, 0.0045);  // nostril wings
  // Lips, the muzzle under them, chin, brows, cheekbones.
  h += P.lip_full * std::exp(-sq(sq(x / 0.021)) - sq((y - (P.mouth_y + 0.0045)) / 0.0055));
  h += 1.1 * P.lip_full * std::exp(-sq(sq(x / 0.019)) - sq((y - (P.mouth_y - 0.0055)) / 0.006));
  h += 0.010 * gauss2(x, y - (P.mouth_y - 0.003), 0.034, 0.03);
  h += P.chin_h * gauss2(x, y + 0.064, 0.016, 0.011);
  h += P.brow_h * gauss2(ax_ - P.eye_x, y - (P.eye_y + 0.017), 0.019, 0.0065);
  h += 0.004 * gauss2(ax_ - P.eye_x, y - (P.eye_y + 0.012), 0.03, 0.012);
  h += P.cheek_h * gauss2(ax_ - 0.045, y - (P.eye_y - 0.03), 0.016, 0.012);
  r += h * front;
  // Ears: a shell on each side with a hollow (concha).
  const double side = smooth01((std::abs(d.x) - 0.55) / 0.35);
  if (side > 0) {
    const double yc = P.eye_y - 0.028, zc = -0.010;
    const double e2 = sq((y - yc) / (0.029 * P.ear_size)) + sq((q.z - zc) / (0.014 * P.ear_size));
    r += side * 0.017 * P.ear_size * (1 - smooth01((e2 - 0.55) / 0.45)) *
         (1 - 0.45 * std::exp(-e2 / 0.12));
  }
  for (const auto& bump : P.cranium)
    r += bump.amp * std::exp(-(1 - glm::dot(d, bump.dir)) / sq(bump.width));
  return r;
}

// Direction from P.o to the front skin point at (x, y) (without sockets), by fixed point.
dvec3 aim(const Params& P, double x, double y) {
  dvec3 p{x, y, 0.08};
  for (int k = 0; k < 8; ++k) {
    const dvec3 d = glm::normalize(p - P.o);
    const dvec3 s = P.o + d * skin_radius(P, d);
    p.z = s.z;
  }
  return glm::normalize(p - P.o);
}

// Monotone map [0,1] -> [lo,hi] whose local density follows g (inverse CDF, tabulated).
template <class G>
std::vector<double> spaced(double lo, double hi, int n, G g) {
  constexpr int K = 8192;
  std::vector<double> cdf(K + 1, 0.0);
  for (int k = 1; k <= K; ++k) {
    const double x0 = lo + (hi - lo) * (k - 1) / K, x1 = lo + (hi - lo) * k / K;
    cdf[k] = cdf[k - 1] + 0.5 * (g(x0) + g(x1));
  }
  std::vector<double> out(n + 1);
  int k = 0;
  for (int j = 0; j <= n; ++j) {
    const double t = cdf[K] * j / n;
    while (k < K - 1 && cdf[k + 1] < t) ++k;
    const double f = std::clamp((t - cdf[k]) / (cdf[k + 1] - cdf[k]), 0.0, 1.0);
    out[j] = lo + (hi - lo) * (k + f) / K;
  }
  out[0] = lo;
  out[n] = hi;
  return out;
}

struct EyeFrame {  // one eye's aperture in grid angles (left eye; right = mirrored phi)
  double theta, phi_c, half_w, half_v, h0;
  int i_in, i_out;  // corner columns (left eye)
  dvec3 centre;     // eyeball centre
  dvec3 lid_r;      // lid ellipsoid radii about the centre
};

double aperture(const EyeFrame& e, double u) {
  const double t = 1 - u * u;
  return t <= 0 ? 0 : e.h0 * std::pow(t, 0.75);
}

// Outer intersection of the ray P.o + t d with the lid ellipsoid (closest approach if none).
double lid_hit(const Params& P, const EyeFrame& e, dvec3 centre, dvec3 d) {
  const dvec3 oc = (P.o - centre) / e.lid_r, dd = d / e.lid_r;
  const double A = glm::dot(dd, dd), B = glm::dot(oc, dd), C = glm::dot(oc, oc) - 1;
  const double disc = B * B - A * C;
  return disc > 0 ? (-B + std::sqrt(disc)) / A : -B / A;
}

struct GridRef {
  int j, i;
  int copy;  // 0 grid vertex, 1 lower-lip copy, 2 lower-lid copy
};

class Builder {
 public:
  Builder(std::uint32_t n, std::uint64_t seed) : P_(make_params(seed)), budget_(n) {}
  BuiltinFace build();

 private:
  std::uint32_t vid(int j, int i) const {
    if (j == 0) return 0;
    if (j == nt_) return 1 + std::uint32_t(nt_ - 1) * std::uint32_t(np_);
    return 1 + std::uint32_t(j - 1) * std::uint32_t(np_) + std::uint32_t(((i % np_) + np_) % np_);
  }
  bool in_mouth_slit(int i) const { return i > np_ - i_mc_ && i < i_mc_; }
  int eye_of_slit(int i) const {  // -1, 0 left, 1 right: interior columns of an eye slit
    if (i > E_.i_in && i < E_.i_out) return 0;
    if (i > np_ - E_.i_out && i < np_ - E_.i_in) return 1;
    return -1;
  }
  std::uint32_t ref(GridRef r) const {
    if (r.copy == 1) return mouth_dup_.at(std::size_t(r.i));
    if (r.copy == 2) return eye_dup_.at(std::size_t(r.i));
    return vid(r.j, r.i);
  }
  GridRef mirror(GridRef r) const { return {r.j, (np_ - r.i) % np_, r.copy}; }
  glm::dvec3 pos(GridRef r) const { return glm::dvec3(face_.model.mesh.positions[ref(r)]); }
  // Grid point whose direction from o is nearest to d, rows in [j0, j1], left half or centre.
  GridRef nearest(dvec3 d, int j0 = 1, int j1 = -1) const;
  int row_nearest_y(int i, double y, int j0, int j1, int copy = 0) const;
  int col_nearest_x(int j, double x, int i0, int i1, int copy = 0) const;
  void make_grid();
  void make_eyeball(int eye);
  void pick_fdps();
  void set(const char* id, GridRef r) { model().fdps.set(*FdpId::parse(id), ref(r)); }
  void set2(const char* left, const char* right, GridRef r) {
    set(left, r);
    set(right, mirror(r));
  }
  FaceModel& model() { return face_.model; }

  Params P_;
  std::uint32_t budget_;
  BuiltinFace face_;
  Geometry geo_;
  int nt_ = 0, np_ = 0, j_m_ = 0, i_mc_ = 0, i_mo_ = 0, i0_ = 0;
  std::vector<double> theta_, phi_;
  EyeFrame E_{};
  std::vector<std::uint32_t> mouth_dup_, eye_dup_;  // by column; ~0u where none
  int eye_rings_ = 0, eye_cols_ = 0;
  std::array<std::uint32_t, 2> pupil_{};
  int eye_j_ = 0;         // row of the eye slits
  double IRISD_ = 0.012;  // neutral lid opening, sets the iris size
};

GridRef Builder::nearest(dvec3 d, int j0, int j1) const {
  if (j1 < 0) j1 = nt_ - 1;
  GridRef best{j0, i0_, 0};
  double best_c = -2;
  for (int j = j0; j <= j1; ++j)
    for (int i = i0_; i <= np_; ++i) {
      const GridRef r{j, i % np_, 0};
      const double c = glm::dot(glm::normalize(pos(r) - P_.o), d);
      if (c > best_c) best_c = c, best = r;
    }
  return best;
}

int Builder::row_nearest_y(int i, double y, int j0, int j1, int copy) const {
  int best = j0;
  for (int j = j0; j <= j1; ++j)
    if (std::abs(pos({j, i, copy}).y - y) < std::abs(pos({best, i, copy}).y - y)) best = j;
  return best;
}

int Builder::col_nearest_x(int j, double x, int i0, int i1, int copy) const {
  int best = i0;
  for (int i = i0; i <= i1; ++i)
    if (std::abs(pos({j, i, copy}).x - x) < std::abs(pos({j, best, copy}).x - x)) best = i;
  return best;
}

void Builder::make_grid() {
  // Budget: two eyeballs of ~2% each (at least 120 vertices), the rest is skin.
  const std::uint32_t eye_budget = std::clamp<std::uint32_t>(budget_ / 50, 120, 40000);
  eye_cols_ = std::max(12, int(std::lround(std::sqrt(2.0 * eye_budget) / 2)) * 2);
  eye_rings_ = std::max(5, int(eye_budget / std::uint32_t(eye_cols_)));
  const double skin = double(budget_) - 2.0 * (eye_rings_ * eye_cols_ + 2);
  np_ = std::max(40, int(std::lround(std::sqrt(skin * 1.7) / 2)) * 2);
  nt_ = std::max(24, int(std::lround(skin / np_)) + 1);
  i0_ = np_ / 2;

  // Feature angles on the smooth skin decide where the grid is dense.
  const dvec3 d_eye = aim(P_, P_.eye_x, P_.eye_y), d_mouth = aim(P_, 0, P_.mouth_y);
  const double th_e = std::acos(d_eye.y), ph_e = std::atan2(d_eye.x, d_eye.z);
  const double th_m = std::acos(d_mouth.y);
  auto G = [](double x, double s) { return std::exp(-sq(x / s)); };
  theta_ = spaced(0, kPi, nt_, [&](double t) {
    const double band = smooth01((t - 0.65) / 0.15) * (1 - smooth01((t - 2.7) / 0.15));
    return 0.35 + 0.9 * band + 2.2 * G(t - th_e, 0.08) + 2.2 * G(t - th_m, 0.09);
  });
  const auto half = spaced(0, kPi, np_ / 2, [&](double p) {
    return 0.45 + 1.3 * G(p, 0.55) + 1.2 * G(p - ph_e, 0.14) + 0.6 * G(p - kPi / 2, 0.25);
  });
  phi_.assign(std::size_t(np_), 0.0);
  for (int k = 0; k <= np_ / 2; ++k) {
    phi_[std::size_t(i0_ + k) % std::size_t(np_)] = k == np_ / 2 ? -kPi : half[std::size_t(k)];
    if (k > 0 && k < np_ / 2) phi_[std::size_t(i0_ - k)] = -half[std::size_t(k)];
  }
  auto nearest_row = [&](double th) {
    int best = 1;
    for (int j = 1; j < nt_; ++j)
      if (std::abs(theta_[std::size_t(j)] - th) < std::abs(theta_[std::size_t(best)] - th))
        best = j;
    return best;
  };
  auto nearest_col = [&](double ph) {
    int best = i0_;
    for (int i = i0_; i < np_; ++i)
      if (std::abs(phi_[std::size_t(i)] - ph) < std::abs(phi_[std::size_t(best)] - ph)) best = i;
    return best;
  };
  j_m_ = nearest_row(th_m);
  const double x_ic = P_.mouth_outer_x - 0.006;  // inner corner 2.4: 6 mm inside 8.3
  i_mc_ = nearest_col(std::atan2(aim(P_, x_ic, P_.mouth_y).x, aim(P_, x_ic, P_.mouth_y).z));
  i_mc_ = std::max(i_mc_, i0_ + 2);
  i_mo_ = std::max(nearest_col(std::atan2(aim(P_, P_.mouth_outer_x, P_.mouth_y).x,
                                          aim(P_, P_.mouth_outer_x, P_.mouth_y).z)),
                   i_mc_ + 2);  // a column between the corners takes their shear

  // Eye aperture: corners on columns, centre on the snapped row, h0 found so the lid margin
  // sits 6 mm above/below the eye centre (IRISD0 ~ 12 mm, lids tangent to the iris).
  E_.theta = theta_[std::size_t(nearest_row(th_e))];
  const int j_e = nearest_row(th_e);
  const double half_w = 0.0125;
  auto col_at = [&](double x) {
    const dvec3 d = aim(P_, x, P_.eye_y);
    return nearest_col(std::atan2(d.x, d.z));
  };
  E_.i_in = col_at(P_.eye_x - half_w);
  E_.i_out = std::max(col_at(P_.eye_x + half_w), E_.i_in + 3);
  E_.phi_c = 0.5 * (phi_[std::size_t(E_.i_in)] + phi_[std::size_t(E_.i_out)]);
  E_.half_w = 0.5 * (phi_[std::size_t(E_.i_out)] - phi_[std::size_t(E_.i_in)]);
  const dvec3 d_a = dir_of(E_.theta, E_.phi_c);
  const dvec3 P_a = P_.o + d_a * (skin_radius(P_, d_a) - 0.0015);
  E_.lid_r = {0.018, 0.014, 0.014};
  E_.centre = P_a - dvec3(0, 0, E_.lid_r.z);
  {
    double lo = 0.005, hi = 0.2;
    for (int k = 0; k < 60; ++k) {
      const double h = 0.5 * (lo + hi);
      const dvec3 d = dir_of(E_.theta - h, E_.phi_c);
      const double y = (P_.o + d * lid_hit(P_, E_, E_.centre, d)).y - E_.centre.y;
      (y < 0.006 ? lo : hi) = h;
    }
    E_.h0 = 0.5 * (lo + hi);
  }
  E_.half_v = 2.2 * E_.h0;
  geo_.eye_half_width = {float(half_w), float(half_w)};

  // Vertex positions: grid, then the lower-lip and lower-lid copies of the slit rows.
  Mesh& m = model().mesh;
  const std::uint32_t n_grid = 2 + std::uint32_t(nt_ - 1) * std::uint32_t(np_);
  m.positions.resize(n_grid);
  geo_.info.resize(n_grid);
  auto place = [&](int j, int i, int copy, SkinInfo& info) {
    double th = theta_[std::size_t(j)];
    double ph = j == 0 || j == nt_ ? 0.0 : phi_[std::size_t(i)];
    info.mouth_lower = copy == 1 || j > j_m_;
    // Eye warp: opens the almond aperture by pushing the rows apart; identity at the edges.
    int eye = -1;
    double u = 0;
    for (int e = 0; e < 2 && j > 0 && j < nt_; ++e) {
      const double pc = e == 0 ? E_.phi_c : -E_.phi_c;
      const double uu = (ph - pc) / E_.half_w * (e == 0 ? 1 : -1);  // +1 = outer corner
      const double dv = th - E_.theta;
      if (std::abs(uu) < 1.6 && std::abs(dv) < 1.6 * E_.half_v) eye = e, u = uu;
      if (std::abs(uu) < 1 && std::abs(dv) < E_.half_v) {
        const double h = aperture(E_, uu);
        const bool up = copy != 2 && dv <= 0;
        const double a = std::abs(dv);
        th = E_.theta + (up ? -1 : 1) * (h + a * (E_.half_v - h) / E_.half_v);
      }
    }
    dvec3 d = dir_of(th, ph);
    double r = skin_radius(P_, d);
    if (eye >= 0) {
      const dvec3 c = eye == 0 ? E_.centre : dvec3(-E_.centre.x, E_.centre.y, E_.centre.z);
      const double v = (th - E_.theta) / E_.half_v;
      const double e = std::sqrt(u * u + v * v);
      const double w = 1 - smooth01((e - 0.7) / 0.55);
      if (w > 0) r = r + w * (lid_hit(P_, E_, c, d) - r);
      info.eye = std::int8_t(eye);
      info.eye_upper = copy != 2 && (j < j_e || (j == j_e && copy == 0));
      info.eye_u = float(std::clamp(u, -1.6, 1.6));
      info.eye_v = float(v);
    }
    return glm::vec3(P_.o + d * r);
  };
  for (int j = 0; j <= nt_; ++j)
    for (int i = 0; i < np_; ++i) {
      if ((j == 0 || j == nt_) && i > 0) break;
      const std::uint32_t v = vid(j, i);
      m.positions[v] = place(j, i, 0, geo_.info[v]);
    }
  mouth_dup_.assign(std::size_t(np_), ~0u);
  eye_dup_.assign(std::size_t(np_), ~0u);
  for (int i = 0; i < np_; ++i) {
    if (in_mouth_slit(i)) {
      mouth_dup_[std::size_t(i)] = std::uint32_t(m.positions.size());
      geo_.info.emplace_back();
      m.positions.push_back(place(j_m_, i, 1, geo_.info.back()));
    }
    if (eye_of_slit(i) >= 0) {
      eye_dup_[std::size_t(i)] = std::uint32_t(m.positions.size());
      geo_.info.emplace_back();
      m.positions.push_back(place(j_e, i, 2, geo_.info.back()));
    }
  }
  // Eyelids vertical: the lower-lid FDP (3.3 / 3.4, the copy at the centre column) goes exactly
  // below the upper one (same x and z), on the lid ellipsoid (mirror height about the eyeball
  // centre). The rays from o fan out, so the copy sits ~0.2 mm behind; a smooth compact bump
  // over the lower lid carries the shift, 1 at the FDP.
  {
    const int i_c = col_nearest_x(j_e, E_.centre.x, E_.i_in + 1, E_.i_out - 1);
    for (int e = 0; e < 2; ++e) {
      const int i = e == 0 ? i_c : (np_ - i_c) % np_;
      const std::uint32_t up = vid(j_e, i), lo = eye_dup_.at(std::size_t(i));
      const double cy = E_.centre.y;
      const dvec3 target(m.positions[up].x, 2 * cy - m.positions[up].y, m.positions[up].z);
      const dvec3 delta = target - dvec3(m.positions[lo]);
      const SkinInfo at = geo_.info[lo];
      auto bump = [](double x) { return x >= 1 ? 0.0 : sq(1 - x * x); };
      for (std::size_t v = 0; v < m.positions.size(); ++v) {
        const SkinInfo& si = geo_.info[v];
        if (si.eye != e || si.eye_upper) continue;
        const double w = v == lo ? 1.0
                                 : bump(std::abs(si.eye_u - at.eye_u) / 0.7) *
                                       bump(std::abs(si.eye_v - at.eye_v) / 0.6);
        if (w > 0) m.positions[v] = glm::vec3(dvec3(m.positions[v]) + w * delta);
      }
    }
  }
  // Triangles, counter-clockwise seen from outside; the band under a slit row uses copies.
  auto top = [&](int j, int i) {
    i = ((i % np_) + np_) % np_;
    if (j == j_m_ && in_mouth_slit(i)) return mouth_dup_[std::size_t(i)];
    if (j == j_e && eye_of_slit(i) >= 0) return eye_dup_[std::size_t(i)];
    return vid(j, i);
  };
  for (int j = 0; j < nt_; ++j)
    for (int i = 0; i < np_; ++i) {
      const std::uint32_t a = top(j, i), b = top(j, i + 1), c = vid(j + 1, i + 1),
                          d = vid(j + 1, i);
      if (j == 0) {
        m.triangles.push_back({a, d, c});
      } else if (j == nt_ - 1) {
        m.triangles.push_back({a, c, b});
      } else {
        m.triangles.push_back({a, d, c});
        m.triangles.push_back({a, c, b});
      }
    }
  m.submeshes.push_back(
      {"skin", 0, std::uint32_t(m.positions.size()), 0, std::uint32_t(m.triangles.size())});
  eye_j_ = j_e;
}

void Builder::make_eyeball(int eye) {
  Mesh& m = model().mesh;
  const dvec3 c = eye == 0 ? E_.centre : dvec3(-E_.centre.x, E_.centre.y, E_.centre.z);
  const double R = E_.lid_r.z - 0.002;
  // Rings: pupil edge, iris edge (the iris is as wide as the neutral lid opening), then even.
  const double iris = std::min(0.9 * R, 0.5 * IRISD_);
  std::vector<double> alpha{std::asin(iris / 3 / R), std::asin(iris / R)};
  for (int k = 1; k < eye_rings_ - 1; ++k)
    alpha.push_back(alpha[1] + (kPi - alpha[1]) * k / (eye_rings_ - 1));
  const std::uint32_t first = std::uint32_t(m.positions.size()),
                      first_t = std::uint32_t(m.triangles.size());
  m.positions.push_back(glm::vec3(c + dvec3(0, 0, R)));  // pupil centre (3.5 / 3.6)
  for (double a : alpha)
    for (int k = 0; k < eye_cols_; ++k) {
      const double b = 2 * kPi * k / eye_cols_;
      m.positions.push_back(glm::vec3(
          c + R * dvec3(std::sin(a) * std::cos(b), std::sin(a) * std::sin(b), std::cos(a))));
    }
  m.positions.push_back(glm::vec3(c - dvec3(0, 0, R)));
  const std::uint32_t back = std::uint32_t(m.positions.size()) - 1;
  const int rings = int(alpha.size());
  auto at = [&](int ring, int k) {
    return first + 1 + std::uint32_t(ring * eye_cols_ + (k % eye_cols_));
  };
  auto add = [&](std::uint32_t a, std::uint32_t b, std::uint32_t d) {
    // Orientation from geometry: the normal must point away from the centre.
    const dvec3 pa(m.positions[a]), pb(m.positions[b]), pd(m.positions[d]);
    const dvec3 n = glm::cross(pb - pa, pd - pa);
    if (glm::dot(n, (pa + pb + pd) / 3.0 - c) < 0) std::swap(b, d);
    m.triangles.push_back({a, b, d});
  };
  for (int k = 0; k < eye_cols_; ++k) {
    add(first, at(0, k), at(0, k + 1));
    for (int r = 0; r + 1 < rings; ++r) {
      add(at(r, k), at(r + 1, k), at(r + 1, k + 1));
      add(at(r, k), at(r + 1, k + 1), at(r, k + 1));
    }
    add(back, at(rings - 1, k + 1), at(rings - 1, k));
  }
  m.submeshes.push_back({eye == 0 ? "left_eye" : "right_eye", first,
                         std::uint32_t(m.positions.size()) - first, first_t,
                         std::uint32_t(m.triangles.size()) - first_t});
  pupil_[std::size_t(eye)] = first;
  face_.rig.eye_centre[std::size_t(eye)] = glm::vec3(c);
  face_.rig.eye_radius[std::size_t(eye)] = float(R);
}

void Builder::pick_fdps() {
  const int j_e = eye_j_;
  // Mouth: the slit row holds the inner contour; corners are the slit's end columns.
  set("2.2", {j_m_, i0_, 0});
  set("2.3", {j_m_, i0_, 1});
  set2("2.4", "2.5", {j_m_, i_mc_, 0});
  set2("8.3", "8.4", {j_m_, i_mo_, 0});
  const double x_ic = pos({j_m_, i_mc_, 0}).x, x_oc = pos({j_m_, i_mo_, 0}).x;
  const int i_mid = col_nearest_x(j_m_, 0.5 * x_ic, i0_ + 1, i_mc_ - 1);
  set2("2.6", "2.7", {j_m_, i_mid, 0});
  set2("2.8", "2.9", {j_m_, i_mid, 1});
  const double y_m = pos({j_m_, i0_, 0}).y;
  set("8.1", {row_nearest_y(i0_, y_m + 0.0085, 1, j_m_ - 1), i0_, 0});
  set("8.2", {row_nearest_y(i0_, y_m - 0.011, j_m_ + 1, nt_ - 1), i0_, 0});
  auto aim_ = [&](double x, double y) { return aim(P_, x, y); };
  set2("8.5", "8.6", nearest(aim_(0.5 * x_oc, y_m + 0.0075), 1, j_m_ - 1));
  set2("8.7", "8.8", nearest(aim_(0.5 * x_oc, y_m - 0.0095), j_m_ + 1));
  set2("8.10", "8.9", nearest(aim_(0.005, y_m + 0.009), 1, j_m_ - 1));
  // Chin and jaw.
  const int j_chin = row_nearest_y(i0_, -0.077, j_m_ + 1, nt_ - 1);
  set("2.1", {j_chin, i0_, 0});
  set("2.10", {row_nearest_y(i0_, -0.062, j_m_ + 1, j_chin - 1), i0_, 0});
  set2("2.11", "2.12", nearest(aim_(0.016, -0.068), j_m_ + 1));
  set2("2.13", "2.14", nearest(glm::normalize(dvec3(0.058, -0.045, 0.005) - P_.o), j_m_ + 1));
  // Eyes: margins on the slit row, corners at its ends, outer lid points one band away.
  const int i_c = col_nearest_x(j_e, E_.centre.x, E_.i_in + 1, E_.i_out - 1);
  set2("3.1", "3.2", {j_e, i_c, 0});
  set2("3.3", "3.4", {j_e, i_c, 2});
  set2("3.7", "3.12", {j_e, E_.i_out, 0});
  set2("3.11", "3.8", {j_e, E_.i_in, 0});
  const double y31 = pos({j_e, i_c, 0}).y, y33 = pos({j_e, i_c, 2}).y;
  set2("3.13", "3.14", {row_nearest_y(i_c, y31 + 0.004, 1, j_e - 1), i_c, 0});
  set2("3.9", "3.10", {row_nearest_y(i_c, y33 - 0.004, j_e + 1, j_m_ - 1), i_c, 0});
  model().fdps.set(*FdpId::parse("3.5"), pupil_[0]);
  model().fdps.set(*FdpId::parse("3.6"), pupil_[1]);
  // Brows, cheeks.
  set2("4.1", "4.2", nearest(aim_(P_.eye_x - 0.017, P_.eye_y + 0.015), 1, j_e - 1));
  set2("4.3", "4.4", nearest(aim_(P_.eye_x + 0.001, P_.eye_y + 0.0205), 1, j_e - 1));
  set2("4.5", "4.6", nearest(aim_(P_.eye_x + 0.019, P_.eye_y + 0.014), 1, j_e - 1));
  set2("5.1", "5.2", nearest(aim_(0.043, y_m + 0.008)));
  set2("5.3", "5.4", nearest(aim_(0.045, P_.eye_y - 0.03), j_e + 1));
  // Nose: tip = the front-most point of the midline between the eyes and the mouth.
  int j_tip = j_e;
  for (int j = j_e; j < j_m_; ++j)
    if (pos({j, i0_, 0}).z > pos({j_tip, i0_, 0}).z) j_tip = j;
  set("9.3", {j_tip, i0_, 0});
  const double y_b = P_.mouth_y + 0.020, y_tip = pos({j_tip, i0_, 0}).y;
  set("9.15", {row_nearest_y(i0_, y_b, j_tip + 1, j_m_ - 1), i0_, 0});
  set("9.12", {row_nearest_y(i0_, 0.5 * (y_tip + P_.eye_y), j_e, j_tip - 1), i0_, 0});
  set2("9.1", "9.2", nearest(aim_(0.0165, y_b + 0.004), j_e + 1, j_m_ - 1));
  set2("9.5", "9.4", nearest(aim_(0.008, y_b + 0.001), j_e + 1, j_m_ - 1));
  set2("9.7", "9.6", nearest(aim_(0.0075, P_.eye_y - 0.002)));
  set2("9.13", "9.14", nearest(aim_(0.0085, 0.5 * (y_tip + P_.eye_y))));
  // Ears (on the +x side), head.
  const double yc = P_.eye_y - 0.028, zc = -0.010, s = P_.ear_size;
  auto side = [&](double x, double y, double z) {
    return nearest(glm::normalize(dvec3(x, y, z) - P_.o));
  };
  set2("10.1", "10.2", side(0.09, yc + 0.027 * s, zc));
  set2("10.3", "10.4", side(0.09, yc, zc - 0.013 * s));
  set2("10.5", "10.6", side(0.09, yc - 0.027 * s, zc));
  set2("10.7", "10.8", side(0.08, yc - 0.022 * s, zc + 0.006));
  set2("10.9", "10.10", side(0.08, yc + 0.022 * s, zc + 0.006));
  set("11.1", {row_nearest_y(i0_, 0.085, 1, j_e), i0_, 0});
  set2("11.3", "11.2", nearest(aim_(0.04, 0.075), 1, j_e));
  set("11.4", {0, 0, 0});
  set("11.6", {nearest(dvec3(0, 0, -1), 1).j, 0, 0});
  set("7.1", {nearest(glm::normalize(dvec3(0, -0.095, -0.03) - P_.o), j_m_).j, 0, 0});

  geo_.mouth_y = float(y_m);
  geo_.mouth_inner_x = float(x_ic);
  geo_.mouth_outer_x = float(x_oc);
}

BuiltinFace Builder::build() {
  make_grid();
  // The iris is as wide as the lid opening at the centre column (tangent lids).
  {
    const int i_c = col_nearest_x(eye_j_, E_.centre.x, E_.i_in + 1, E_.i_out - 1);
    IRISD_ = pos({eye_j_, i_c, 0}).y - pos({eye_j_, i_c, 2}).y;
  }
  make_eyeball(0);
  make_eyeball(1);
  validate_mesh(model().mesh, "builtin face");
  pick_fdps();
  model().fapu = compute_fapus(fdp_positions(model().fdps, model().mesh.positions));
  // The artist's scene: head turned 15 deg to its left, tipped 10 deg down, at standing height.
  face_.world_rotation =
      axis_angle({0, 1, 0}, float(15 * kPi / 180)) * axis_angle({1, 0, 0}, float(10 * kPi / 180));
  face_.world_translation = {0.02f, 1.60f, 0.05f};
  build_rig(face_, geo_);
  build_fat(face_);
  return std::move(face_);
}

}  // namespace

BuiltinFace make_builtin_face(std::uint32_t vertices, std::uint64_t seed) {
  if (vertices < kBuiltinMinVertices || vertices > kBuiltinMaxVertices)
    throw Error("built-in face: " + std::to_string(vertices) + " vertices is outside " +
                std::to_string(kBuiltinMinVertices) + ".." + std::to_string(kBuiltinMaxVertices));
  return Builder(vertices, seed).build();
}

void to_world(const BuiltinFace& face, std::span<glm::vec3> positions) {
  for (glm::vec3& p : positions) p = face.world_rotation * p + face.world_translation;
}

}  // namespace fapstream
