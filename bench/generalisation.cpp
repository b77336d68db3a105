// bench_generalisation: does a model + FAT sent once play FAP streams it was not fitted on?
// For the Face Cap head (credit: Face Cap by Bannaflak) and its FDP map, one model per FAT
// source (rows): "shapes" (the training drive of the head's own morph targets, training.hpp),
// "own" (the glTF's own animation) and each Live Link Face capture (Alexandre Donciu-Julin,
// MIT) driving the head. Then every capture's FAPs (columns: own animation and the captures)
// are played on every model and compared with the head driven directly by that capture:
//   R = RMS(played - direct) / RMS(neutral - direct), over all vertices and frames,
// the direct frames rigidly aligned (head motion removed as the analysis does). The captures'
// head and eye angles are set to 0 (the blendshape FAT alone is measured); the own animation
// keeps its eyes. Also printed: RMS error in % of ES0, and how many of the capture's frames
// have a FAP outside the FAT's fitted range (extrapolation).
//
//   bench_generalisation [--json] [--data DIR] [--fdp MAP] [--rows a,b] [--cols a,b]
//                        [--max-frames N]
// names: shapes own s07 s88 apfel alex (default all, rows and columns); a row "shapes+NAME"
// fits the FAT on the drive and that clip together (with the clip's weights, as the encoder
// does: in the targets' span; --free-both: without, as before 2026-12-23; --eye-axes clip: its
// eyes on the clip's axes, as the encoder's --eye-axes clip; fitted, the default: the drive's);
// --preamble prints each row's coded Model and Fat payload bytes; --fap-fit fdp plays the FDP
// readings (what a stream made without this FAT carries) instead of the FAPs fitted through the FAT
// (the encoder's default, --fap-fit mesh); --max-frames cuts every capture to its first N frames (0
// = whole). --eyes keep leaves the captures' eye angles in. Diagnosis (docs/extraction.md "FAT
// source"): --diag (error per sub-mesh), --no-gaze (eyeLook weights zeroed), --no-head (no
// head-motion fit on the clips); fit settings of the clip rows --intervals N --ridge R --coverage C
// --keep K --locality 0|1, of the shapes rows
// --shape-intervals --shape-ridge --shape-coverage; drive --train-random N (per target)
// --train-active A --train-pairs 0|1 --train-steps N; --fat-ridge-foreign X (and its threshold
// --foreign-below T) the foreign-direction ridge of every row's lsq FAT fit
// (AnalysisOptions::fat_foreign_ridge, encoder --fat-ridge-foreign; the shapes row's in-span
// refit does not use it). --codec also codes every cell's FAPs at q1 (default hold) three
// ways and prints bits/frame and the error against the direct drive: "live" = FAP by FAP,
// fitted on the row's training FAPs (what `encoder --livelink` does with that model),
// "live-transform" = the transform fitted on the row's training FAPs, "file" = the encoder's
// choice fitted on the clip itself (a file it knows in full).
#include <array>
#include <chrono>
#include <cstdio>
#include <cstring>
#include <map>
#include <sstream>
#include <string>
#include <vector>

#include <cmath>

#include <glm/geometric.hpp>

#include "fapstream/common/error.hpp"
#include "fapstream/common/face_model.hpp"
#include "fapstream/common/fdp_map.hpp"
#include "fapstream/encoder/extract.hpp"
#include "fapstream/encoder/import.hpp"
#include "fapstream/encoder/livelink.hpp"
#include "fapstream/encoder/tuning.hpp"
#include "fapstream/protocol/fap_codec.hpp"
#include "fapstream/protocol/preamble.hpp"

#include "bench_source.hpp"

using namespace fapstream;

