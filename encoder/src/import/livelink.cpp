// Live Link Face CSV reader and the glTF import driven by it (docs/facecap.md).
#include <algorithm>
#include <array>
#include <charconv>
#include <cmath>
#include <cstring>
#include <map>
#include <string>
#include <vector>

#include <tiny_gltf.h>
#include <glm/gtc/matrix_transform.hpp>
#include <glm/gtc/quaternion.hpp>
#include <glm/gtc/type_ptr.hpp>
#include <glm/mat4x4.hpp>

#include "fapstream/common/error.hpp"
#include "fapstream/common/files.hpp"
#include "fapstream/encoder/analysis.hpp"
#include "fapstream/encoder/arkit.hpp"
#include "fapstream/encoder/import.hpp"
#include "fapstream/encoder/livelink.hpp"

namespace fapstream {
namespace {

// The 52 ARKit blendshapes in Live Link Face's column order.
constexpr std::array<const char*, kArkitShapes> kArkit = {"EyeBlinkLeft",
                                                          "EyeLookDownLeft",
                                                          "EyeLookInLeft",
                                                          "EyeLookOutLeft",
                                                          "EyeLookUpLeft",
                                                          "EyeSquintLeft",
                                                          "EyeWideLeft",
                                                          "EyeBlinkRight",
                                                          "EyeLookDownRight",
                                                          "EyeLookInRight",
                                                          "EyeLookOutRight",
                                                          "EyeLookUpRight",
                                                          "EyeSquintRight",
                                                          "EyeWideRight",
                                                          "JawForward",
                                                          "JawRight",
                                                          "JawLeft",
                                                          "JawOpen",
                                                          "MouthClose",
                                                          "MouthFunnel",
                                                          "MouthPucker",
                                                          "MouthRight",
                                                          "MouthLeft",
                                                          "MouthSmileLeft",
                                                          "MouthSmileRight",
                                                          "MouthFrownLeft",
                                                          "MouthFrownRight",
                                                          "MouthDimpleLeft",
                                                          "MouthDimpleRight",
                                                          "MouthStretchLeft",
                                                          "MouthStretchRight",
                                                          "MouthRollLower",
                                                          "MouthRollUpper",
                                                          "MouthShrugLower",
                                                          "MouthShrugUpper",
                                                          "MouthPressLeft",
                                                          "MouthPressRight",
                                                          "MouthLowerDownLeft",
                                                          "MouthLowerDownRight",
                                                          "MouthUpperUpLeft",
                                                          "MouthUpperUpRight",
                                                          "BrowDownLeft",
                                                          "BrowDownRight",
                                                          "BrowInnerUp",
                                                          "BrowOuterUpLeft",
                                                          "BrowOuterUpRight",
                                                          "CheekPuff",
                                                          "CheekSquintLeft",
                                                          "CheekSquintRight",
                                                          "NoseSneerLeft",
                                                          "NoseSneerRight",
                                                          "TongueOut"};
constexpr std::array<const char*, 9> kAngles = {"HeadYaw",     "HeadPitch",     "HeadRoll",
                                                "LeftEyeYaw",  "LeftEyePitch",  "LeftEyeRoll",
                                                "RightEyeYaw", "RightEyePitch", "RightEyeRoll"};
constexpr std::size_t kColumns = 2 + kArkitShapes + kAngles.size();
constexpr double kMaxWeight = 2.0, kMinWeight = -1.0;  // generous: captures reach ~1.08
constexpr double kMaxAngle = 2 * 3.14159265358979323846;

std::string_view trim(std::string_view s) {
  while (!s.empty() && (s.front() == ' ' || s.front() == '\t' || s.front() == '\r'))
    s.remove_prefix(1);
  while (!s.empty() && (s.back() == ' ' || s.back() == '\t' || s.back() == '\r'))
    s.remove_suffix(1);
  return s;
}

void split_commas(std::string_view line, std::vector<std::string_view>& out) {
  out.clear();
  std::size_t i = 0;
  while (true) {
    const std::size_t c = line.find(',', i);
    out.push_back(
        trim(line.substr(i, c == std::string_view::npos ? std::string_view::npos : c - i)));
    if (c == std::string_view::npos) break;
    i = c + 1;
  }
}

bool parse_double(std::string_view s, double& v) {
  if (!s.empty() && s.front() == '+') s.remove_prefix(1);
  if (s.empty()) return false;
  const auto r = std::from_chars(s.data(), s.data() + s.size(), v);
  return r.ec == std::errc() && r.ptr == s.data() + s.size() && std::isfinite(v);
}

bool parse_uint(std::string_view s, unsigned& v) {
  if (s.empty() || s.size() > 6) return false;
  const auto r = std::from_chars(s.data(), s.data() + s.size(), v);
  return r.ec == std::errc() && r.ptr == s.data() + s.size();
}

struct Timecode {
  double seconds = 0;  // HH:MM:SS
  double frame = 0;    // FF.mmm
};

bool parse_timecode(std::string_view s, Timecode& tc) {
  std::array<unsigned, 3> hms{};
  for (unsigned& part : hms) {
    const std::size_t c = s.find(':');
    if (c == std::string_view::npos || !parse_uint(s.substr(0, c), part)) return false;
    s.remove_prefix(c + 1);
  }
  if (hms[0] > 23 || hms[1] > 59 || hms[2] > 59) return false;
  if (s.empty() || !(s.front() >= '0' && s.front() <= '9')) return false;
  if (!parse_double(s, tc.frame) || tc.frame < 0 || tc.frame >= 120) return false;
  tc.seconds = hms[0] * 3600.0 + hms[1] * 60.0 + hms[2];
  return true;
}

// Face Cap nodes are plain TRS; a node given as a matrix cannot take an extra rotation.
glm::mat4 local_matrix(const tinygltf::Node& n) {
  if (n.matrix.size() == 16) {
    glm::mat4 m;
    for (int k = 0; k < 16; ++k)
      glm::value_ptr(m)[k] = static_cast<float>(n.matrix[static_cast<std::size_t>(k)]);
    return m;
  }
  glm::mat4 m(1.f);
  if (n.translation.size() == 3)
    m = glm::translate(m, glm::vec3(n.translation[0], n.translation[1], n.translation[2]));
  if (n.rotation.size() == 4)
    m *= glm::mat4_cast(
        glm::quat(static_cast<float>(n.rotation[3]), static_cast<float>(n.rotation[0]),
                  static_cast<float>(n.rotation[1]), static_cast<float>(n.rotation[2])));
  if (n.scale.size() == 3) m = glm::scale(m, glm::vec3(n.scale[0], n.scale[1], n.scale[2]));
  return m;
}

glm::quat rotation_of(const glm::mat4& m) {
  glm::mat3 r(m);
  for (int c = 0; c < 3; ++c) {
    const float len = glm::length(r[c]);
    if (len > 0) r[c] /= len;
  }
  return glm::normalize(glm::quat_cast(r));
}

template <typename T>
void append_bytes(std::vector<unsigned char>& buf, const T* data, std::size_t n) {
  const auto* p = reinterpret_cast<const unsigned char*>(data);
  buf.insert(buf.end(), p, p + n * sizeof(T));
}

}  // namespace

std::string arkit_to_facecap_name(std::string_view a) {
  std::string out(a);
  auto ends = [&](std::string_view suf) {
    return out.size() > suf.size() && out.compare(out.size() - suf.size(), suf.size(), suf) == 0;
  };
  // A side suffix follows a two-word stem (EyeBlink|Left); after a one-word stem the word is a
  // direction (JawLeft, MouthRight: "jawLeft", "mouthRight" in Face Cap).
  auto two_words = [&](std::size_t stem) {
    return std::any_of(out.begin() + 1, out.begin() + static_cast<std::ptrdiff_t>(stem),
                       [](char c) { return c >= 'A' && c <= 'Z'; });
  };
  if (ends("Left") && two_words(out.size() - 4))
    out = out.substr(0, out.size() - 4) + "_L";
  else if (ends("Right") && two_words(out.size() - 5))
    out = out.substr(0, out.size() - 5) + "_R";
  if (!out.empty() && out[0] >= 'A' && out[0] <= 'Z')
    out[0] = static_cast<char>(out[0] - 'A' + 'a');
  return out;
}

LiveLinkCapture parse_livelink_csv(std::string_view text, std::string_view source,
                                   std::size_t max_rows) {
  LiveLinkCapture cap;
  std::vector<std::string_view> f;
  std::size_t line_no = 0, pos = 0;
  auto next_line = [&](std::string_view& line) {
    if (pos >= text.size()) return false;
    const std::size_t nl = text.find('\n', pos);
    line = text.substr(pos, nl == std::string_view::npos ? std::string_view::npos : nl - pos);
    pos = nl == std::string_view::npos ? text.size() : nl + 1;
    ++line_no;
    return true;
  };
  std::string_view line;
  if (!next_line(line)) fail_at(source, 1, "empty file (expected the Live Link Face header)");
  if (line.size() >= 3 && std::memcmp(line.data(), "\xEF\xBB\xBF", 3) == 0) line.remove_prefix(3);
  split_commas(line, f);
  if (f.size() < 2 || f[0] != "Timecode" || f[1] != "BlendShapeCount")
    fail_at(source, 1,
            "header must start with 'Timecode,BlendShapeCount' (not a Live Link Face CSV)");
  // column_slot[c]: 0..51 = weight slot, 52..60 = angle, for CSV column c >= 2.
  std::vector<int> column_slot(f.size(), -1);
  std::vector<int> seen(kArkitShapes + kAngles.size(), 0);
  for (std::size_t c = 2; c < f.size(); ++c) {
    int slot = -1;
    for (std::size_t k = 0; k < kArkitShapes && slot < 0; ++k)
      if (f[c] == kArkit[k]) slot = static_cast<int>(k);
    for (std::size_t k = 0; k < kAngles.size() && slot < 0; ++k)
      if (f[c] == kAngles[k]) slot = static_cast<int>(kArkitShapes + k);
    if (slot < 0)
      fail_at(source, 1,
              "unknown column '" + std::string(f[c]) + "' (column " + std::to_string(c + 1) + ")");
    if (seen[static_cast<std::size_t>(slot)]++)
      fail_at(source, 1, "duplicate column '" + std::string(f[c]) + "'");
    column_slot[c] = slot;
  }
  std::string missing;
  for (std::size_t k = 0; k < seen.size(); ++k)
    if (!seen[k])
      missing += (missing.empty() ? "" : ", ") +
                 std::string(k < kArkitShapes ? kArkit[k] : kAngles[k - kArkitShapes]);
  if (!missing.empty()) fail_at(source, 1, "missing columns: " + missing);
  const std::size_t ncols = f.size();  // == kColumns
  static_assert(kColumns == 63);
  cap.shapes.assign(kArkit.begin(), kArkit.end());

  std::vector<Timecode> tcs;
  std::vector<std::size_t> tc_lines;
  std::vector<char> lost;
  std::array<float, kArkitShapes> w{};
  std::array<float, 9> ang{};
  while (next_line(line)) {
    if (trim(line).empty()) continue;
    if (max_rows > 0 && tcs.size() >= max_rows) break;
    split_commas(line, f);
    if (f.size() < 2)
      fail_at(source, line_no, "row has 1 field, expected " + std::to_string(ncols));
    Timecode tc;
    if (!parse_timecode(f[0], tc))
      fail_at(source, line_no,
              "bad timecode '" + std::string(f[0]) + "' (expected HH:MM:SS:FF.mmm)");
    unsigned count = 0;
    if (!parse_uint(f[1], count))
      fail_at(source, line_no, "BlendShapeCount '" + std::string(f[1]) + "' is not a count");
    if (count == 0 && (f.size() == 2 || f.size() == ncols)) {
      // Face lost: the row is held (filled in below, once the first good row is known).
      tcs.push_back(tc);
      tc_lines.push_back(line_no);
      lost.push_back(1);
      cap.weights.insert(cap.weights.end(), kArkitShapes, 0.f);
      cap.head.emplace_back(0.f);
      cap.left_eye.emplace_back(0.f);
      cap.right_eye.emplace_back(0.f);
      continue;
    }
    if (f.size() != ncols)
      fail_at(source, line_no,
              "row has " + std::to_string(f.size()) + " fields, expected " + std::to_string(ncols));
    for (std::size_t c = 2; c < ncols; ++c) {
      double v = 0;
      if (!parse_double(f[c], v))
        fail_at(
            source, line_no,
            "column " + std::to_string(c + 1) + ": '" + std::string(f[c]) + "' is not a number");
      const int slot = column_slot[c];
      if (slot < static_cast<int>(kArkitShapes)) {
        if (v < kMinWeight || v > kMaxWeight)
          fail_at(source, line_no,
                  "column " + std::to_string(c + 1) + ": weight " + std::string(f[c]) +
                      " is outside [-1, 2]");
        w[static_cast<std::size_t>(slot)] = static_cast<float>(v);
      } else {
        if (std::abs(v) > kMaxAngle)
          fail_at(source, line_no,
                  "column " + std::to_string(c + 1) + ": angle " + std::string(f[c]) +
                      " is beyond 2 pi radians");
        ang[static_cast<std::size_t>(slot) - kArkitShapes] = static_cast<float>(v);
      }
    }
    tcs.push_back(tc);
    tc_lines.push_back(line_no);
    lost.push_back(0);
    cap.weights.insert(cap.weights.end(), w.begin(), w.end());
    cap.head.emplace_back(ang[0], ang[1], ang[2]);
    cap.left_eye.emplace_back(ang[3], ang[4], ang[5]);
    cap.right_eye.emplace_back(ang[6], ang[7], ang[8]);
  }
  const std::size_t n = tcs.size();
  if (n == 0) fail_at(source, line_no, "no data rows");
  const auto first_good = std::find(lost.begin(), lost.end(), 0);
  if (first_good == lost.end())
    fail_at(source, line_no, "every row is face-lost (BlendShapeCount 0)");
  // Hold: a face-lost row repeats the previous good row; leading ones take the first good row.
  std::size_t good = static_cast<std::size_t>(first_good - lost.begin());
  for (std::size_t r = 0; r < n; ++r) {
    if (!lost[r]) {
      good = r;
      continue;
    }
    ++cap.face_lost_frames;
    std::copy_n(cap.weights.begin() + static_cast<std::ptrdiff_t>(good * kArkitShapes),
                kArkitShapes, cap.weights.begin() + static_cast<std::ptrdiff_t>(r * kArkitShapes));
    cap.head[r] = cap.head[good];
    cap.left_eye[r] = cap.left_eye[good];
    cap.right_eye[r] = cap.right_eye[good];
  }
  // Timecode rate: the FF field counts frames of an unstated rate; the smallest standard
  // rate above every FF value seen (Live Link Face: 60, rows every second frame).
  double max_ff = 0;
  for (const Timecode& tc : tcs) max_ff = std::max(max_ff, std::floor(tc.frame));
  cap.timecode_rate = 60;
  for (double r : {24.0, 25.0, 30.0, 48.0, 50.0, 60.0, 120.0})
    if (max_ff < r) {
      cap.timecode_rate = r;
      break;
    }
  cap.seconds.resize(n);
  double day = 0, prev = -1;
  for (std::size_t r = 0; r < n; ++r) {
    double t = tcs[r].seconds + tcs[r].frame / cap.timecode_rate + day;
    if (r > 0 && t < prev - 43200) {
      day += 86400;
      t += 86400;
    }  // recording crossed midnight
    if (r > 0 && !(t > prev)) fail_at(source, tc_lines[r], "timecode does not increase");
    prev = t;
    cap.seconds[r] = t;
  }
  const double t0 = cap.seconds[0];
  for (double& s : cap.seconds) s -= t0;
  cap.fps = n >= 2 ? static_cast<double>(n - 1) / cap.seconds.back() : 30.0;
  return cap;
}

LiveLinkCapture read_livelink_csv(const std::string& path, std::size_t max_rows) {
  return parse_livelink_csv(read_text_file(path, std::size_t{1} << 30), path, max_rows);
}

glm::quat livelink_rotation(glm::vec3 ypr, bool eye) {
  // Why the eye's minus signs: see livelink.hpp (Live Link's eye angles are those of the
  // mirrored frame: yaw toward the performer's right, and roll with it).
  const float s = eye ? -1.f : 1.f;
  return glm::angleAxis(s * ypr.x, glm::vec3(0, 1, 0)) * glm::angleAxis(ypr.y, glm::vec3(1, 0, 0)) *
         glm::angleAxis(s * ypr.z, glm::vec3(0, 0, 1));
}

glm::vec3 livelink_eye_angles(float yaw, float pitch) {
  // Ry(a) Rx(b) Rz(c) has no (0, 1) element only when tan c = tan a sin b, and Rx Ry has none:
  // with a = -yaw, b = pitch, c = -roll (livelink_rotation's eye signs) that is the roll below.
  return {yaw, pitch, std::atan(std::tan(yaw) * std::sin(pitch))};
}

glm::vec2 livelink_eye_fap_angles(glm::vec3 ypr, const glm::mat3& q, const glm::mat3& axes) {
  // The eye's rotation seen in the head frame, then in the eye's own frame: the angles
  // extract_faps reads from a rigid eyeball turned by the same rotation.
  const glm::mat3 r = q * glm::mat3_cast(livelink_rotation(ypr, true)) * glm::transpose(q);
  return eye_yaw_pitch(glm::transpose(axes) * r * axes);
}

MorphDrive drive_from_livelink(const LiveLinkCapture& c) {
  MorphDrive d;
  d.fps = c.fps;
  for (const std::string& s : c.shapes) d.targets.push_back(arkit_to_facecap_name(s));
  d.weights = c.weights;
  d.head = c.head;
  d.left_eye = c.left_eye;
  d.right_eye = c.right_eye;
  return d;
}

namespace {
// A mesh's extras.targetNames (Face Cap, three.js and most exporters), in target order.
std::vector<std::string> target_names(const tinygltf::Mesh& mesh) {
  std::vector<std::string> names;
  const tinygltf::Value& tn = mesh.extras.Get("targetNames");
  if (!tn.IsArray()) return names;
  for (std::size_t k = 0; k < tn.ArrayLen(); ++k)
    names.push_back(tn.Get(static_cast<int>(k)).IsString()
                        ? tn.Get(static_cast<int>(k)).Get<std::string>()
                        : "");
  return names;
}

// The names of the first mesh with targets, in target order; empty when none has them.
std::vector<std::string> first_target_names(const tinygltf::Model& m) {
  for (const tinygltf::Mesh& mesh : m.meshes)
    if (std::vector<std::string> names = target_names(mesh); !names.empty()) return names;
  return {};
}

}  // namespace

GltfRig inspect_gltf_rig(const std::string& path, const std::vector<std::string>& meshes) {
  tinygltf::Model m;
  load_gltf_model(path, m, meshes);
  GltfRig rig;
  rig.targets = first_target_names(m);
  bool left = false, right = false;
  for (const tinygltf::Node& n : m.nodes) {
    left = left || n.name == "eyeLeft";
    right = right || n.name == "eyeRight";
  }
  rig.eye_nodes = left && right;
  return rig;
}

AnimatedMesh import_gltf_driven(const std::string& path, const MorphDrive& drive,
                                const std::vector<std::string>& meshes) {
  const std::size_t frames = drive.frames();
  if (frames == 0) throw Error(path + ": the drive has no frames");
  if (!(drive.fps > 0 && drive.fps <= 1000))
    throw Error(path + ": drive rate " + std::to_string(drive.fps) + " fps out of range");
  if (drive.weights.size() != frames * drive.targets.size())
    throw Error(path + ": drive weights do not fill whole frames");
  for (const auto* v : {&drive.head, &drive.left_eye, &drive.right_eye})
    if (!v->empty() && v->size() != frames)
      throw Error(path + ": drive angles do not have one entry per frame");
  tinygltf::Model m;
  load_gltf_model(path, m, meshes);

  // The morph-target meshes: every mesh with extras.targetNames (a full-body avatar has the
  // same targets on its head, teeth and eyes). Each of its targets takes the weight of the
  // drive target of the same name, else of the same ARKit shape in another spelling
  // (arkit.hpp: "EyeBlinkLeft" drives "eyeBlink_L"; "BrowInnerUp" drives both halves
  // "browInnerUp_L/_R").
  struct MorphMesh {
    int mesh = -1;
    std::vector<int> source;  // per target of the mesh: drive target index, -1 = weight 0
  };
  std::vector<MorphMesh> morph_meshes;
  std::vector<ArkitMatch> drive_match(drive.targets.size());
  for (std::size_t t = 0; t < drive.targets.size(); ++t)
    drive_match[t] = match_arkit_name(drive.targets[t]);
  std::vector<char> drive_used(drive.targets.size(), 0);
  for (std::size_t i = 0; i < m.meshes.size(); ++i) {
    const std::vector<std::string> names = target_names(m.meshes[i]);
    if (names.empty()) continue;
    MorphMesh mm{static_cast<int>(i), std::vector<int>(names.size(), -1)};
    for (std::size_t k = 0; k < names.size(); ++k) {
      for (std::size_t t = 0; t < drive.targets.size() && mm.source[k] < 0; ++t)
        if (names[k] == drive.targets[t]) mm.source[k] = static_cast<int>(t);
      if (mm.source[k] >= 0) continue;
      const ArkitMatch a = match_arkit_name(names[k]);
      if (a.shape < 0) continue;
      for (std::size_t t = 0; t < drive.targets.size() && mm.source[k] < 0; ++t)
        if (drive_match[t].shape == a.shape && drive_match[t].half == 0)
          mm.source[k] = static_cast<int>(t);
    }
    for (int src : mm.source)
      if (src >= 0) drive_used[static_cast<std::size_t>(src)] = 1;
    morph_meshes.push_back(std::move(mm));
  }
  if (morph_meshes.empty())
    throw Error(path + ": no mesh has extras.targetNames (morph target names)");
  // An ARKit shape the head does not have (ICT-FaceKit has no TongueOut) stays unused; any
  // other name the drive gives must exist.
  for (std::size_t t = 0; t < drive.targets.size(); ++t)
    if (!drive_used[t] && drive_match[t].shape < 0)
      throw Error(path + ": no morph target named '" + drive.targets[t] + "'");

  std::vector<int> parent(m.nodes.size(), -1);
  for (std::size_t i = 0; i < m.nodes.size(); ++i)
    for (int c : m.nodes[i].children)
      if (c >= 0 && static_cast<std::size_t>(c) < m.nodes.size())
        parent[static_cast<std::size_t>(c)] = static_cast<int>(i);
  auto chain = [&](int n) {  // n, its parent, ..., root (bounded: a cycle is cut off)
    std::vector<int> out;
    for (int a = n; a >= 0 && out.size() <= m.nodes.size(); a = parent[static_cast<std::size_t>(a)])
      out.push_back(a);
    return out;
  };
  auto world_of = [&](int n) {
    glm::mat4 w(1.f);
    const std::vector<int> c = chain(n);
    for (auto it = c.rbegin(); it != c.rend(); ++it)
      w = w * local_matrix(m.nodes[static_cast<std::size_t>(*it)]);
    return w;
  };
  std::vector<std::pair<int, const MorphMesh*>> morph_nodes;  // node, its morph mesh
  std::vector<int> mesh_nodes;
  for (std::size_t i = 0; i < m.nodes.size(); ++i) {
    if (m.nodes[i].mesh < 0) continue;
    mesh_nodes.push_back(static_cast<int>(i));
    for (const MorphMesh& mm : morph_meshes)
      if (m.nodes[i].mesh == mm.mesh) morph_nodes.emplace_back(static_cast<int>(i), &mm);
  }
  if (morph_nodes.empty()) throw Error(path + ": no node uses a morph-target mesh");

  struct Rotated {
    int node = -1;
    const std::vector<glm::vec3>* angles = nullptr;
    glm::quat parent_rest{1.f, 0.f, 0.f,
                          0.f};  // rest world rotation of the frame the angles are in
    bool eye = false;            // livelink_rotation's eye convention
  };
  std::vector<Rotated> rotated;
  auto require_trs = [&](int n) {
    if (m.nodes[static_cast<std::size_t>(n)].matrix.size() == 16)
      throw Error(path + ": node '" + m.nodes[static_cast<std::size_t>(n)].name +
                  "' has a matrix; it cannot be driven");
  };
  int head_node = -1;
  if (!drive.head.empty() || !drive.left_eye.empty() || !drive.right_eye.empty()) {
    // Head group: the deepest node that is an ancestor (or self) of every mesh node.
    std::vector<int> common = chain(mesh_nodes.front());
    for (int mn : mesh_nodes) {
      const std::vector<int> c = chain(mn);
      std::erase_if(common, [&](int a) { return std::find(c.begin(), c.end(), a) == c.end(); });
    }
    if (common.empty())
      throw Error(path + ": the meshes have no common ancestor node to rotate as the head");
    head_node = common.front();
    require_trs(head_node);
  }
  if (!drive.head.empty()) {
    const int p = parent[static_cast<std::size_t>(head_node)];
    rotated.push_back({head_node, &drive.head,
                       p >= 0 ? rotation_of(world_of(p)) : glm::quat(1.f, 0.f, 0.f, 0.f)});
  }
  // Node names follow the viewer's side: the node "eyeLeft" is the performer's right eye.
  for (const auto& [name, angles] :
       {std::pair{"eyeRight", &drive.left_eye}, std::pair{"eyeLeft", &drive.right_eye}}) {
    if (angles->empty()) continue;
    int eye = -1;
    for (std::size_t i = 0; i < m.nodes.size() && eye < 0; ++i)
      if (m.nodes[i].name == name) eye = static_cast<int>(i);
    // Heads without eye group nodes (Ready Player Me, ICT-FaceKit) turn their eyes with the
    // eyeLook* shapes the drive also carries: the angles have nothing to rotate.
    if (eye < 0) continue;
    const int group =
        parent[static_cast<std::size_t>(eye)] >= 0 ? parent[static_cast<std::size_t>(eye)] : eye;
    if (group == head_node)
      throw Error(path + ": eye node '" + std::string(name) + "' has no own group node");
    require_trs(group);
    // Eye angles are relative to the head: rotate in the head group's rest frame.
    rotated.push_back({group, angles, rotation_of(world_of(head_node)), true});
  }

  // Replace the file's animations by one built from the drive: times f / fps, LINEAR.
  std::size_t all_targets = 0;
  for (const MorphMesh& mm : morph_meshes) all_targets += mm.source.size();
  if (frames > (std::size_t{1} << 22) || frames * all_targets > (std::size_t{1} << 28))
    throw Error(path + ": drive too long");
  std::vector<unsigned char> buf;
  std::vector<float> times(frames);
  for (std::size_t f = 0; f < frames; ++f)
    times[f] = static_cast<float>(static_cast<double>(f) / drive.fps);
  m.animations.clear();
  tinygltf::Animation anim;
  anim.name = "livelink";
  auto add_accessor = [&](const std::vector<float>& data, int type, std::size_t count) {
    tinygltf::BufferView bv;
    bv.buffer = static_cast<int>(m.buffers.size());
    bv.byteOffset = buf.size();
    bv.byteLength = data.size() * sizeof(float);
    append_bytes(buf, data.data(), data.size());
    m.bufferViews.push_back(bv);
    tinygltf::Accessor a;
    a.bufferView = static_cast<int>(m.bufferViews.size()) - 1;
    a.componentType = TINYGLTF_COMPONENT_TYPE_FLOAT;
    a.type = type;
    a.count = count;
    m.accessors.push_back(a);
    return static_cast<int>(m.accessors.size()) - 1;
  };
  const int time_acc = add_accessor(times, TINYGLTF_TYPE_SCALAR, frames);
  auto add_channel = [&](int node, const char* target, int out_acc) {
    tinygltf::AnimationSampler s;
    s.input = time_acc;
    s.output = out_acc;
    s.interpolation = "LINEAR";
    anim.samplers.push_back(s);
    tinygltf::AnimationChannel c;
    c.sampler = static_cast<int>(anim.samplers.size()) - 1;
    c.target_node = node;
    c.target_path = target;
    anim.channels.push_back(c);
  };
  for (const auto& [node, mm] : morph_nodes) {
    const std::size_t nt = mm->source.size();
    std::vector<float> wv(frames * nt, 0.f);
    for (std::size_t f = 0; f < frames; ++f)
      for (std::size_t k = 0; k < nt; ++k)
        if (mm->source[k] >= 0)
          wv[f * nt + k] =
              drive.weights[f * drive.targets.size() + static_cast<std::size_t>(mm->source[k])];
    add_channel(node, "weights", add_accessor(wv, TINYGLTF_TYPE_SCALAR, frames * nt));
  }
  for (const Rotated& r : rotated) {
    const tinygltf::Node& nd = m.nodes[static_cast<std::size_t>(r.node)];
    const glm::quat rest =
        nd.rotation.size() == 4
            ? glm::quat(static_cast<float>(nd.rotation[3]), static_cast<float>(nd.rotation[0]),
                        static_cast<float>(nd.rotation[1]), static_cast<float>(nd.rotation[2]))
            : glm::quat(1.f, 0.f, 0.f, 0.f);
    std::vector<float> q(frames * 4);
    for (std::size_t f = 0; f < frames; ++f) {
      // World-frame rotation R about the node's origin: local' = P^-1 R P local.
      const glm::quat l =
          glm::normalize(glm::conjugate(r.parent_rest) * livelink_rotation((*r.angles)[f], r.eye) *
                         r.parent_rest * rest);
      q[4 * f] = l.x;
      q[4 * f + 1] = l.y;
      q[4 * f + 2] = l.z;
      q[4 * f + 3] = l.w;
    }
    add_channel(r.node, "rotation", add_accessor(q, TINYGLTF_TYPE_VEC4, frames));
  }
  tinygltf::Buffer b;
  b.data = std::move(buf);
  m.buffers.push_back(std::move(b));
  m.animations.push_back(std::move(anim));
  return import_gltf_model(m, path, drive.fps);
}

}  // namespace fapstream
