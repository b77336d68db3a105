// bench_rate_distortion: reconstruction error against bitrate, end to end. For each input
// (built-in face, Face Cap's own animation, a Live Link Face capture driving the Face Cap
// head) the extraction runs once in-process (extract(), default options: lsq fits, neutral
// "auto"); then for both codecs and fap_quant 1, 2, 4, 8 every FAP frame is encoded with the
// protocol codec (intra period 2 s), decoded (checked bit-exact against the encoder's own
// reconstruction), the model is deformed by the decoder's DeformPlan with the decoded FAPs
// (head rotation and translation left out; the model as the protocol 3 preamble delivers it,
// reconstruct_preamble), and compared with the source frame with the
// analysis' head motion removed. Error = RMS / max over all vertices and frames, % of ES0.
// "floor" = the unquantised FAPs (the FAT model's own error). Baselines: raw float32 xyz of
// every source vertex, ARKit weights (61 float32) and a minimal Live Link Face packet (264 B,
// data/mpeg4/fap-coding.md 2.4), all at the input's fps.
//
//   bench_rate_distortion [--json] [--data DIR] [--source DIR] [--inputs a,b,c]
//                         [--heatmap OUT.png] [--holds H1,H2,...] [--fat-source S]
//                         [--fap-fit mesh|fdp] [--fat-ridge X] [--eye-axes fitted|clip|head]
//                         [--no-head]
// inputs: builtin, facecap, s07, s88, apfel, alex (default all). --holds: the encoder's
// QuantTuning::hold values to measure (default 0 = plain rounding and kDefaultHold). --fap-fit: the
// encoder's option (default mesh: the FAPs fitted through the FAT; fdp: the FDP readings alone).
// --eye-axes: the encoder's option (default: what `encoder --listen` resolves its auto to for
// the input, clip for a file; fitted is what --extract makes; they differ only with
// --fat-source auto / both).
// --no-head: head rotation left out of both sides' bits (FAPs 48-50 out of the mask, the
// baseline without the head's yaw/pitch/roll channels); neither side's error counts the head,
// so this shows what the face alone costs.
// --heatmap: per-vertex error of the worst frame (largest frame RMS) of the Face Cap animation
// at the default setting (fapstream, fap_quant 1, kDefaultHold), front view; left the source
// (head removed), right the decoded face coloured blue (0) -> red (that frame's max error).
// Exits 1 when a decode is not bit-exact.
#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <map>
#include <optional>
#include <sstream>
#include <string>
#include <vector>

#include <tiny_gltf.h>
#include <glm/geometric.hpp>
#include <glm/gtc/quaternion.hpp>
#include <glm/gtx/euler_angles.hpp>
#include <glm/mat3x3.hpp>
#include <glm/vec3.hpp>

#include "fapstream/common/builtin_face.hpp"
#include "fapstream/common/error.hpp"
#include "fapstream/common/files.hpp"
#include "fapstream/decoder/deform.hpp"
#include "fapstream/encoder/extract.hpp"
#include "fapstream/encoder/import.hpp"
#include "fapstream/encoder/livelink.hpp"
#include "fapstream/encoder/picture.hpp"
#include "fapstream/encoder/tuning.hpp"
#include "fapstream/protocol/fap_codec.hpp"
#include "fapstream/protocol/messages.hpp"
#include "fapstream/protocol/preamble.hpp"

#include "bench_source.hpp"
#include "blendshape_baseline.hpp"

using namespace fapstream;