namespace {

std::vector<std::string> split(const std::string& s) {
  std::vector<std::string> out;
  std::stringstream ss(s);
  for (std::string x; std::getline(ss, x, ',');)
    if (!x.empty()) out.push_back(x);
  return out;
}

struct Clip {
  std::string name;
  AnimatedMesh world;  // as imported
  MorphDrive drive;    // the weights that made it
};

struct Cell {
  double r = 0, pct = 0;
  std::size_t outside = 0, frames = 0;
  // --codec: bits/frame and RMS error (% ES0) of the three codings (live, live-transform, file)
  std::array<double, 3> bits{}, coded_pct{};
};

// Every range at its widest: a live stream's values are not known in advance, and the
// fapstream codec's bits do not depend on the ranges (they only bound what a decoder accepts).
void open_ranges(CodecParams& p) {
  for (int fap = 3; fap <= kNumFaps; ++fap) {
    const auto i = static_cast<std::size_t>(fap - 1);
    if (!p.mask.test(i)) continue;
    const int widest = is_transformed(p, fap) ? kMaxCoefRange : kMaxRange;
    p.intra_max[i] = p.inter_max[i] = static_cast<std::uint16_t>(widest);
  }
}

// The three codings of `faps` (the clip on the row's model) against `clip` (head frame, head
// motion removed); `training` = the FAPs the row's model came with.
void code_cell(const FaceModel& model, const std::vector<FapFrame>& training,
               const std::vector<FapFrame>& faps, double fps, const AnimatedMesh& clip, Cell& c) {
  const DeformPlan plan(model);
  const QuantTuning tuning = hold_tuning(model, 1, kDefaultHold);
  for (int v = 0; v < 3; ++v) {
    CodecParams p;
    p.codec = CodecId::kFapstream;
    p.fap_quant = 1;
    p.intra_period = intra_period_for(fps, 2.0);
    for (const FapFrame& f : training) p.mask |= f.mask;
    for (const FapFrame& f : faps) p.mask |= f.mask;
    if (v == 2) {
      choose_transform(p, model, faps, tuning);
    } else {
      if (v == 1) fit_transform(p, model, training);
      fit_codec(p, training, tuning, false);  // as the hub does for live input: no priors
      open_ranges(p);
    }
    std::vector<FapFrame> decoded;
    const std::size_t bytes = bench::code(p, tuning, faps, decoded);
    c.bits[static_cast<std::size_t>(v)] =
        8.0 * static_cast<double>(bytes) / static_cast<double>(faps.size());
    c.coded_pct[static_cast<std::size_t>(v)] =
        100.0 * bench::measure(plan, decoded, clip).rms / model.fapu.ES0;
  }
}

}  // namespace

