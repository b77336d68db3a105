// Encoder CPU per Live Link packet, in process: the per-packet analysis (LiveFrameAnalyser)
// plus the fan-out to N decoders as the hub does it (serve/core/hub.cpp broadcast()): the frame
// coded once by a BroadcastCoder and, per decoder, counted by its EncoderSession (note_coded) and
// queued as a shared buffer; without the socket system calls (those are in the process CPU that
// scripts/measure-latency --livelink reports). --fan-out per-session codes the frame in every
// decoder's own EncoderSession instead (what the hub did before the broadcast coder, and what a
// server without one pays).
// Usage: bench_livelink [--decoders N] [--packets P] [--fap-transform on|off]
//                       [--fap-fit mesh|fdp] [--fan-out shared|per-session] [--json]
// --fap-fit: the per-packet fit through the FAT (encoder --fap-fit, default mesh) or not.
// Data: the Face Cap head and S07 (data/, or $FAPSTREAM_DATA_DIR). Head: Face Cap
// (Bannaflak); capture: Alexandre Donciu-Julin (MIT).
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <deque>
#include <filesystem>
#include <memory>
#include <string>
#include <vector>

#include "fapstream/encoder/extract.hpp"
#include "fapstream/encoder/live_frame.hpp"
#include "fapstream/encoder/livelink.hpp"
#include "fapstream/encoder/livelink_packet.hpp"
#include "fapstream/encoder/tuning.hpp"
#include "fapstream/protocol/framing.hpp"
#include "fapstream/protocol/session.hpp"

using namespace fapstream;
using Clock = std::chrono::steady_clock;

