// bench_extract: extraction of the built-in face (default 50,000 vertices x 1,000 frames).
// Prints a table of stage times, throughput, peak memory and a raw-read baseline; --json
// prints the same as JSON. Options: --vertices N --frames N --threads N --fit lsq|paper
// --keep PCT (AnalysisOptions::fat_keep_pct_es0).
#include <sys/resource.h>

#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <string>

#include "fapstream/common/builtin_face.hpp"
#include "fapstream/encoder/analysis.hpp"
#include "fapstream/encoder/import.hpp"

using namespace fapstream;

static double now() {
  return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count();
}
static double peak_mb() {
  rusage u{};
  getrusage(RUSAGE_SELF, &u);
  return static_cast<double>(u.ru_maxrss) / 1024.0;  // Linux: KiB
}

int main(int argc, char** argv) {
  std::uint32_t vertices = 50000;
  std::size_t frames = 1000;
  int threads = 2;
  bool json = false;
  FatFitMethod fit = FatFitMethod::kLeastSquares;
  double keep = AnalysisOptions{}.fat_keep_pct_es0;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    if (a == "--json")
      json = true;
    else if (a == "--vertices" && i + 1 < argc)
      vertices = static_cast<std::uint32_t>(std::atoi(argv[++i]));
    else if (a == "--frames" && i + 1 < argc)
      frames = static_cast<std::size_t>(std::atoi(argv[++i]));
    else if (a == "--threads" && i + 1 < argc)
      threads = std::atoi(argv[++i]);
    else if (a == "--keep" && i + 1 < argc)
      keep = std::atof(argv[++i]);
    else if (a == "--fit" && i + 1 < argc)
      fit =
          std::strcmp(argv[++i], "paper") == 0 ? FatFitMethod::kPaper : FatFitMethod::kLeastSquares;
    else {
      std::fprintf(stderr,
                   "usage: bench_extract [--vertices N] [--frames N] [--threads N] [--fit "
                   "lsq|paper] [--keep PCT] [--json]\n");
      return 2;
    }
  }
  double t = now();
  const BuiltinFace face = make_builtin_face(vertices, 1);
  const FapSequence perf =
      make_builtin_performance(face, static_cast<double>(frames) / 25.0, 25.0, 1);
  AnimatedMesh anim = builtin_animated(face, perf);
  const double synth_s = now() - t;
  const double base_mb = peak_mb();
  const double positions_mb =
      static_cast<double>(anim.frames.size() * sizeof(glm::vec3)) / (1024.0 * 1024.0);
  // Raw read: one pass summing every coordinate (the floor for any streaming stage).
  t = now();
  double sum = 0;
  for (const glm::vec3& p : anim.frames) sum += static_cast<double>(p.x) + p.y + p.z;
  const double raw_s = now() - t;
  AnalysisOptions o;
  o.threads = threads;
  o.fat_fit = fit;
  o.fat_keep_pct_es0 = keep;
  o.progress = false;
  t = now();
  const AnalysisResult r = analyse(anim, face.model.fdps, o);
  const double total_s = now() - t;
  const double vf =
      static_cast<double>(anim.vertex_count()) * static_cast<double>(anim.frame_count());
  const double peak = peak_mb();
  const StageSeconds& s = r.seconds;
  if (json) {
    std::printf(
        "{\"vertices\": %zu, \"frames\": %zu, \"threads\": %d, \"fat_fit\": \"%s\", \"synth_s\": "
        "%.3f, "
        "\"raw_read_s\": %.4f, \"neutral_s\": %.3f, \"head_motion_s\": %.3f, \"faps_s\": %.3f, "
        "\"fat_stage1_s\": %.3f, \"fat_stage2_s\": %.3f, \"fat_fit_s\": %.3f, "
        "\"reconstruction_s\": %.3f, "
        "\"extract_s\": %.3f, \"extract_vertex_frames_per_s\": %.0f, \"raw_read_ratio\": %.1f, "
        "\"positions_mb\": %.1f, \"peak_rss_mb\": %.1f, \"peak_over_positions\": %.2f, "
        "\"recon_rms_pct_es0\": %.4f, \"recon_max_pct_es0\": %.4f, \"checksum\": %.3g}\n",
        anim.vertex_count(), anim.frame_count(), threads,
        fit == FatFitMethod::kPaper ? "paper" : "lsq", synth_s, raw_s, s.neutral, s.head_motion,
        s.faps, s.fat_stage1, s.fat_stage2, s.fat_fit, s.reconstruction, total_s, vf / total_s,
        total_s / raw_s, positions_mb, peak, peak / positions_mb, r.recon_rms_pct_es0,
        r.recon_max_pct_es0, sum);
    return 0;
  }
  std::printf("bench_extract: built-in face, %zu vertices x %zu frames, %d threads, fit %s\n",
              anim.vertex_count(), anim.frame_count(), threads,
              fit == FatFitMethod::kPaper ? "paper" : "lsq");
  std::printf("  %-28s %10s\n", "stage", "seconds");
  std::printf("  %-28s %10.3f\n", "(synth + pose, not timed)", synth_s);
  std::printf("  %-28s %10.4f\n", "raw read of the positions", raw_s);
  std::printf("  %-28s %10.3f\n", "neutral pose + transform", s.neutral);
  std::printf("  %-28s %10.3f\n", "head motion (fit + remove)", s.head_motion);
  std::printf("  %-28s %10.3f\n", "FAPs", s.faps);
  std::printf("  %-28s %10.3f\n", "FAT stage 1", s.fat_stage1);
  std::printf("  %-28s %10.3f\n", "FAT stage 2", s.fat_stage2);
  std::printf("  %-28s %10.3f\n", "FAT fit", s.fat_fit);
  std::printf("  %-28s %10.3f\n", "reconstruction check", s.reconstruction);
  std::printf("  %-28s %10.3f\n", "extraction total", total_s);
  std::printf("  throughput %.3g vertex-frames/s (%.1fx a raw read)\n", vf / total_s,
              total_s / raw_s);
  std::printf("  positions %.1f MB, peak RSS %.1f MB (%.2fx positions; %.1f MB before analysis)\n",
              positions_mb, peak, peak / positions_mb, base_mb);
  std::printf("  reconstruction rms %.4f%% / max %.4f%% of ES0   (checksum %.3g)\n",
              r.recon_rms_pct_es0, r.recon_max_pct_es0, sum);
  return 0;
}