namespace {

struct Input {
  std::string name;
  EncoderOptions opt;
};

struct Row {
  std::string input, codec;  // codec "floor" = unquantised FAPs
  int q = 0;
  double hold = 0;  // QuantTuning::hold, steps
  std::size_t frames = 0, vertices = 0;
  double fps = 0;
  int faps = 0;
  double bits_per_frame = 0, kbps = 0;
  double rms_pct = 0, max_pct = 0;
  std::size_t worst_frame = 0;
  double worst_frame_rms_pct = 0;
  std::size_t session_bytes = 0;  // SessionInfo (ranges, predictors, transform basis), once
};

struct Baselines {
  std::string input;
  double raw_kbps = 0, arkit_kbps = 0, livelink_kbps = 0;
  double extract_s = 0, extract_rms_pct = 0, extract_max_pct = 0;
  bool neutral_rest = false;
};

using bench::code;
using bench::ErrorStats;
using bench::head_removed_source;
using bench::measure;

// ---- Heat map: a small z-buffered rasteriser with per-vertex colours (orthographic). ----

// Blue (0) -> cyan -> green -> yellow -> red (1).
glm::vec3 heat(float t) {
  t = std::clamp(t, 0.f, 1.f);
  const std::array<glm::vec3, 5> c = {glm::vec3(40, 60, 230), glm::vec3(0, 200, 230),
                                      glm::vec3(60, 210, 60), glm::vec3(250, 220, 0),
                                      glm::vec3(230, 30, 20)};
  const float s = t * 4.f;
  const int i = std::min(3, static_cast<int>(s));
  return c[static_cast<std::size_t>(i)] +
         (s - static_cast<float>(i)) *
             (c[static_cast<std::size_t>(i) + 1] - c[static_cast<std::size_t>(i)]);
}

std::string fmt(const char* f, double v) {
  char b[64];
  std::snprintf(b, sizeof b, f, v);
  return b;
}

void write_heatmap(const std::string& png, const Mesh& mesh, std::span<const glm::vec3> source,
                   const std::vector<glm::vec3>& decoded, const std::vector<float>& err,
                   double es0) {
  glm::vec3 lo(1e30f), hi(-1e30f);
  for (const glm::vec3& p : source) {
    lo = glm::min(lo, p);
    hi = glm::max(hi, p);
  }
  const float emax = std::max(1e-12f, *std::max_element(err.begin(), err.end()));
  const int size = 700;
  Canvas img(2 * size, size + 90);
  const std::vector<glm::vec3> src(source.begin(), source.end());
  std::vector<glm::vec3> grey(src.size(), glm::vec3(225, 215, 205)), col(src.size());
  for (std::size_t v = 0; v < src.size(); ++v) col[v] = heat(err[v] / emax);
  draw_front(img, mesh, src, grey, 0, 0, size, lo, hi);
  draw_front(img, mesh, decoded, col, size, 0, size, lo, hi);
  // Colour bar: 0 .. frame max, labelled in % of ES0.
  const int bx = size + 100, bw = size - 200, by = size + 20;
  for (int x = 0; x < bw; ++x)
    for (int y = 0; y < 24; ++y)
      img.px(bx + x, by + y, heat(static_cast<float>(x) / static_cast<float>(bw - 1)));
  img.text(bx - 10, by + 34, "0", 4);
  img.text(bx + bw / 2 - 40, by + 34, fmt("%.2f%%", 50.0 * emax / es0), 4);
  img.text(bx + bw - 60, by + 34, fmt("%.2f%%", 100.0 * emax / es0), 4);
  const std::vector<std::uint8_t> bytes = img.png();
  if (bytes.empty()) throw Error("PNG encoding failed");
  write_file_atomic(png, bytes);
}

// ---- The blendshape baseline (issue 15): what a careful user sends instead of FAPs. ----
// The rig's own channels, per frame: every morph weight quantised to 1/N, every eye and head
// angle (yaw, pitch, roll) to kAngleStepRad / N (0.5 rad over N steps, the weights' relative
// resolution over a gaze's range), temporal deltas of the integer levels, each channel with its
// own adaptive binary models (blendshape_baseline.hpp), cost = the ideal adaptive
// arithmetic-coding cost sum(-log2 p) ("blendshape", "blendshape-noreset") and the real cost
// of the same symbols coded one packet per frame, whole bytes, as our frames are
// ("blendshape-real", with refresh). `reset` = the same service as our stream: an intra frame
// (levels, not deltas) every intra period with every model restarted, so a viewer can join
// there; without it only frame 0 is intra and the models learn over the whole clip. Head
// translation is left out of both sides. The receiver has the same rig, so the baseline has no
// model error at all: its error is the quantisation's alone, measured on the head driven with
// the quantised channels against the head driven with the exact ones (same head motion on
// both), RMS over all vertices and frames.
constexpr double kAngleStepRad = 0.5;
constexpr std::array<int, 9> kBaselineLevels = {16, 24, 32, 48, 64, 96, 128, 192, 255};

bench::Levels quantise_drive(MorphDrive& d, int n) {
  const double astep = kAngleStepRad / n;
  bench::Levels l;
  l.frames = d.frames();
  const std::size_t nt = d.targets.size();
  std::vector<std::vector<glm::vec3>*> angles;
  for (auto* a : {&d.left_eye, &d.right_eye, &d.head})
    if (!a->empty()) angles.push_back(a);
  l.channels = nt + 3 * angles.size();
  l.v.resize(l.frames * l.channels);
  for (std::size_t f = 0; f < l.frames; ++f) {
    long* out = l.v.data() + f * l.channels;
    for (std::size_t t = 0; t < nt; ++t) {
      float& w = d.weights[f * nt + t];
      out[t] = std::lround(static_cast<double>(w) * n);
      w = static_cast<float>(static_cast<double>(out[t]) / n);
    }
    for (std::size_t a = 0; a < angles.size(); ++a)
      for (int c = 0; c < 3; ++c) {
        float& x = (*angles[a])[f][c];
        const long q = std::lround(static_cast<double>(x) / astep);
        out[nt + 3 * a + static_cast<std::size_t>(c)] = q;
        x = static_cast<float>(static_cast<double>(q) * astep);
      }
  }
  return l;
}

// The Face Cap glTF's own animation as a drive: the morph-weight channel and the eye groups'
// and head group's rotation channels, one frame per key (the file keys every frame), angles =
// the Euler YXZ (yaw, pitch, roll) of the rotation relative to the node's rest rotation. The
// file keeps them in four animations of one take (weights; grp_eyeLeft; grp_eyeRight;
// grp_transform), so every animation's channels are read; a rotated node named *eyeLeft* or
// *eyeRight* is that eye, any other the head.
// Returns the loaded model too, so the quantised drive can be written back into it.
struct OwnAnimation {
  tinygltf::Model model;
  MorphDrive drive;
  std::vector<int> weight_accessor;  // per weights channel
  struct Rotation {
    int accessor, node;
    std::size_t track;  // 0 left eye, 1 right eye, 2 head
  };
  std::vector<Rotation> rotation;  // per rotation channel
};

float* accessor_floats(tinygltf::Model& m, int accessor, std::size_t components) {
  const tinygltf::Accessor& a = m.accessors.at(static_cast<std::size_t>(accessor));
  const tinygltf::BufferView& bv = m.bufferViews.at(static_cast<std::size_t>(a.bufferView));
  if (a.componentType != TINYGLTF_COMPONENT_TYPE_FLOAT ||
      (bv.byteStride != 0 && bv.byteStride != components * sizeof(float)))
    throw Error("own animation: accessor " + std::to_string(accessor) + " is not packed float");
  tinygltf::Buffer& b = m.buffers.at(static_cast<std::size_t>(bv.buffer));
  const std::size_t off = bv.byteOffset + a.byteOffset;
  if (off + a.count * components * sizeof(float) > b.data.size())
    throw Error("own animation: accessor " + std::to_string(accessor) + " out of its buffer");
  return reinterpret_cast<float*>(b.data.data() + off);
}

glm::quat rest_rotation(const tinygltf::Node& nd) {
  return nd.rotation.size() == 4
             ? glm::quat(static_cast<float>(nd.rotation[3]), static_cast<float>(nd.rotation[0]),
                         static_cast<float>(nd.rotation[1]), static_cast<float>(nd.rotation[2]))
             : glm::quat(1.f, 0.f, 0.f, 0.f);
}

OwnAnimation own_animation(const std::string& glb, std::size_t frames) {
  OwnAnimation o;
  load_gltf_model(glb, o.model);
  if (o.model.animations.empty()) throw Error(glb + ": no animation");
  std::size_t nt = 0;
  std::vector<glm::vec3>* tracks[] = {&o.drive.left_eye, &o.drive.right_eye, &o.drive.head};
  for (const tinygltf::Animation& an : o.model.animations)
    for (const tinygltf::AnimationChannel& ch : an.channels) {
      const tinygltf::AnimationSampler& sm = an.samplers.at(static_cast<std::size_t>(ch.sampler));
      const tinygltf::Accessor& out = o.model.accessors.at(static_cast<std::size_t>(sm.output));
      const tinygltf::Node& nd = o.model.nodes.at(static_cast<std::size_t>(ch.target_node));
      if (ch.target_path == "weights") {
        const tinygltf::Mesh& mesh = o.model.meshes.at(static_cast<std::size_t>(nd.mesh));
        nt = mesh.weights.size() ? mesh.weights.size() : mesh.primitives.at(0).targets.size();
        if (nt == 0 || out.count != frames * nt)
          throw Error(glb + ": weights channel does not key every frame");
        if (mesh.extras.Has("targetNames"))
          for (std::size_t k = 0; k < nt; ++k)
            o.drive.targets.push_back(
                mesh.extras.Get("targetNames").Get(static_cast<int>(k)).Get<std::string>());
        else
          for (std::size_t k = 0; k < nt; ++k) o.drive.targets.push_back("t" + std::to_string(k));
        const float* w = accessor_floats(o.model, sm.output, 1);
        o.drive.weights.assign(w, w + frames * nt);
        o.weight_accessor.push_back(sm.output);
      } else if (ch.target_path == "rotation") {
        if (out.count != frames)
          throw Error(glb + ": rotation channel of '" + nd.name + "' does not key every frame");
        const std::size_t track = nd.name.find("eyeLeft") != std::string::npos    ? 0
                                  : nd.name.find("eyeRight") != std::string::npos ? 1
                                                                                  : 2;
        std::vector<glm::vec3>& t = *tracks[track];
        if (!t.empty()) throw Error(glb + ": a second rotation channel for '" + nd.name + "'");
        const float* q = accessor_floats(o.model, sm.output, 4);
        const glm::quat rest_inv = glm::inverse(rest_rotation(nd));
        for (std::size_t f = 0; f < frames; ++f) {
          const glm::quat l(q[4 * f + 3], q[4 * f], q[4 * f + 1], q[4 * f + 2]);
          float y = 0, x = 0, z = 0;
          glm::extractEulerAngleYXZ(glm::mat4_cast(rest_inv * l), y, x, z);
          t.emplace_back(y, x, z);
        }
        o.rotation.push_back({sm.output, ch.target_node, track});
      }
    }
  return o;
}

// Writes a (quantised) drive back into the own animation's channels and imports it.
AnimatedMesh import_own(OwnAnimation& o, const MorphDrive& d, const std::string& glb, double fps) {
  for (int acc : o.weight_accessor)
    std::copy(d.weights.begin(), d.weights.end(), accessor_floats(o.model, acc, 1));
  const std::vector<glm::vec3>* tracks[] = {&d.left_eye, &d.right_eye, &d.head};
  for (const OwnAnimation::Rotation& r : o.rotation) {
    float* q = accessor_floats(o.model, r.accessor, 4);
    const glm::quat rest = rest_rotation(o.model.nodes.at(static_cast<std::size_t>(r.node)));
    const std::vector<glm::vec3>& t = *tracks[r.track];
    for (std::size_t f = 0; f < t.size(); ++f) {
      const glm::vec3 a = t[f];
      const glm::quat l = rest * glm::quat_cast(glm::eulerAngleYXZ(a.x, a.y, a.z));
      q[4 * f] = l.x;
      q[4 * f + 1] = l.y;
      q[4 * f + 2] = l.z;
      q[4 * f + 3] = l.w;
    }
  }
  return import_gltf_model(o.model, glb, fps);
}

// RMS and max distance (model units) between two imports of the same head.
ErrorStats compare(const AnimatedMesh& a, const AnimatedMesh& b) {
  if (a.frames.size() != b.frames.size()) throw Error("baseline: imports differ in size");
  bench::ErrorAccumulator acc;
  const std::size_t nv = a.vertex_count();
  for (std::size_t f = 0; f < a.frame_count(); ++f)
    acc.add(f, a.frames.data() + f * nv, b.frames.data() + f * nv, nv);
  return acc.result();
}

// Bits per frame of `codec` (a blendshape baseline) on `input` at RMS error `rms_pct`,
// interpolated log-log between its two measured levels that bracket it; NaN outside them.
double bits_at(const std::vector<Row>& rows, const std::string& input, const std::string& codec,
               double rms_pct) {
  std::vector<std::pair<double, double>> pts;  // (rms %, bits)
  for (const Row& r : rows)
    if (r.input == input && r.codec == codec && r.rms_pct > 0 && r.bits_per_frame > 0)
      pts.emplace_back(r.rms_pct, r.bits_per_frame);
  std::sort(pts.begin(), pts.end());
  for (std::size_t i = 1; i < pts.size(); ++i)
    if (rms_pct >= pts[i - 1].first && rms_pct <= pts[i].first) {
      const double t =
          std::log(rms_pct / pts[i - 1].first) / std::log(pts[i].first / pts[i - 1].first);
      return std::exp(std::log(pts[i - 1].second) +
                      t * (std::log(pts[i].second) - std::log(pts[i - 1].second)));
    }
  return std::nan("");
}

// One line of the comparison: a fapstream setting against the baselines at its error.
struct Versus {
  const Row* row = nullptr;
  // NaN when outside the baseline's measured range.
  double reset_bits = 0, noreset_bits = 0, real_bits = 0;
};
std::vector<Versus> versus(const std::vector<Row>& rows) {
  std::vector<Versus> out;
  for (const Row& r : rows) {
    if (r.codec.rfind("fapstream", 0) != 0) continue;  // the default, scalar and transform rows
    Versus v;
    v.row = &r;
    v.reset_bits = bits_at(rows, r.input, "blendshape", r.rms_pct);
    v.noreset_bits = bits_at(rows, r.input, "blendshape-noreset", r.rms_pct);
    v.real_bits = bits_at(rows, r.input, "blendshape-real", r.rms_pct);
    bool any = false;
    for (const Row& b : rows) any = any || (b.input == r.input && b.codec == "blendshape");
    if (any) out.push_back(v);
  }
  return out;
}

std::string ratio_text(double ours, double theirs) {
  if (std::isnan(theirs)) return "-";
  char b[32];
  std::snprintf(b, sizeof b, "%.2f", ours / theirs);
  return b;
}

std::string hold_text(double h) {
  char b[32];
  std::snprintf(b, sizeof b, "%g", h);
  return b;
}

}  // namespace