int main(int argc, char** argv) {
  std::string shared = FAPSTREAM_DATA_DIR;  // the repository's data/
  std::string fdp_path = std::string(FAPSTREAM_SOURCE_DIR) + "/examples/facecap/facecap.fdp";
  std::vector<std::string> rows{"shapes", "own", "s07", "s88", "apfel", "alex"};
  std::vector<std::string> cols{"own", "s07", "s88", "apfel", "alex"};
  bool json = false;
  int intervals = 3;
  double keep = 0.35;
  double coverage = 0.8;
  bool keep_eyes = false;
  bool locality = true;
  bool diag = false;
  bool no_gaze = false;
  bool no_head = false;
  bool free_both = false;      // "shapes+NAME" rows without the in-span refit (as before)
  bool eye_axes_clip = false;  // --eye-axes clip|fitted: "shapes+NAME" rows' eyes on the clip's
  bool fap_fit = true;  // --fap-fit mesh|fdp: the played FAPs fitted through the FAT (encoder)
  bool print_preamble = false;
  bool codec = false;
  double ridge = 1e-4;
  double ridge_foreign = 0, foreign_below = AnalysisOptions{}.fat_foreign_below;
  std::size_t max_frames = 0;
  ShapeTrainingOptions training;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    auto next = [&]() -> std::string {
      if (i + 1 >= argc) throw Error(a + " needs a value");
      return argv[++i];
    };
    if (a == "--json")
      json = true;
    else if (a == "--data")
      shared = next();
    else if (a == "--fdp")
      fdp_path = next();
    else if (a == "--rows")
      rows = split(next());
    else if (a == "--cols")
      cols = split(next());
    else if (a == "--max-frames")
      max_frames = std::stoul(next());
    else if (a == "--train-random")
      training.random_per_target = std::stoi(next());
    else if (a == "--train-active")
      training.random_active = std::stod(next());
    else if (a == "--train-pairs")
      training.pairs = next() != "0";
    else if (a == "--train-steps")
      training.single_steps = std::stoi(next());
    else if (a == "--intervals")
      intervals = std::stoi(next());
    else if (a == "--shape-intervals")
      training.intervals_per_side = std::stoi(next());
    else if (a == "--shape-ridge")
      training.ridge = std::stod(next());
    else if (a == "--shape-coverage")
      training.coverage = std::stod(next());
    else if (a == "--keep")
      keep = std::stod(next());
    else if (a == "--coverage")
      coverage = std::stod(next());
    else if (a == "--eyes")
      keep_eyes = next() == "keep";
    else if (a == "--locality")
      locality = next() != "0";
    else if (a == "--diag")
      diag = true;
    else if (a == "--no-gaze")
      no_gaze = true;
    else if (a == "--codec")
      codec = true;
    else if (a == "--no-head")
      no_head = true;
    else if (a == "--free-both")
      free_both = true;
    else if (a == "--eye-axes")
      eye_axes_clip = std::string(next()) == "clip";
    else if (a == "--fap-fit")
      fap_fit = std::string(next()) != "fdp";
    else if (a == "--preamble")
      print_preamble = true;
    else if (a == "--ridge")
      ridge = std::stod(next());
    else if (a == "--fat-ridge-foreign")
      ridge_foreign = std::stod(next());
    else if (a == "--foreign-below")
      foreign_below = std::stod(next());
    else {
      std::fprintf(stderr, "bench_generalisation: unknown option %s\n", a.c_str());
      return 2;
    }
  }
  try {
    const std::string glb = shared + "/threejs-facecap/facecap_decoded.glb";
    const std::map<std::string, std::string> csv{{"s07", "S07-001.csv"},
                                                 {"s88", "S88-001.csv"},
                                                 {"apfel", "apfel.csv"},
                                                 {"alex", "alex_rom_3.csv"}};
    auto load = [&](const std::string& n) {
      Clip c;
      c.name = n;
      if (n == "own") {
        c.world = import_gltf(glb, 0, {}, &c.drive);
      } else {
        const auto it = csv.find(n);
        if (it == csv.end()) throw Error("unknown clip '" + n + "'");
        MorphDrive d = drive_from_livelink(
            read_livelink_csv(shared + "/livelinkface-csv/" + it->second, max_frames));
        d.head.clear();  // the blendshape FAT alone: no head or eye rotation
        if (no_gaze)     // diagnosis: the skin motion of the gaze shapes out of the capture
          for (std::size_t t = 0; t < d.targets.size(); ++t)
            if (d.targets[t].rfind("eyeLook", 0) == 0)
              for (std::size_t f = 0; f < d.frames(); ++f)
                d.weights[f * d.targets.size() + t] = 0.f;
        if (!keep_eyes) {
          d.left_eye.clear();
          d.right_eye.clear();
        }
        c.world = import_gltf_driven(glb, d);
        c.drive = std::move(d);
      }
      if (max_frames && c.world.frame_count() > max_frames) {
        c.world.frames.resize(max_frames * c.world.vertex_count());
        if (c.drive.frames() > max_frames)
          c.drive.weights.resize(max_frames * c.drive.targets.size());
      }
      return c;
    };
    AnimatedMesh probe = import_gltf(glb);
    const FdpMap fdps = read_fdp_map(fdp_path, probe.vertex_count());
    AnalysisOptions ao;
    ao.progress = false;
    ao.intervals_per_side = intervals;
    ao.fat_keep_pct_es0 = keep;
    ao.fat_coverage = coverage;
    ao.fat_locality = locality;
    ao.fat_ridge = ridge;
    ao.fat_foreign_ridge = ridge_foreign;
    ao.fat_foreign_below = foreign_below;
    ao.fap_fit_mesh = fap_fit;
    ao.eye_axes_from_clip = eye_axes_clip;

    std::map<std::string, Clip> clips;
    for (const std::string& n : cols) clips.emplace(n, load(n));
    std::vector<AnalysisResult> models;
    std::vector<double> build_s;
    for (const std::string& n : rows) {
      const auto t0 = std::chrono::steady_clock::now();
      if (n == "shapes") {
        models.push_back(analyse_shapes(glb, fdps, ao, training));
      } else if (n.rfind("shapes+", 0) == 0) {  // the drive and a clip together
        Clip c = load(n.substr(7));
        models.push_back(analyse_shapes(glb, fdps, ao, training, &c.world,
                                        c.drive.frames() && !free_both ? &c.drive : nullptr));
      } else {
        Clip c = load(n);
        models.push_back(analyse_animation(c.world, fdps, ao, true));
      }
      build_s.push_back(
          std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count());
      std::size_t entries = 0;
      for (const FatTable& t : models.back().model.fat.tables)
        for (const FatMeshEntry& e : t.meshes) entries += e.vertices.size();
      std::fprintf(stderr,
                   "model %s: %zu training frames, fit error %.3f%% ES0, %zu (vertex, FAP) "
                   "entries, %.1f s\n",
                   n.c_str(), models.back().training_frames, models.back().recon_rms_pct_es0,
                   entries, build_s.back());
      if (print_preamble) {
        const CodedPreamble cp = code_preamble(models.back().model);
        std::fprintf(stderr, "  preamble: Model %zu + Fat %zu bytes\n", cp.model_payload.size(),
                     cp.fat_payload.size());
      }
    }
    std::vector<std::vector<Cell>> cells(rows.size(), std::vector<Cell>(cols.size()));
    for (std::size_t j = 0; j < cols.size(); ++j)
      for (std::size_t i = 0; i < rows.size(); ++i) {
        AnimatedMesh clip = clips.at(cols[j]).world;
        AnalysisResult r = models[i];
        AnalysisOptions po = ao;
        if (no_head) po.head_motion = HeadMotionMethod::kNone;
        play_clip(r, clip, po);
        Cell& c = cells[i][j];
        const double motion = motion_rms(r.model.mesh.positions, clip);
        c.pct = r.recon_rms_pct_es0;
        c.r = c.pct * 0.01 * r.model.fapu.ES0 / motion;
        c.frames = clip.frame_count();
        if (diag) {  // where the error is: per sub-mesh RMS, % ES0
          std::vector<glm::vec3> out(clip.vertex_count());
          std::vector<double> sum(clip.mesh.submeshes.size(), 0.0);
          for (std::size_t f = 0; f < clip.frame_count(); ++f) {
            FapFrame fr = r.faps.frames[f];
            for (int h = 48; h <= 50; ++h) fr.clear(h);
            deform_reference(r.model, fr, nullptr, out);
            const auto src = clip.frame(f);
            for (std::size_t k = 0; k < clip.mesh.submeshes.size(); ++k) {
              const SubMesh& sm = clip.mesh.submeshes[k];
              for (std::uint32_t v = sm.first_vertex; v < sm.first_vertex + sm.vertex_count; ++v)
                sum[k] += glm::dot(out[v] - src[v], out[v] - src[v]);
            }
          }
          std::fprintf(stderr, "%s on %s:", rows[i].c_str(), cols[j].c_str());
          for (std::size_t k = 0; k < sum.size(); ++k)
            std::fprintf(stderr, " %s %.3f%%", clip.mesh.submeshes[k].name.c_str(),
                         100.0 *
                             std::sqrt(sum[k] / static_cast<double>(clip.vertex_count() *
                                                                    clip.frame_count())) /
                             r.model.fapu.ES0);
          std::fprintf(stderr, "\n");
        }
        c.outside = r.frames_outside_fat_range;
        if (codec) code_cell(r.model, models[i].faps.frames, r.faps.frames, r.faps.fps, clip, c);
      }
    if (json) {
      std::printf("{\"rows\": [");
      for (std::size_t i = 0; i < rows.size(); ++i)
        std::printf("%s\"%s\"", i ? ", " : "", rows[i].c_str());
      std::printf("], \"cols\": [");
      for (std::size_t j = 0; j < cols.size(); ++j)
        std::printf("%s\"%s\"", j ? ", " : "", cols[j].c_str());
      std::printf("], \"cells\": [");
      for (std::size_t i = 0; i < rows.size(); ++i) {
        std::printf("%s[", i ? ", " : "");
        for (std::size_t j = 0; j < cols.size(); ++j)
          std::printf("%s{\"R\": %.4f, \"pct_es0\": %.4f, \"outside\": %zu, \"frames\": %zu}",
                      j ? ", " : "", cells[i][j].r, cells[i][j].pct, cells[i][j].outside,
                      cells[i][j].frames);
        std::printf("]");
      }
      std::printf("]}\n");
      return 0;
    }
    std::printf(
        "R = RMS(played - direct) / RMS(neutral - direct); %% ES0 RMS; frames outside "
        "the FAT's fitted range\n\n| FAT source \\ FAPs of |");
    for (const std::string& c : cols) std::printf(" %s |", c.c_str());
    std::printf("\n|---|");
    for (std::size_t j = 0; j < cols.size(); ++j) std::printf("---|");
    std::printf("\n");
    for (std::size_t i = 0; i < rows.size(); ++i) {
      std::printf("| %s (%zu frames) |", rows[i].c_str(), models[i].training_frames);
      for (std::size_t j = 0; j < cols.size(); ++j)
        std::printf(" %.3f / %.3f%% / %zu |", cells[i][j].r, cells[i][j].pct, cells[i][j].outside);
      std::printf("\n");
    }
    if (codec) {
      std::printf(
          "\nq1, hold %g: bits/frame (RMS %% ES0) FAP by FAP fitted on the row's training FAPs "
          "(live) / the transform fitted on them (live-transform) / the encoder's choice fitted "
          "on the clip (file)\n\n| FAT source \\ FAPs of |",
          kDefaultHold);
      for (const std::string& c : cols) std::printf(" %s |", c.c_str());
      std::printf("\n|---|");
      for (std::size_t j = 0; j < cols.size(); ++j) std::printf("---|");
      std::printf("\n");
      for (std::size_t i = 0; i < rows.size(); ++i) {
        std::printf("| %s |", rows[i].c_str());
        for (std::size_t j = 0; j < cols.size(); ++j) {
          const Cell& c = cells[i][j];
          std::printf(" %.1f (%.3f) / %.1f (%.3f) / %.1f (%.3f) |", c.bits[0], c.coded_pct[0],
                      c.bits[1], c.coded_pct[1], c.bits[2], c.coded_pct[2]);
        }
        std::printf("\n");
      }
    }
    return 0;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "bench_generalisation: %s\n", e.what());
    return 1;
  }
}