int main(int argc, char** argv) {
  int decoders = 10, packets = 6000;
  bool json = false;
  bool transform = true;  // --fap-transform, as encoder --livelink
  bool fap_fit = true;    // --fap-fit, as encoder --livelink
  bool shared = true;     // --fan-out, as the hub
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    if (a == "--decoders" && i + 1 < argc) {
      decoders = std::clamp(std::atoi(argv[++i]), 1, 256);
    } else if (a == "--packets" && i + 1 < argc) {
      packets = std::clamp(std::atoi(argv[++i]), 1, 1000000);
    } else if (a == "--json") {
      json = true;
    } else if (a == "--fap-transform" && i + 1 < argc) {
      transform = std::string(argv[++i]) != "off";
    } else if (a == "--fap-fit" && i + 1 < argc) {
      fap_fit = std::string(argv[++i]) != "fdp";
    } else if (a == "--fan-out" && i + 1 < argc &&
               (std::string(argv[i + 1]) == "shared" ||
                std::string(argv[i + 1]) == "per-session")) {
      shared = std::string(argv[++i]) == "shared";
    } else {
      std::fprintf(stderr,
                   "usage: bench_livelink [--decoders N] [--packets P] [--fap-transform on|off] "
                   "[--fap-fit mesh|fdp] [--fan-out shared|per-session] [--json]\n");
      return 2;
    }
  }
  // The repository's data/ (CMake cache variable FAPSTREAM_DATA_DIR), or $FAPSTREAM_DATA_DIR.
  const std::filesystem::path here = std::filesystem::path(__FILE__).parent_path().parent_path();
  const char* env = std::getenv("FAPSTREAM_DATA_DIR");
  const std::string data = env ? env : FAPSTREAM_DATA_DIR;
  EncoderOptions o;
  o.input = data + "/threejs-facecap/facecap_decoded.glb";
  o.weights = data + "/livelinkface-csv/S07-001.csv";
  o.fdp = (here / "examples/facecap/facecap.fdp").string();
  o.quiet = true;
  try {
    const AnalysisResult r = extract(o);
    FapRefineOptions fit;
    fit.prior = AnalysisOptions{}.fap_fit_prior;
    const LiveFrameAnalyser live(o.input, r.model, {}, fap_fit ? &fit : nullptr);
    const LiveLinkCapture cap = read_livelink_csv(o.weights);
    std::vector<LiveLinkSample> samples;
    for (std::size_t k = 0; k < cap.rows(); ++k) samples.push_back(sample_from_capture(cap, k));

    // The server's configuration for this source (serve/server.cpp configure()).
    ServerConfig cfg;
    cfg.codec.intra_period = intra_period_for(60.0, 2.0);
    cfg.codec.mask = live.mask();
    cfg.tuning = hold_tuning(r.model, 1, kDefaultHold);
    // As the hub does for live input: the transform fitted on the model's training FAPs.
    if (transform) fit_transform(cfg.codec, r.model, r.faps.frames);
    fit_codec(cfg.codec, r.faps.frames, cfg.tuning, false);  // live: no trained priors
    live.widen_ranges(cfg.codec);
    cfg.fps = 60;
    cfg.has_head_translation = true;
    std::vector<EncoderSession> sessions;
    Hello hello;  // lower mode: the frames are coded the same as in higher mode
    Bytes hb;
    append_frame(hb, MsgType::kHello, encode_hello(hello));
    for (int d = 0; d < decoders; ++d) {
      sessions.emplace_back(cfg, &r.model, nullptr);
      Bytes out;
      sessions.back().on_received(hb, out);
    }
    BroadcastCoder coder(cfg);
    std::vector<std::deque<std::shared_ptr<const Bytes>>> queues(sessions.size());
    std::vector<double> analysis_us, total_us;
    Bytes out;
    out.reserve(4096);
    for (int k = 0; k < packets; ++k) {
      const auto t0 = Clock::now();
      glm::vec3 ht;
      const FapFrame f = live.frame(samples[static_cast<std::size_t>(k) % samples.size()], &ht);
      const auto t1 = Clock::now();
      const bool intra = is_intra_index(static_cast<std::uint64_t>(k), cfg.codec.intra_period);
      if (shared) {
        const BroadcastCoder::Coded coded =
            coder.code(static_cast<std::uint32_t>(k), f, &ht, steady_now_us(), intra);
        for (std::size_t d = 0; d < sessions.size(); ++d) {
          sessions[d].note_coded(coded.intra);
          queues[d].push_back(coded.framed);  // the writer's queue entry
          if (queues[d].size() > 4) queues[d].pop_front();
        }
      } else {
        for (EncoderSession& s : sessions) {
          out.clear();
          s.append_frame(static_cast<std::uint32_t>(k), f, &ht, steady_now_us(), out, intra);
        }
      }
      const auto t2 = Clock::now();
      analysis_us.push_back(std::chrono::duration<double, std::micro>(t1 - t0).count());
      total_us.push_back(std::chrono::duration<double, std::micro>(t2 - t0).count());
    }
    auto pct = [](std::vector<double> v, double p) {
      std::sort(v.begin(), v.end());
      return v[std::min(v.size() - 1, static_cast<std::size_t>(p / 100.0 * v.size()))];
    };
    auto mean = [](const std::vector<double>& v) {
      double s = 0;
      for (double x : v) s += x;
      return s / v.size();
    };
    if (json) {
      std::printf(
          "{\n  \"decoders\": %d,\n  \"fan_out\": \"%s\",\n  \"packets\": %d,\n"
          "  \"analysis_us_mean\": %.2f,\n"
          "  \"analysis_us_p50\": %.2f,\n  \"total_us_mean\": %.2f,\n  \"total_us_p50\": %.2f,\n"
          "  \"total_us_p99\": %.2f\n}\n",
          decoders, shared ? "shared" : "per-session", packets, mean(analysis_us),
          pct(analysis_us, 50), mean(total_us), pct(total_us, 50), pct(total_us, 99));
    } else {
      std::printf(
          "| decoders | fan-out | packets | analysis us (mean / p50) | analysis + coding + "
          "framing us (mean / p50 / p99) |\n|---:|---|---:|---:|---:|\n");
      std::printf("| %d | %s | %d | %.2f / %.2f | %.2f / %.2f / %.2f |\n", decoders,
                  shared ? "shared" : "per-session", packets, mean(analysis_us),
                  pct(analysis_us, 50), mean(total_us), pct(total_us, 50), pct(total_us, 99));
    }
  } catch (const std::exception& e) {
    std::fprintf(stderr, "bench_livelink: %s\n", e.what());
    return 1;
  }
  return 0;
}
