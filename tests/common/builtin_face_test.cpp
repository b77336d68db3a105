// The built-in face: determinism, FDPs, FAP semantics of the rig, FAT sampling, performance.
#include <gtest/gtest.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstring>
#include <fstream>
#include <map>
#include <random>
#include <set>
#include <sstream>
#include <string>
#include <vector>

#include <glm/geometric.hpp>

#include "fapstream/common/builtin_face.hpp"
#include "fapstream/common/error.hpp"
#include "fapstream/common/fat.hpp"

namespace fapstream {
namespace {

// One shared face per resolution keeps the suite fast.
const BuiltinFace& face4k() {
  static const BuiltinFace f = make_builtin_face(4000, 1);
  return f;
}

glm::vec3 fdp_pos(const BuiltinFace& f, std::string_view id) {
  return f.model.mesh.positions[*f.model.fdps.vertex(id)];
}

std::string fap_point(int fap) {
  const FapInfo& i = fap_info(fap);
  return std::string(i.fdp.empty() ? i.related_fdp : i.fdp);
}

TEST(BuiltinFace, SameSeedSameFaceDifferentSeedDifferentFace) {
  const BuiltinFace a = make_builtin_face(3000, 5), b = make_builtin_face(3000, 5);
  const BuiltinFace c = make_builtin_face(3000, 6);
  ASSERT_EQ(a.model.mesh.positions.size(), b.model.mesh.positions.size());
  EXPECT_EQ(0, std::memcmp(a.model.mesh.positions.data(), b.model.mesh.positions.data(),
                           a.model.mesh.positions.size() * sizeof(glm::vec3)));
  EXPECT_EQ(a.model.mesh.triangles, b.model.mesh.triangles);
  EXPECT_EQ(a.model.fdps.points, b.model.fdps.points);
  // The seed changes proportions by millimetres (and may move a slit end by a column).
  float max_diff = 0;
  for (std::size_t v = 0;
       v < std::min(a.model.mesh.positions.size(), c.model.mesh.positions.size()); ++v)
    max_diff =
        std::max(max_diff, glm::length(a.model.mesh.positions[v] - c.model.mesh.positions[v]));
  EXPECT_GT(max_diff, 5e-4f);

  const FapSequence p1 = make_builtin_performance(a, 3, 25, 9),
                    p2 = make_builtin_performance(a, 3, 25, 9);
  const FapSequence p3 = make_builtin_performance(a, 3, 25, 10);
  ASSERT_EQ(p1.frames.size(), 75u);
  int differing = 0;
  for (std::size_t k = 0; k < p1.frames.size(); ++k) {
    EXPECT_EQ(p1.frames[k].value, p2.frames[k].value);
    EXPECT_EQ(p1.head_translation[k], p2.head_translation[k]);
    differing += p1.frames[k].value != p3.frames[k].value;
  }
  EXPECT_GT(differing, 50);
}

TEST(BuiltinFace, RejectsVertexCountsOutOfRange) {
  EXPECT_THROW(make_builtin_face(1999, 1), Error);
  EXPECT_THROW(make_builtin_face(kBuiltinMaxVertices + 1, 1), Error);
  EXPECT_THROW(make_builtin_performance(face4k(), 0, 25, 1), Error);
  EXPECT_THROW(make_builtin_performance(face4k(), 1, -1, 1), Error);
}

TEST(BuiltinFace, MeshIsValidWithThreePartsAndOutwardTriangles) {
  const BuiltinFace& f = face4k();
  const Mesh& m = f.model.mesh;
  EXPECT_NO_THROW(validate_face_model(f.model, "builtin"));
  ASSERT_EQ(m.submeshes.size(), 3u);
  EXPECT_EQ(m.submeshes[0].name, "skin");
  EXPECT_EQ(m.submeshes[1].name, "left_eye");
  EXPECT_EQ(m.submeshes[2].name, "right_eye");
  std::vector<std::uint32_t> comp;
  EXPECT_EQ(connected_components(m, comp), 3u);
  // Consistently oriented (no directed edge twice) and outward (positive signed volume).
  for (std::size_t s = 0; s < m.submeshes.size(); ++s) {
    SCOPED_TRACE(m.submeshes[s].name);
    const SubMesh& sm = m.submeshes[s];
    std::set<std::pair<std::uint32_t, std::uint32_t>> edges;
    double volume = 0;
    for (std::uint32_t t = sm.first_triangle; t < sm.first_triangle + sm.triangle_count; ++t) {
      const auto& tri = m.triangles[t];
      for (int k = 0; k < 3; ++k)
        EXPECT_TRUE(edges.insert({tri[std::size_t(k)], tri[std::size_t((k + 1) % 3)]}).second);
      const glm::dvec3 a(m.positions[tri[0]]), b(m.positions[tri[1]]), d(m.positions[tri[2]]);
      volume += glm::dot(a, glm::cross(b, d)) / 6;
    }
    EXPECT_GT(volume, 0.0);
    // Open edges only along the mouth and eye slits (skin); eyeballs are closed.
    std::size_t open = 0;
    for (const auto& e : edges) open += !edges.count({e.second, e.first});
    if (s == 0) {
      EXPECT_GT(open, 0u);
      EXPECT_LT(open, 200u);
    } else {
      EXPECT_EQ(open, 0u);
    }
  }
  // Head about 0.2 units tall; eyes ahead of the ears.
  EXPECT_NEAR(fdp_pos(f, "11.4").y - fdp_pos(f, "2.1").y, 0.2, 0.03);
}

TEST(BuiltinFace, FapusAreRealistic) {
  const FapuValues& u = face4k().model.fapu;
  EXPECT_NEAR(u.ES0, 0.062, 0.006);
  EXPECT_NEAR(u.MW0, 0.047, 0.006);
  EXPECT_NEAR(u.MNS0, 0.020, 0.003);
  EXPECT_NEAR(u.ENS0, 0.040, 0.005);
  EXPECT_NEAR(u.IRISD0, 0.012, 0.002);
}

TEST(BuiltinFace, EveryNeededFdpIsOnTheRightPartAndSide) {
  const BuiltinFace& f = face4k();
  std::set<std::string> needed = {"3.5",  "3.6",  "3.1",  "3.3",  "9.15", "2.2",
                                  "8.3",  "8.4",  "7.1",  "11.4", "9.15", "2.1",
                                  "2.13", "2.14", "10.5", "10.6", "11.6"};
  for (int fap : f.supported_faps) needed.insert(fap_point(fap));
  EXPECT_GE(f.model.fdps.points.size(), 75u);
  for (const std::string& id : needed) {
    SCOPED_TRACE(id);
    const auto v = f.model.fdps.vertex(id);
    ASSERT_TRUE(v.has_value());
    const int sub = f.model.mesh.submesh_of_vertex(*v);
    const char* want = id == "3.5" ? "left_eye" : id == "3.6" ? "right_eye" : "skin";
    EXPECT_EQ(f.model.mesh.submeshes[std::size_t(sub)].name, want);
  }
  for (const auto& [id, v] : f.model.fdps.points) {
    SCOPED_TRACE(id.str());
    const float x = f.model.mesh.positions[v].x;
    const char side = fdp_table()[std::size_t(fdp_slot(id))].side;
    if (side == 'L') {
      EXPECT_GT(x, 2e-3f);
    } else if (side == 'R') {
      EXPECT_LT(x, -2e-3f);
    } else {
      EXPECT_NEAR(x, 0.f, 1e-5f);
    }
  }
  // Inner lip points coincide (lips in contact) but are different vertices.
  EXPECT_NE(*f.model.fdps.vertex("2.2"), *f.model.fdps.vertex("2.3"));
  EXPECT_LT(glm::length(fdp_pos(f, "2.2") - fdp_pos(f, "2.3")), 1e-6f);
}

TEST(BuiltinFace, SupportedFapsCoverGroups2To10) {
  std::vector<int> want;
  for (int k = 3; k <= 26; ++k) want.push_back(k);
  for (int k = 31; k <= 42; ++k) want.push_back(k);
  for (int k = 48; k <= 68; ++k) want.push_back(k);
  EXPECT_EQ(face4k().supported_faps, want);
}

// FAP semantics: at value v the FDP moves by v x FAPU along the FAP's direction (2%).
TEST(BuiltinFace, EachTranslationFapMovesItsFdpByValueTimesFapu) {
  const BuiltinFace& f = face4k();
  std::vector<glm::vec3> d(f.model.mesh.vertex_count());
  for (int fap : f.supported_faps) {
    const FapInfo& info = fap_info(fap);
    if (info.motion != FapMotion::kTranslation) continue;
    const auto range = builtin_fap_range(f, fap);
    for (float value : {range[1] / 2, range[0] / 2, range[1]}) {
      if (value == 0.f) continue;
      SCOPED_TRACE(std::string(info.name) + " at " + std::to_string(value));
      builtin_fap_displacement(f, fap, value, d);
      const glm::vec3 want = fap_direction(fap) * float(value * f.model.fapu.unit_of_fap(fap));
      const glm::vec3 got = d[*f.model.fdps.vertex(info.fdp)];
      EXPECT_LE(glm::length(got - want), 0.02f * glm::length(want));
      EXPECT_GT(glm::length(want), 1e-3f);  // a visible motion, > 1 mm
    }
  }
}

TEST(BuiltinFace, EyeballFapsTurnThePupilByValueTimesAu) {
  const BuiltinFace& f = face4k();
  std::vector<glm::vec3> d(f.model.mesh.vertex_count());
  for (int fap : {23, 24, 25, 26}) {
    for (float value : {12000.f, -20000.f}) {
      SCOPED_TRACE(std::to_string(fap) + " at " + std::to_string(value));
      builtin_fap_displacement(f, fap, value, d);
      const int eye = (fap == 23 || fap == 25) ? 0 : 1;
      const std::uint32_t pupil = *f.model.fdps.vertex(eye == 0 ? "3.5" : "3.6");
      const glm::vec3 c = f.rig.eye_centre[std::size_t(eye)];
      const glm::vec3 a = glm::normalize(f.model.mesh.positions[pupil] - c);
      const glm::vec3 b = glm::normalize(f.model.mesh.positions[pupil] + d[pupil] - c);
      const float angle =
          std::atan2(glm::dot(glm::cross(a, b), fap_direction(fap)), glm::dot(a, b));
      EXPECT_NEAR(angle, value * 1e-5f, 0.02f * std::abs(value) * 1e-5f);
      // The eyeball moves rigidly: the skin does not.
      EXPECT_EQ(d[*f.model.fdps.vertex("3.1")], glm::vec3(0.f));
    }
  }
  // Positive yaw turns the gaze to the face's left (+x), positive pitch turns it down.
  builtin_fap_displacement(f, 23, 10000, d);
  EXPECT_GT(d[*f.model.fdps.vertex("3.5")].x, 0.f);
  builtin_fap_displacement(f, 25, 10000, d);
  EXPECT_LT(d[*f.model.fdps.vertex("3.5")].y, 0.f);
}

TEST(BuiltinFace, HeadRotationTurnsAboutFdp71ThenTranslates) {
  const BuiltinFace& f = face4k();
  std::vector<glm::vec3> out(f.model.mesh.vertex_count());
  FapFrame fr;
  fr.set(49, 20000);  // 0.2 rad to the face's left
  fr.set(48, -5000);
  const glm::vec3 T(0.001f, -0.002f, 0.003f);
  pose_builtin_face(f, fr, &T, out);
  const glm::vec3 pivot = fdp_pos(f, "7.1");
  const glm::mat3 R = head_rotation(-5000, 20000, 0);
  for (const char* id : {"9.3", "7.1", "11.4", "3.5"}) {
    SCOPED_TRACE(id);
    const glm::vec3 want = R * (fdp_pos(f, id) - pivot) + pivot + T;
    EXPECT_LT(glm::length(out[*f.model.fdps.vertex(id)] - want), 1e-6f);
  }
  EXPECT_GT(out[*f.model.fdps.vertex("9.3")].x, 0.01f);  // the nose turned to +x
}

TEST(BuiltinFace, RigIsNonLinearButAdditive) {
  const BuiltinFace& f = face4k();
  const std::size_t n = f.model.mesh.vertex_count();
  std::vector<glm::vec3> a(n), b(n), c(n), out(n);
  builtin_fap_displacement(f, 3, 400, a);
  builtin_fap_displacement(f, 3, 800, b);
  float nonlin = 0;
  for (std::size_t v = 0; v < n; ++v) nonlin = std::max(nonlin, glm::length(b[v] - 2.f * a[v]));
  EXPECT_GT(nonlin, 2e-4f);  // the jaw swings: twice the value is not twice the motion
  // Lips: the falloff widens with the value.
  builtin_fap_displacement(f, 4, 100, a);
  builtin_fap_displacement(f, 4, 400, b);
  nonlin = 0;
  for (std::size_t v = 0; v < n; ++v) nonlin = std::max(nonlin, glm::length(b[v] - 4.f * a[v]));
  EXPECT_GT(nonlin, 1e-4f);
  // Fields of different FAPs add up.
  FapFrame fr;
  fr.set(3, 600);
  fr.set(5, -200);
  fr.set(12, 150);
  pose_builtin_face(f, fr, nullptr, out);
  builtin_fap_displacement(f, 3, 600, a);
  builtin_fap_displacement(f, 5, -200, b);
  builtin_fap_displacement(f, 12, 150, c);
  float err = 0;
  for (std::size_t v = 0; v < n; ++v)
    err = std::max(err, glm::length(out[v] - (f.model.mesh.positions[v] + a[v] + b[v] + c[v])));
  EXPECT_LT(err, 1e-6f);
  // MPEG-4: open_jaw does not move the inner lip points; the gap is exactly FAP 5's drop.
  const double unit5 = f.model.fapu.unit_of_fap(5);
  const float gap = out[*f.model.fdps.vertex("2.2")].y - out[*f.model.fdps.vertex("2.3")].y;
  EXPECT_NEAR(gap, 200 * unit5, 1e-7);
  // With the lower lip following the jaw (as the performance drives it) the mouth opens.
  fr.set(5, -1.4f * 600);
  fr.set(52, -1.4f * 600);
  pose_builtin_face(f, fr, nullptr, out);
  EXPECT_GT(out[*f.model.fdps.vertex("2.2")].y - out[*f.model.fdps.vertex("2.3")].y, 0.014f);
}

TEST(BuiltinFace, FatSampledFromTheRigEqualsTheRigAtTheBorders) {
  const BuiltinFace& f = face4k();
  const std::size_t n = f.model.mesh.vertex_count();
  EXPECT_NO_THROW(validate_fat(f.model.fat, n, "builtin"));
  std::vector<glm::vec3> d(n);
  int tables = 0;
  for (int fap : f.supported_faps) {
    SCOPED_TRACE(fap);
    const FatTable* t = f.model.fat.find(fap);
    if (fap >= 48 && fap <= 50) {
      EXPECT_EQ(t, nullptr);
      continue;
    }
    ASSERT_NE(t, nullptr);
    ++tables;
    if (fap >= 23 && fap <= 26) {
      ASSERT_EQ(t->rigids.size(), 1u);
      const int eye = (fap == 23 || fap == 25) ? 0 : 1;
      EXPECT_EQ(t->rigids[0].pivot, f.rig.eye_centre[std::size_t(eye)]);
      EXPECT_EQ(t->rigids[0].axis, glm::normalize(fap_direction(fap)));
      EXPECT_EQ(t->rigids[0].vertex_count,
                f.model.mesh.submeshes[std::size_t(1 + eye)].vertex_count);
      continue;
    }
    ASSERT_EQ(t->meshes.size(), 1u);
    const FatMeshEntry& e = t->meshes[0];
    const double unit = f.model.fapu.unit_of_fap(fap);
    const bool uni = fap_info(fap).unidirectional;
    EXPECT_EQ(e.borders.size(), uni ? 3u : 5u);
    for (std::int32_t border : e.borders) {
      builtin_fap_displacement(f, fap, float(border), d);
      std::vector<bool> in(n, false);
      float err = 0;
      for (std::size_t m = 0; m < e.vertices.size(); ++m) {
        in[e.vertices[m]] = true;
        err = std::max(err, glm::length(fat_eval(e, m, float(border), unit) - d[e.vertices[m]]));
      }
      EXPECT_LT(err, 2e-7f) << "border " << border;
      float outside = 0;
      for (std::size_t v = 0; v < n; ++v)
        if (!in[v]) outside = std::max(outside, glm::length(d[v]));
      EXPECT_LE(outside, float(1e-4 * f.model.fapu.ES0)) << "border " << border;
    }
  }
  EXPECT_EQ(tables, int(f.supported_faps.size()) - 3);
}

TEST(BuiltinFace, ReferenceFatEvaluationMatchesTheRigAtBorderValues) {
  const BuiltinFace& f = face4k();
  const std::size_t n = f.model.mesh.vertex_count();
  FapFrame fr;
  fr.set(3, 600);   // borders: 0, 600, 1200
  fr.set(31, 125);  // borders: -250, -125, 0, 125, 250
  fr.set(12, -150);
  fr.set(19, 540);
  fr.set(23, 17500);
  fr.set(25, -12500);
  fr.set(49, 15000);
  std::vector<glm::vec3> rig(n), fat(n);
  pose_builtin_face(f, fr, nullptr, rig);
  deform_reference(f.model, fr, nullptr, fat);
  float err = 0;
  for (std::size_t v = 0; v < n; ++v) err = std::max(err, glm::length(rig[v] - fat[v]));
  // The FAT leaves out motions below 1e-4 x ES0 (the jaw's far skin), nothing else differs.
  EXPECT_LT(err, float(2e-4 * f.model.fapu.ES0));
  EXPECT_GT(err, 0.f);
}

TEST(BuiltinFace, PerformanceIsSpeechLikeAndInRange) {
  const BuiltinFace& f = face4k();
  const FapSequence seq = make_builtin_performance(f, 10, 25, 1);
  ASSERT_EQ(seq.frames.size(), 250u);
  ASSERT_EQ(seq.head_translation.size(), 250u);
  EXPECT_DOUBLE_EQ(seq.fps, 25.0);
  for (int fap : f.supported_faps) EXPECT_EQ(seq.frames[0].get(fap), 0.f);
  EXPECT_EQ(seq.head_translation[0], glm::vec3(0.f));
  float jaw = 0, blink = 0, yaw = 0, brow = 0, smile = 0, gaze = 0, trans = 0;
  std::size_t most_active = 0;
  for (const FapFrame& fr : seq.frames) {
    std::size_t active = 0;
    for (int fap : f.supported_faps) {
      ASSERT_TRUE(fr.has(fap));
      const float v = fr.get(fap);
      EXPECT_EQ(v, std::round(v));
      const auto r = builtin_fap_range(f, fap);
      EXPECT_GE(v, r[0]);
      EXPECT_LE(v, r[1]);
      const FapInfo& info = fap_info(fap);
      EXPECT_LE(std::abs(v), float(std::max(std::abs(info.i_min), info.i_max) * info.quant_step));
      active += v != 0.f;
    }
    most_active = std::max(most_active, active);
    jaw = std::max(jaw, fr.get(3));
    blink = std::max(blink, fr.get(19));
    yaw = std::max(yaw, std::abs(fr.get(49)));
    brow = std::max(brow, fr.get(33));
    smile = std::max(smile, fr.get(59));
    gaze = std::max(gaze, std::abs(fr.get(23)));
  }
  for (const glm::vec3& t : seq.head_translation) trans = std::max(trans, glm::length(t));
  EXPECT_GT(most_active, 40u);
  EXPECT_GT(jaw, 250.f);  // chin drop > 4.5 mm; the lower lip drops ~1.4x that with its own FAPs
  float lower_lip = 0;
  for (const FapFrame& fr : seq.frames) lower_lip = std::min(lower_lip, fr.get(5));
  EXPECT_LT(lower_lip, -250.f);
  EXPECT_GT(blink, 800.f);
  EXPECT_GT(yaw, 10000.f);
  EXPECT_LE(yaw, 30000.f);
  EXPECT_GT(brow, 80.f);
  EXPECT_GT(smile, 80.f);
  EXPECT_GT(gaze, 5000.f);
  EXPECT_GT(trans, 1e-3f);
  EXPECT_LT(trans, 0.01f);
  EXPECT_EQ(make_builtin_performance(f, 2, 30, 1).frames.size(), 60u);
}

// moved_by(p): the FAPs whose FDP is p (= fdp_points.csv moved_by_faps, checked below).
std::map<std::string, std::set<int>> guarded_points(const BuiltinFace& f) {
  std::map<std::string, std::set<int>> out;
  for (int fap : f.supported_faps)
    if (!fap_info(fap).fdp.empty()) out[std::string(fap_info(fap).fdp)].insert(fap);
  for (const char* id : {"7.1", "11.4", "9.15"}) out[id];  // moved by no FAP
  return out;
}

TEST(BuiltinFace, MovedByIsTheCsvColumn) {
  const std::string csv = std::string(FAPSTREAM_DATA_DIR) + "/mpeg4/fdp_points.csv";
  std::ifstream in(csv);
  if (!in) FAIL() << "missing data: " << csv;
  const BuiltinFace& f = face4k();
  const auto guarded = guarded_points(f);
  const std::set<int> supported(f.supported_faps.begin(), f.supported_faps.end());
  std::string line;
  std::getline(in, line);  // header: id,group,description,side,moved_by_faps,...
  int checked = 0;
  while (std::getline(in, line)) {
    // Fields before moved_by_faps: the description may hold a quoted comma.
    std::vector<std::string> cols;
    std::string cur;
    bool quoted = false;
    for (char c : line) {
      if (c == '"')
        quoted = !quoted;
      else if (c == ',' && !quoted)
        cols.push_back(cur), cur.clear();
      else
        cur += c;
    }
    cols.push_back(cur);
    ASSERT_GE(cols.size(), 5u) << line;
    const auto it = guarded.find(cols[0]);
    if (it == guarded.end()) continue;
    std::set<int> moved;
    std::istringstream ss(cols[4]);
    for (int fap; ss >> fap;)
      if (supported.count(fap)) moved.insert(fap);
    EXPECT_EQ(moved, it->second) << cols[0];
    ++checked;
  }
  EXPECT_EQ(checked, int(guarded.size()));
}

// Every guarded FDP moves by exactly the sum of its own FAPs' motions, whatever else is active;
// 7.1, 11.4 and 9.15 do not move without head FAPs.
TEST(BuiltinFace, FdpsMoveOnlyByTheirOwnFaps) {
  const BuiltinFace& f = face4k();
  const std::size_t n = f.model.mesh.vertex_count();
  const auto guarded = guarded_points(f);
  ASSERT_EQ(guarded.size(), 42u);  // 39 FDPs of supported FAPs + 3
  const FapSequence perf = make_builtin_performance(f, 10, 25, 1);
  std::vector<FapFrame> frames;
  std::mt19937 gen(7);
  for (int k = 0; k < 50; ++k) frames.push_back(perf.frames[gen() % perf.frames.size()]);
  for (int k = 0; k < 50; ++k) {  // random subsets at random values over the sane ranges
    FapFrame fr;
    for (int fap : f.supported_faps) {
      if (gen() % 3 == 0) continue;
      const auto r = builtin_fap_range(f, fap);
      fr.set(fap, r[0] + (r[1] - r[0]) * float(gen() % 10001) / 10000.f);
    }
    frames.push_back(fr);
  }
  const float tol = float(1e-6 * f.model.fapu.ES0);
  std::vector<glm::vec3> out(n), d(n);
  float worst = 0, moved = 0;
  for (FapFrame fr : frames) {
    for (int h : {48, 49, 50}) fr.set(h, 0.f);
    pose_builtin_face(f, fr, nullptr, out);
    std::map<int, std::vector<glm::vec3>> own;  // FAP -> its displacement alone
    for (const auto& [id, faps] : guarded) {
      const std::uint32_t v = *f.model.fdps.vertex(id);
      glm::vec3 want(0.f);
      for (int fap : faps) {
        if (!fr.has(fap) || fr.get(fap) == 0.f) continue;
        if (!own.count(fap)) {
          builtin_fap_displacement(f, fap, fr.get(fap), d);
          own[fap] = d;
        }
        want += own[fap][v];
      }
      const glm::vec3 got = out[v] - f.model.mesh.positions[v];
      worst = std::max(worst, glm::length(got - want));
      moved = std::max(moved, glm::length(got));
      EXPECT_LE(glm::length(got - want), tol) << "FDP " << id;
    }
  }
  std::printf("FDP exactness: worst error %.3g m (%.3g x ES0), largest FDP motion %.3g m\n", worst,
              worst / f.model.fapu.ES0, moved);
  EXPECT_GT(moved, 0.005f);  // the frames do move the FDPs
}

// Pearson correlation of two FAPs over the frames where either is nonzero.
double fap_correlation(const FapSequence& seq, int a, int b) {
  double sa = 0, sb = 0, saa = 0, sbb = 0, sab = 0, n = 0;
  for (const FapFrame& fr : seq.frames) {
    const double x = fr.get(a), y = fr.get(b);
    if (x == 0 && y == 0) continue;
    n += 1, sa += x, sb += y, saa += x * x, sbb += y * y, sab += x * y;
  }
  if (n < 2) return 0;
  const double va = saa / n - sa * sa / (n * n), vb = sbb / n - sb * sb / (n * n);
  return va > 0 && vb > 0 ? (sab / n - sa * sb / (n * n)) / std::sqrt(va * vb) : 0;
}

TEST(BuiltinFace, PerformanceFapsAreDecorrelated) {
  const BuiltinFace& f = face4k();
  const FapSequence seq = make_builtin_performance(f, 10, 25, 1);
  double worst = 0;
  int wa = 0, wb = 0;
  for (int a : f.supported_faps)
    for (int b : f.supported_faps) {
      if (b <= a) continue;
      const double c = std::abs(fap_correlation(seq, a, b));
      if (c > worst) worst = c, wa = a, wb = b;
    }
  std::printf("largest |correlation| between two FAPs: %.3f (FAPs %d and %d)\n", worst, wa, wb);
  EXPECT_LT(worst, 0.9) << "FAPs " << wa << " and " << wb;
  EXPECT_GT(worst, 0.3);  // co-active FAPs do move together (speech, smiles)
}

// Every FAP has frames where it moves while no FAP whose field overlaps its own does.
TEST(BuiltinFace, PerformanceMovesEveryFapAloneInItsRegion) {
  const BuiltinFace& f = face4k();
  const std::size_t n = f.model.mesh.vertex_count();
  const float threshold = float(1e-4 * f.model.fapu.ES0);
  std::map<int, std::vector<bool>> region;
  std::vector<glm::vec3> d(n);
  for (int fap : f.supported_faps) {
    if (fap >= 48 && fap <= 50) continue;  // the head moves everything; see the head test
    std::vector<bool>& r = region[fap];
    r.assign(n, false);
    for (float v : builtin_fap_range(f, fap)) {
      if (v == 0.f) continue;
      builtin_fap_displacement(f, fap, v, d);
      for (std::size_t k = 0; k < n; ++k) r[k] = r[k] || glm::length(d[k]) > threshold;
    }
  }
  auto overlap = [&](int a, int b) {
    for (std::size_t k = 0; k < n; ++k)
      if (region[a][k] && region[b][k]) return true;
    return false;
  };
  const FapSequence seq = make_builtin_performance(f, 10, 25, 1);
  for (const auto& [fap, r] : region) {
    std::vector<int> neighbours;
    for (const auto& [g, rg] : region)
      if (g != fap && overlap(fap, g)) neighbours.push_back(g);
    int alone = 0;
    for (const FapFrame& fr : seq.frames) {
      if (fr.get(fap) == 0.f) continue;
      bool quiet = true;
      for (int g : neighbours) quiet = quiet && fr.get(g) == 0.f;
      alone += quiet;
    }
    EXPECT_GE(alone, 2) << "FAP " << fap << " (" << neighbours.size() << " overlapping FAPs)";
  }
}

TEST(BuiltinFace, NeutralEyelidFdpsAreVertical) {
  for (auto [verts, seed] :
       {std::pair{4000u, 1ull}, std::pair{2000u, 3ull}, std::pair{30000u, 2ull}}) {
    SCOPED_TRACE(std::to_string(verts) + " vertices, seed " + std::to_string(seed));
    const BuiltinFace f = verts == 4000u && seed == 1 ? face4k() : make_builtin_face(verts, seed);
    for (auto [up, lo] : {std::pair{"3.1", "3.3"}, std::pair{"3.2", "3.4"}}) {
      const glm::vec3 a = fdp_pos(f, up), b = fdp_pos(f, lo);
      EXPECT_EQ(a.x, b.x) << up;
      EXPECT_EQ(a.z, b.z) << up;
      EXPECT_NEAR(a.y - b.y, f.model.fapu.IRISD0, 1e-7) << up;  // the opening is along y only
    }
  }
}

// The default performance never folds the skin (4,000 vertices; see docs/synth.md for denser).
TEST(BuiltinFace, PerformanceKeepsSkinTrianglesOriented) {
  const BuiltinFace& f = face4k();
  const Mesh& m = f.model.mesh;
  const SubMesh& skin = m.submeshes[0];
  const FapSequence seq = make_builtin_performance(f, 10, 25, 1);
  std::vector<glm::vec3> out(m.vertex_count());
  double worst = 1;
  for (FapFrame fr : seq.frames) {
    for (int h : {48, 49, 50}) fr.set(h, 0.f);
    pose_builtin_face(f, fr, nullptr, out);
    for (std::uint32_t t = skin.first_triangle; t < skin.first_triangle + skin.triangle_count;
         ++t) {
      const auto& tri = m.triangles[t];
      const glm::dvec3 n0 = glm::cross(glm::dvec3(m.positions[tri[1]] - m.positions[tri[0]]),
                                       glm::dvec3(m.positions[tri[2]] - m.positions[tri[0]]));
      const glm::dvec3 n1 =
          glm::cross(glm::dvec3(out[tri[1]] - out[tri[0]]), glm::dvec3(out[tri[2]] - out[tri[0]]));
      worst = std::min(worst, glm::dot(glm::normalize(n0), glm::normalize(n1)));
    }
  }
  std::printf("smallest cos(neutral normal, posed normal) over the performance: %.3f\n", worst);
  EXPECT_GT(worst, 0.0);
}

TEST(BuiltinFace, BuildsAt2000And200000Vertices) {
  for (std::uint32_t n : {2000u, 200000u}) {
    SCOPED_TRACE(n);
    const auto t0 = std::chrono::steady_clock::now();
    const BuiltinFace f = make_builtin_face(n, 3);
    const double s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    std::printf("builtin face %u: %zu vertices, %zu FAT tables, %.2f s\n", n,
                f.model.mesh.vertex_count(), f.model.fat.tables.size(), s);
    EXPECT_NEAR(double(f.model.mesh.vertex_count()), double(n), 0.05 * n);
    EXPECT_NO_THROW(validate_face_model(f.model, "builtin"));
    EXPECT_NEAR(f.model.fapu.ES0, 0.062, 0.006);
    EXPECT_NEAR(f.model.fapu.IRISD0, 0.012, 0.002);
    // Rig exactness holds at any resolution.
    std::vector<glm::vec3> d(f.model.mesh.vertex_count());
    for (int fap : {3, 4, 19, 33, 53}) {
      const float v = builtin_fap_range(f, fap)[1] / 2;
      builtin_fap_displacement(f, fap, v, d);
      const glm::vec3 want = fap_direction(fap) * float(v * f.model.fapu.unit_of_fap(fap));
      EXPECT_LE(glm::length(d[*f.model.fdps.vertex(fap_info(fap).fdp)] - want),
                0.02f * glm::length(want));
    }
  }
}

}  // namespace
}  // namespace fapstream