int main(int argc, char** argv) {
  bool json = false;
  // Defaults: the CMake cache's FAPSTREAM_DATA_DIR and the source tree of this file.
  std::string data = FAPSTREAM_DATA_DIR;
  std::string source = std::filesystem::path(__FILE__).parent_path().parent_path().string();
  std::string which = "builtin,facecap,s07,s88,apfel,alex", heatmap;
  // The Face Cap rows' FAT: the clip fit by default, so these rows stay the codec's figures on
  // the model fitted to them (the encoder's own default is --fat-source auto).
  std::string fat_source = "animation";
  std::string fap_fit = "mesh";  // --fap-fit: as the encoder's (mesh: fitted through the FAT)
  double fat_ridge = 0;          // --fat-ridge: as the encoder's (0 = its default)
  // --eye-axes: empty = as `encoder --listen` resolves its default for each input.
  std::string eye_axes;
  std::vector<double> holds{0.0, kDefaultHold};
  bool train_priors = false;
  bool no_head = false;
  std::vector<double> prior_sum;  // --train-priors: prior_costs summed over the transform rows
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    if (a == "--json")
      json = true;
    else if (a == "--no-head")
      no_head = true;
    else if (a == "--train-priors")
      train_priors = true;
    else if (a == "--data" && i + 1 < argc)
      data = argv[++i];
    else if (a == "--source" && i + 1 < argc)
      source = argv[++i];
    else if (a == "--inputs" && i + 1 < argc)
      which = argv[++i];
    else if (a == "--fat-source" && i + 1 < argc)
      fat_source = argv[++i];
    else if (a == "--fap-fit" && i + 1 < argc)
      fap_fit = argv[++i];
    else if (a == "--fat-ridge" && i + 1 < argc)
      fat_ridge = std::strtod(argv[++i], nullptr);
    else if (a == "--eye-axes" && i + 1 < argc)
      eye_axes = argv[++i];
    else if (a == "--heatmap" && i + 1 < argc)
      heatmap = argv[++i];
    else if (a == "--holds" && i + 1 < argc) {
      holds.clear();
      std::stringstream hs(argv[++i]);
      for (std::string h; std::getline(hs, h, ',');) {
        char* end = nullptr;
        const double v = std::strtod(h.c_str(), &end);
        if (h.empty() || *end || !(v >= 0 && v <= kMaxHold)) {
          std::fprintf(stderr, "bench_rate_distortion: --holds: '%s' is not in 0..%g\n", h.c_str(),
                       kMaxHold);
          return 2;
        }
        holds.push_back(v);
      }
    } else {
      std::fprintf(stderr,
                   "usage: bench_rate_distortion [--json] [--data DIR] [--source DIR] [--inputs "
                   "builtin,facecap,s07,s88,apfel,alex] "
                   "[--heatmap OUT.png] [--holds H1,H2,...] [--fat-source S] [--fap-fit "
                   "mesh|fdp] [--fat-ridge X] [--eye-axes fitted|clip|head] [--no-head] "
                   "[--train-priors]\n");
      return 2;
    }
  }
  const std::string glb = data + "/threejs-facecap/facecap_decoded.glb";
  const std::string fdp = source + "/examples/facecap/facecap.fdp";
  const std::map<std::string, std::string> captures{
      {"s07", "S07-001"}, {"s88", "S88-001"}, {"apfel", "apfel"}, {"alex", "alex_rom_3"}};
  std::vector<Input> inputs;
  std::stringstream ws(which);
  for (std::string n; std::getline(ws, n, ',');) {
    Input in;
    in.name = n;
    in.opt.quiet = true;
    in.opt.fap_fit = fap_fit;
    if (n == "builtin") {
      in.name = "built-in (20k v, 10 s)";
    } else if (n == "facecap" || captures.count(n)) {
      if (!std::filesystem::exists(glb)) {
        std::fprintf(stderr, "note: %s missing, input %s skipped\n", glb.c_str(), n.c_str());
        continue;
      }
      in.opt.input = glb;
      in.opt.fdp = fdp;
      in.opt.fat_source = fat_source;
      in.opt.fat_ridge = fat_ridge;
      in.name = "facecap";
      if (const auto c = captures.find(n); c != captures.end()) {
        in.opt.weights = data + "/livelinkface-csv/" + c->second + ".csv";
        in.name = "livelink/" + c->second;
      }
      in.opt.eye_axes = eye_axes.empty() ? bench::eye_axes_as_listen(in.opt) : eye_axes;
    } else {
      std::fprintf(stderr, "unknown input '%s'\n", n.c_str());
      return 2;
    }
    inputs.push_back(in);
  }

  if (holds.empty()) {
    std::fprintf(stderr, "bench_rate_distortion: --holds needs at least one value\n");
    return 2;
  }
  // The heat map shows the default setting when it is measured.
  const double heat_hold = std::find(holds.begin(), holds.end(), kDefaultHold) != holds.end()
                               ? kDefaultHold
                               : holds.front();
  std::vector<Row> rows;
  std::vector<Baselines> base;
  try {
    for (const Input& in : inputs) {
      const auto t0 = std::chrono::steady_clock::now();
      const AnalysisResult r = extract(in.opt);
      const double ex_s =
          std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
      const AnimatedMesh src = head_removed_source(in.opt, r);
      validate_face_model(r.model, in.name);
      // What a viewer receives: the protocol 3 preamble's reconstruction of the model (the
      // encoder streams and tunes on exactly this), so the errors are end to end.
      const FaceModel model = reconstruct_preamble(r.model);
      const DeformPlan plan(model);
      const double es0 = model.fapu.ES0, fps = r.faps.fps;
      const std::size_t nf = r.faps.frames.size(), nv = plan.vertex_count();
      Baselines b;
      b.input = in.name;
      b.raw_kbps = 96.0 * static_cast<double>(nv) * fps / 1000.0;
      b.arkit_kbps = 61.0 * 32.0 * fps / 1000.0;
      b.livelink_kbps = 264.0 * 8.0 * fps / 1000.0;
      b.extract_s = ex_s;
      b.extract_rms_pct = r.recon_rms_pct_es0;
      b.extract_max_pct = r.recon_max_pct_es0;
      b.neutral_rest = r.neutral_rest;
      base.push_back(b);

      CodecParams p;
      p.intra_period = intra_period_for(fps, 2.0);
      for (const FapFrame& f : r.faps.frames) p.mask |= f.mask;
      if (no_head)
        for (int h = 48; h <= 50; ++h) p.mask.reset(static_cast<std::size_t>(h - 1));
      auto add = [&](const std::string& codec, int q, double hold, double bits,
                     const ErrorStats& e) {
        Row row;
        row.input = in.name;
        row.codec = codec;
        row.q = q;
        row.hold = hold;
        row.frames = nf;
        row.vertices = nv;
        row.fps = fps;
        row.faps = static_cast<int>(p.mask.count());
        row.bits_per_frame = bits;
        row.kbps = bits * fps / 1000.0;
        row.rms_pct = 100.0 * e.rms / es0;
        row.max_pct = 100.0 * e.max / es0;
        row.worst_frame = e.worst_frame;
        row.worst_frame_rms_pct = 100.0 * e.worst_frame_rms / es0;
        rows.push_back(row);
      };
      add("floor", 0, 0, 0, measure(plan, r.faps.frames, src));
      std::vector<FapFrame> decoded;
      // "fapstream" is the encoder's default for a known clip (choose_transform: the transform
      // where it codes the clip better); "fapstream-scalar" every FAP on its own
      // (--fap-transform off), "fapstream-transform" the transform always.
      enum class Variant { kMpeg4, kScalar, kTransform, kDefault };
      for (Variant var :
           {Variant::kMpeg4, Variant::kScalar, Variant::kTransform, Variant::kDefault})
        for (int q : {1, 2, 4, 8, 16})
          for (double hold : holds) {
            if (q == 16 && (var == Variant::kMpeg4 || var == Variant::kScalar)) continue;
            const CodecId c = var == Variant::kMpeg4 ? CodecId::kMpeg4 : CodecId::kFapstream;
            p.codec = c;
            p.fap_quant = q;
            p.transform = {};
            p.predict.fill(FapPredictor{});
            p.intra_max.fill(0);
            p.inter_max.fill(0);
            const QuantTuning tuning = hold_tuning(model, q, hold);  // as the encoder does
            if (var == Variant::kDefault) {
              choose_transform(p, model, r.faps.frames, tuning);
            } else {
              if (var == Variant::kTransform) fit_transform(p, model, r.faps.frames);
              fit_codec(p, r.faps.frames, tuning);
            }
            if (train_priors && var == Variant::kTransform && hold == kDefaultHold && q <= 4) {
              const std::vector<double> c = prior_costs(p, r.faps.frames, tuning);
              if (prior_sum.empty()) prior_sum.assign(c.size(), 0.0);
              for (std::size_t k = 0; k < c.size(); ++k) prior_sum[k] += c[k];
            }
            const std::size_t bytes = code(p, tuning, r.faps.frames, decoded);
            const bool heat = !heatmap.empty() && in.name == "facecap" &&
                              var == Variant::kDefault && q == 1 && hold == heat_hold;
            ErrorStats e = measure(plan, decoded, src);
            if (heat) {
              std::vector<float> err;
              std::vector<glm::vec3> pos;
              e = measure(plan, decoded, src, static_cast<long>(e.worst_frame), &err, &pos);
              write_heatmap(heatmap, model.mesh, src.frame(e.worst_frame), pos, err, es0);
              std::fprintf(stderr, "wrote %s (frame %zu, rms %.3f%%, max %.3f%% of ES0)\n",
                           heatmap.c_str(), e.worst_frame, 100.0 * e.worst_frame_rms / es0,
                           100.0 * *std::max_element(err.begin(), err.end()) / es0);
            }
            add(var == Variant::kScalar      ? "fapstream-scalar"
                : var == Variant::kTransform ? "fapstream-transform"
                                             : std::string(codec_name(c)),
                q, hold, 8.0 * static_cast<double>(bytes) / static_cast<double>(nf), e);
            SessionInfo info;
            info.codec = p;
            rows.back().session_bytes = encode_session_info(info).size();
          }
      // The blendshape baseline on the rigged head's own channels (not for the built-in face,
      // which has no blendshape rig).
      if (!in.opt.input.empty()) {
        std::optional<OwnAnimation> own;
        MorphDrive exact;
        AnimatedMesh ref;
        if (in.opt.weights.empty()) {
          own.emplace(own_animation(in.opt.input, nf));
          exact = own->drive;
          ref = import_own(*own, exact, in.opt.input, fps);
        } else {
          exact = drive_from_livelink(read_livelink_csv(in.opt.weights));
          ref = import_gltf_driven(in.opt.input, exact);
        }
        for (int n : kBaselineLevels) {
          MorphDrive dq = exact;
          if (no_head) dq.head.clear();  // quantise_drive codes the tracks that are there
          const bench::Levels lv = quantise_drive(dq, n);
          dq.head = exact.head;  // head motion costs bits but is not part of the error
          const AnimatedMesh qm =
              own ? import_own(*own, dq, in.opt.input, fps) : import_gltf_driven(in.opt.input, dq);
          const ErrorStats e = compare(qm, ref);
          const double per = 1.0 / static_cast<double>(nf);
          const int period = p.intra_period;
          add("blendshape", n, 0, bench::baseline_bits(lv, true, period) * per, e);
          add("blendshape-noreset", n, 0, bench::baseline_bits(lv, false, period) * per, e);
          add("blendshape-real", n, 0, bench::baseline_real_bits(lv, true, period) * per, e);
        }
      }
    }
  } catch (const Error& e) {
    std::fprintf(stderr, "bench_rate_distortion: %s\n", e.what());
    return 1;
  }

  if (train_priors) {
    // Per trained context the index that codes the pooled symbols cheapest (0: the hand-set
    // default is as good), as a C++ table for fap_codec.cpp.
    std::printf("// bench_rate_distortion --train-priors --inputs %s\n", which.c_str());
    const std::size_t w = kMaxPriorIndex + 1;
    double saved = 0;
    for (std::size_t i = 0; i < kTrainedContexts; ++i) {
      int best = 0;
      for (int s = 1; s < static_cast<int>(w); ++s)
        if (prior_sum[i * w + static_cast<std::size_t>(s)] < prior_sum[i * w + best] - 1.0)
          best = s;
      saved += prior_sum[i * w] - prior_sum[i * w + static_cast<std::size_t>(best)];
      std::printf("%d,%s", best, i % 20 == 19 ? "\n" : " ");
    }
    std::printf("\n// %.0f bits saved over the pooled rows\n", saved);
    return 0;
  }
  if (json) {
    std::printf("{\n  \"inputs\": [\n");
    for (std::size_t i = 0; i < base.size(); ++i) {
      const Baselines& b = base[i];
      std::printf(
          "    {\"input\": \"%s\", \"raw_vertex_kbit_per_s\": %.1f, \"arkit_weights_kbit_per_s\": "
          "%.2f, "
          "\"livelink_packet_kbit_per_s\": %.2f, \"extract_seconds\": %.2f, "
          "\"extract_recon_rms_pct_es0\": %.4f, "
          "\"extract_recon_max_pct_es0\": %.4f, \"neutral\": \"%s\"}%s\n",
          b.input.c_str(), b.raw_kbps, b.arkit_kbps, b.livelink_kbps, b.extract_s,
          b.extract_rms_pct, b.extract_max_pct, b.neutral_rest ? "rest" : "frame 0",
          i + 1 < base.size() ? "," : "");
    }
    std::printf("  ],\n  \"rows\": [\n");
    for (std::size_t i = 0; i < rows.size(); ++i) {
      const Row& r = rows[i];
      std::printf(
          "    {\"input\": \"%s\", \"codec\": \"%s\", \"fap_quant\": %d, \"hold\": %.3g, "
          "\"frames\": %zu, "
          "\"vertices\": %zu, "
          "\"fps\": %.4g, \"faps\": %d, \"bits_per_frame\": %.2f, \"kbit_per_s\": %.4f, "
          "\"rms_pct_es0\": %.4f, "
          "\"max_pct_es0\": %.4f, \"worst_frame\": %zu, \"worst_frame_rms_pct_es0\": %.4f, "
          "\"session_info_bytes\": %zu}%s\n",
          r.input.c_str(), r.codec.c_str(), r.q, r.hold, r.frames, r.vertices, r.fps, r.faps,
          r.bits_per_frame, r.kbps, r.rms_pct, r.max_pct, r.worst_frame, r.worst_frame_rms_pct,
          r.session_bytes, i + 1 < rows.size() ? "," : "");
    }
    std::printf("  ],\n  \"vs_baseline\": [\n");
    const std::vector<Versus> vs = versus(rows);
    auto num = [](double x) { return std::isnan(x) ? std::string("null") : fmt("%.2f", x); };
    for (std::size_t i = 0; i < vs.size(); ++i) {
      const Row& r = *vs[i].row;
      std::printf(
          "    {\"input\": \"%s\", \"codec\": \"%s\", \"fap_quant\": %d, \"hold\": %.3g, "
          "\"rms_pct_es0\": %.4f, "
          "\"bits_per_frame\": %.2f, \"blendshape_bits_per_frame\": %s, "
          "\"blendshape_noreset_bits_per_frame\": %s, \"blendshape_real_bits_per_frame\": %s}%s\n",
          r.input.c_str(), r.codec.c_str(), r.q, r.hold, r.rms_pct, r.bits_per_frame,
          num(vs[i].reset_bits).c_str(), num(vs[i].noreset_bits).c_str(),
          num(vs[i].real_bits).c_str(), i + 1 < vs.size() ? "," : "");
    }
    std::printf("  ]\n}\n");
    return 0;
  }
  std::printf(
      "| input | frames | vertices | fps | FAPs | codec | q | hold | bits/frame | kbit/s | rms %% "
      "ES0 | "
      "max %% ES0 | worst frame (rms %%) | SessionInfo B |\n");
  std::printf("|---|---:|---:|---:|---:|---|---:|---:|---:|---:|---:|---:|---:|---:|\n");
  for (const Row& r : rows)
    std::printf(
        "| %s | %zu | %zu | %.4g | %d | %s | %s | %s | %.1f | %.2f | %.3f | %.2f | %zu (%.3f) | "
        "%s |\n",
        r.input.c_str(), r.frames, r.vertices, r.fps, r.faps,
        r.codec == "floor" ? "unquantised (floor)" : r.codec.c_str(),
        r.q ? std::to_string(r.q).c_str() : "-",
        r.q && r.codec.rfind("blendshape", 0) != 0 ? hold_text(r.hold).c_str() : "-",
        r.bits_per_frame, r.kbps, r.rms_pct, r.max_pct, r.worst_frame, r.worst_frame_rms_pct,
        r.session_bytes ? std::to_string(r.session_bytes).c_str() : "-");
  std::printf(
      "\n| input | codec | q | hold | rms %% ES0 | bits/frame | blendshape bits/frame at that "
      "error | ratio | blendshape without refresh | ratio | ratio with SessionInfo once per "
      "pass | blendshape coded for real (packets) | ratio |\n");
  std::printf("|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|\n");
  for (const Versus& v : versus(rows)) {
    const Row& r = *v.row;
    // A viewer who watches the clip once pays the SessionInfo (the transform's basis) too.
    const double once = r.bits_per_frame +
                        8.0 * static_cast<double>(r.session_bytes) / static_cast<double>(r.frames);
    std::printf("| %s | %s | %d | %s | %.3f | %.1f | %s | %s | %s | %s | %s | %s | %s |\n",
                r.input.c_str(), r.codec.c_str(), r.q, hold_text(r.hold).c_str(), r.rms_pct,
                r.bits_per_frame,
                std::isnan(v.reset_bits) ? "-" : fmt("%.1f", v.reset_bits).c_str(),
                ratio_text(r.bits_per_frame, v.reset_bits).c_str(),
                std::isnan(v.noreset_bits) ? "-" : fmt("%.1f", v.noreset_bits).c_str(),
                ratio_text(r.bits_per_frame, v.noreset_bits).c_str(),
                ratio_text(once, v.reset_bits).c_str(),
                std::isnan(v.real_bits) ? "-" : fmt("%.1f", v.real_bits).c_str(),
                ratio_text(r.bits_per_frame, v.real_bits).c_str());
  }
  std::printf(
      "\n| input | neutral | extraction s | extraction rms / max %% ES0 | raw xyz kbit/s | ARKit "
      "61 x f32 kbit/s | Live Link packet (264 B) kbit/s |\n");
  std::printf("|---|---|---:|---:|---:|---:|---:|\n");
  for (const Baselines& b : base)
    std::printf("| %s | %s | %.1f | %.3f / %.2f | %.0f | %.1f | %.1f |\n", b.input.c_str(),
                b.neutral_rest ? "rest pose" : "frame 0", b.extract_s, b.extract_rms_pct,
                b.extract_max_pct, b.raw_kbps, b.arkit_kbps, b.livelink_kbps);
  return 0;
}
