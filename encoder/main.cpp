// encoder: options only; every mode lives in the fapstream_encoder / fapstream_serve libraries.
#include <cstdio>
#include <cstdlib>
#include <exception>

#include <CLI/CLI.hpp>

#include "fapstream/common/error.hpp"
#include "fapstream/encoder/app.hpp"
#include "fapstream/encoder/hub.hpp"
#include "fapstream/encoder/live.hpp"
#include "fapstream/encoder/nats.hpp"
#include "fapstream/encoder/serve.hpp"
#include "fapstream/encoder/synth_out.hpp"
#include "fapstream/encoder/websocket.hpp"

int main(int argc, char** argv) {
  fapstream::EncoderOptions o;
  CLI::App app{
      "fapstream encoder: analyses an animated face into an MPEG-4 neutral model, FAPUs, FAPs and "
      "a\n"
      "Facial Animation Table, and streams it to decoders.\n"
      "Without --input every mode uses the built-in procedural face.",
      "encoder"};
  app.set_version_flag("--version", "encoder (fapstream) " FAPSTREAM_VERSION);
  app.get_formatter()->column_width(34);

  auto* in = app.add_option_group("Input");
  in->add_option("--input", o.input,
                 "Animated face: .gltf/.glb, .obj (+ --cache), or 'dir/frame_*.obj'");
  in->add_option("--cache", o.cache, "Point cache (.pc2 or .mdd) for an OBJ --input");
  in->add_option("--weights", o.weights, "Live Link Face CSV driving a glTF's ARKit morph targets");
  in->add_option("--fdp", o.fdp,
                 "FDP map: '<fdp-id> <vertex-index>' lines (docs/formats.md), or auto: placed "
                 "from the head's ARKit shapes and geometry (default for --input)");
  in->add_option("--meshes", o.meshes,
                 "glTF: import only these meshes or nodes (comma-separated; default: all, or the "
                 "face meshes of a skinned avatar)")
      ->delimiter(',');
  in->add_option("--fps", o.fps, "Sampling rate of the input (default: its own, or 30)");
  in->add_option("--neutral-frame", o.neutral_frame,
                 "Neutral face: frame N, rest (the glTF rest pose) or auto (rest for glTF with "
                 "morph targets, else 0)")
      ->transform(
          CLI::Transformer(std::map<std::string, std::string>{{"rest", "-1"}, {"auto", "-2"}}))
      ->default_str("auto");

  auto* syn = app.add_option_group("Built-in face");
  syn->add_option(
      "--synth-out", o.synth_out,
      "Write the built-in face to DIR: neutral.obj anim.pc2 face.fdp truth.fap face.glb");
  syn->add_option("--vertices", o.vertices, "Approximate vertex count (2000..200000)")
      ->capture_default_str();
  syn->add_option("--seconds", o.seconds, "Length of the scripted performance")
      ->capture_default_str();
  syn->add_option("--seed", o.seed, "Random seed (same seed, same face and performance)")
      ->capture_default_str();

  auto* an = app.add_option_group("Analysis");
  an->add_option("--extract", o.extract,
                 "Write DIR/model.obj face.fdp face.fat face.wrl anim.fap report.json");
  app.add_flag("--fap-integers", o.fap_integers,
               "Write .fap files (--extract's anim.fap, --record) in whole FAP units, for "
               "players that read only integers (default: the analysis's fractions)");
  an->add_option("--fat-fit", o.fat_fit,
                 "FAT displacement fit: lsq (joint least squares) or paper (min/max frames)")
      ->check(CLI::IsMember({"lsq", "paper"}))
      ->capture_default_str();
  an->add_option("--fat-source", o.fat_source,
                 "What the FAT is fitted on: shapes (the glTF's own morph targets alone, in "
                 "pairs and mixtures: holds for any capture), both (those and the clip: the "
                 "--weights capture or the file's own animation), animation (the clip itself); "
                 "auto = both for a glTF with named morph targets, else animation")
      ->check(CLI::IsMember({"auto", "shapes", "both", "animation"}))
      ->capture_default_str();
  an->add_option("--fat-ridge", o.fat_ridge,
                 "Ridge of the shapes/both FAT fit, relative (default 1e-7: plays every capture "
                 "of the same rig best; 1e-3: a model for other heads' FAP streams, "
                 "docs/retargeting.md)")
      ->check(CLI::Validator(
          [](std::string& v) {
            // A relative ridge: beyond 1 the fit is mostly the prior; 0 or less is no ridge.
            char* end = nullptr;
            const double r = std::strtod(v.c_str(), &end);
            return end != v.c_str() && *end == 0 && r > 0 && r <= 1
                       ? std::string()
                       : "'" + v + "' is not a ridge in (0, 1] (e.g. 1e-7, 1e-3)";
          },
          "(0, 1]"));
  an->add_option("--fat-ridge-foreign", o.fat_ridge_foreign,
                 "Extra ridge of the lsq FAT fit on the directions the head's own training motion "
                 "hardly excites only (0 = off; 1e-1: a model for other heads' streams, "
                 "docs/retargeting.md)")
      ->check(CLI::Range(0.0, 1.0));
  an->add_option("--eye-faps", o.eye_faps,
                 "Where eyeball FAPs 23-26 come from with --weights: auto (the eyeball's rotation, "
                 "the capture's eye angles for an eye without an eyeball sub-mesh), mesh, capture "
                 "(the capture's angles for both eyes; docs/retargeting.md)")
      ->check(CLI::IsMember({"auto", "mesh", "capture"}))
      ->capture_default_str();
  an->add_option("--eye-axes", o.eye_axes,
                 "Eyeball rotation frames of the model: fitted (per eye, on the training "
                 "drive: best for captures and live input), clip (with --fat-source both: "
                 "fitted on the clip where that halves its eyes' residual, best for a glTF's "
                 "own animation; docs/extraction.md), head (the head's axes, as other heads' "
                 "streams and capture angles mean them; docs/retargeting.md) or auto (clip "
                 "when streaming a file with --listen/--publish/--http, fitted otherwise)")
      ->check(CLI::IsMember({"auto", "fitted", "clip", "head"}))
      ->capture_default_str();
  an->add_option("--fap-fit", o.fap_fit,
                 "The stream's FAPs: mesh (read at the FDPs, then moved to the values whose FAT "
                 "deformation is nearest the source mesh; the FAT itself is fitted on the FDP "
                 "readings) or fdp (the FDP readings alone; docs/extraction.md)")
      ->check(CLI::IsMember({"mesh", "fdp"}))
      ->capture_default_str();
  an->add_option("--head-motion", o.head_motion,
                 "Head motion removal: lsq (rigid fit) or three-point (the paper)")
      ->check(CLI::IsMember({"lsq", "three-point"}))
      ->capture_default_str();

  auto* st = app.add_option_group("Streaming");
  st->add_option("--listen", o.listen,
                 "Serve decoders on [HOST:]PORT (HOST defaults to 127.0.0.1; PORT 0 = any)");
  st->add_option("--publish", o.publish,
                 "Publish on NATS: nats://HOST:PORT[,nats://HOST:PORT...] with --subject NAME "
                 "(a shared live timeline, as --live; next to or instead of --listen)");
  st->add_option("--fap", o.fap_file, "Stream this .fap file instead of analysing an input");
  st->add_option("--model", o.model_dir, "Model folder from --extract to send with --fap");
  st->add_option("--codec", o.codec, "FAP codec: fapstream or mpeg4")
      ->check(CLI::IsMember({"fapstream", "mpeg4"}))
      ->capture_default_str();
  st->add_option("--fap-quant", o.fap_quant, "Global quantiser scale 1..31")
      ->check(CLI::Range(1, 31))
      ->capture_default_str();
  st->add_option("--fap-hold", o.fap_hold,
                 "Quantiser steps within which a FAP keeps the level that codes cheapest (no "
                 "change, or its prediction); 0..2, 0 or 0.5 = plain rounding")
      ->check(CLI::Range(0.0, fapstream::kMaxHold))
      ->capture_default_str();
  st->add_option("--fap-transform", o.fap_transform,
                 "Code the FAPs as coefficients of a basis fitted to the model's mesh and to the "
                 "motion (fapstream codec): a known clip's own where it codes better, live "
                 "input's from the model's training FAPs")
      ->check(CLI::IsMember({"on", "off"}))
      ->capture_default_str();
  st->add_option("--intra-period", o.intra_period_s, "Seconds between intra frames")
      ->capture_default_str();
  st->add_flag("--live", o.live, "One shared timeline; late joiners start at the next intra frame");
  st->add_option("--live-wait", o.live_wait,
                 "With --live: start the timeline once N decoders are streaming")
      ->capture_default_str();
  st->add_flag("--realtime", o.realtime, "Pace frames at the stream's fps");
  st->add_flag("--loop", o.loop, "Repeat the animation forever");
  st->add_option("--max-clients", o.max_clients, "Refuse decoders beyond this many")
      ->capture_default_str();
  st->add_option("--send-buffer", o.send_buffer,
                 "SO_SNDBUF of each --listen viewer's socket in bytes (0: kernel autotuning)")
      ->capture_default_str();
  st->add_option("--http", o.http,
                 "Serve the browser viewer and its WebSocket endpoint (/ws) on [HOST:]PORT "
                 "(default host 127.0.0.1); may run next to --listen");
  st->add_option("--web-root", o.web_root,
                 "With --http: the viewer's files (default: the build's or the installed web/)");
  st->add_option("--token", o.token, "Shared secret a decoder must present");
  st->add_option("--port-file", o.port_file,
                 "Write the bound port number to this file (--http with --listen: to FILE.http)");
  st->add_option("--clients", o.clients,
                 "Exit after N client streams ended (default: serve until signalled)");
  st->add_option("--handshake-timeout", o.handshake_timeout_s,
                 "Seconds a decoder has to send its Hello")
      ->capture_default_str();
  st->add_option("--record", o.record,
                 "With --live / --livelink: write the broadcast timeline to this .fap at the end");

  auto* lv = app.add_option_group("Live input");
  lv->add_option("--livelink", o.livelink,
                 "Receive Live Link Face UDP packets on [HOST:]PORT (with --listen; alone: "
                 "127.0.0.1:11111, the app's default) and broadcast each as a FAP frame")
      ->expected(0, 1)
      ->default_str("127.0.0.1:11111");
  lv->add_option("--subject", o.subject,
                 "With --publish: the NATS subject; with --livelink: only this subject's packets "
                 "(default: the first heard); both: the same name");
  lv->add_option("--livelink-port-file", o.livelink_port_file,
                 "Write the bound UDP port number to this file");
  app.add_flag("-q,--quiet", o.quiet, "Print only errors");

  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    return app.exit(e);
  }
  try {
    // --publish streams one shared timeline to every NATS viewer: it is a --live broadcast.
    if (!o.publish.empty()) o.live = true;
    fapstream::check_encoder_options(o);
    // Mode dispatch: one line per mode, in order of precedence.
    if (!o.synth_out.empty()) return fapstream::run_synth_out(o);
    if (!o.extract.empty()) return fapstream::run_extract(o);
    // The transports of a serving run, each from its own library (hub.hpp); made before the
    // (slow) model build so that a bad address fails at once.
    fapstream::Transports transports;
    if (!o.listen.empty()) transports.push_back(fapstream::make_tcp_transport(o));
    if (!o.publish.empty()) transports.push_back(fapstream::make_nats_transport(o));
    if (!o.http.empty()) transports.push_back(fapstream::make_websocket_transport(o));
    if (!o.livelink.empty()) return fapstream::run_livelink(o, std::move(transports));
    if (!transports.empty()) return fapstream::run_listen(o, std::move(transports));
    std::fputs(app.help().c_str(), stdout);  // no mode given
    return 0;
  } catch (const fapstream::Error& e) {
    std::fprintf(stderr, "encoder: %s\n", e.what());
    return 1;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "encoder: error: %s\n", e.what());
    return 1;
  }
}
