// Everything `encoder` can be told on its command line; filled by encoder/main.cpp, read by
// the mode functions (run_synth_out, run_extract, run_listen).
#pragma once
#include <cstdint>
#include <string>
#include <vector>

#include "fapstream/protocol/fap_codec.hpp"

namespace fapstream {

struct EncoderOptions {
  // Input (no --input: the built-in face).
  std::string input;                // .gltf/.glb, .obj (with --cache), or 'dir/frame_*.obj'
  std::string cache;                // .pc2 / .mdd point cache for an OBJ input
  std::string weights;              // Live Link Face CSV driving a glTF's morph targets
  std::string fdp;                  // FDP map, "auto" or empty (= auto for --input)
  std::vector<std::string> meshes;  // --meshes a,b: the glTF nodes/meshes imported (empty: auto)
  double fps = 0;                   // 0: the input's own rate (glTF key rate, or 30)
  // --neutral-frame: a frame index, or kNeutralRest ("rest": the input's rest pose, for glTF
  // morph weights 0 and node rest TRS) or kNeutralAuto ("auto", the default: the rest pose for
  // glTF inputs with morph targets and no skin, frame 0 otherwise). Resolved by extract().
  static constexpr int kNeutralRest = -1;
  static constexpr int kNeutralAuto = -2;
  int neutral_frame = kNeutralAuto;
  std::string fat_fit = "lsq";      // lsq | paper
  std::string head_motion = "lsq";  // lsq | three-point
  // --fat-source: shapes (the FAT from a training drive of the glTF's own morph targets),
  // animation (fitted on the clip), both (drive and clip), auto (resolve_fat_source).
  std::string fat_source = "auto";
  // --fat-ridge: ridge of the shapes / both FAT fit, relative to each column's Gram diagonal
  // (ShapeTrainingOptions::ridge); <= 0 keeps its default (1e-7: the same rig's other
  // captures play best). 1e-3 makes a model for other heads' FAP streams (docs/retargeting.md).
  double fat_ridge = 0;
  // --fat-ridge-foreign: AnalysisOptions::fat_foreign_ridge (0 = off): damps only the FAT
  // directions the head's own training motion hardly excites (retargeting, docs/retargeting.md).
  double fat_ridge_foreign = 0;
  // Its threshold: AnalysisOptions::fat_foreign_below (eigenvalue relative to the largest).
  double fat_ridge_foreign_below = 1e-1;
  // --eye-faps: where FAPs 23-26 come from with --weights (set_capture_eye_faps, extract.hpp):
  // auto (an eyeball's rotation where the head has an eyeball sub-mesh, the capture's eye
  // angles for an eye without one), mesh (never the capture), capture (the capture's angles for
  // both eyes).
  std::string eye_faps = "auto";
  // --eye-axes: the eyeball rotation frames of the model: fitted (fit_eye_axes on the training
  // drive: captures and live input play best), clip (with `both`: refitted on the clip where
  // that halves its eyes' residual, AnalysisOptions::eye_axes_from_clip: a glTF's own animation
  // plays best), head (the head's axes: other heads' streams and capture angles turn its eyes as
  // their rig did; docs/retargeting.md) or auto (the default: clip when the run streams the clip
  // it analyses, --listen / --publish / --http of a file, fitted otherwise: --extract writes a
  // model a phone may play on later, --livelink is one).
  std::string eye_axes = "auto";
  // --fap-fit: the stream's FAPs read at the FDPs and then fitted through the FAT in mesh space
  // (mesh, AnalysisOptions::fap_fit_mesh) or the FDP readings alone (fdp).
  std::string fap_fit = "mesh";

  // Built-in face.
  std::uint32_t vertices = 20000;
  double seconds = 10.0;
  std::uint64_t seed = 1;
  double synth_fps = 25.0;

  // Modes.
  std::string synth_out;      // --synth-out DIR
  std::string extract;        // --extract DIR
  bool fap_integers = false;  // --fap-integers: anim.fap and --record in whole FAP units
  std::string listen;         // --listen [HOST:]PORT: TCP decoders (serve/tcp)
  std::string http;           // --http [HOST:]PORT: the viewer page + WebSocket (serve/websocket)
  std::string web_root;  // --web-root DIR: the page's files (default: the installed/built web/)
  std::string publish;   // --publish nats://HOST:PORT: NATS fan-out (serve/nats), --subject NAME

  // Streaming.
  std::string fap_file;             // --fap FILE.fap
  std::string model_dir;            // --model DIR (from --extract)
  std::string codec = "fapstream";  // fapstream | mpeg4
  int fap_quant = 1;
  double fap_hold = kDefaultHold;  // --fap-hold: QuantTuning::hold, quantiser steps 0..2
  // --fap-transform on|off: transform coding (fit_transform): a clip known in full gets its own
  // where it codes better (choose_transform); live input the one fitted on the model's
  // training FAPs (docs/codec.md "Transform").
  std::string fap_transform = "on";
  double intra_period_s = 2.0;
  bool live = false;
  int live_wait = 1;  // --live-wait N: the live timeline starts once N decoders stream
  bool realtime = false;
  bool loop = false;
  int max_clients = 64;
  // --send-buffer BYTES: SO_SNDBUF of each --listen viewer's socket (0 = the kernel's
  // autotuning, up to net.ipv4.tcp_wmem max): bounds what a viewer that stops reading holds
  // in the kernel before the hub's write timeout and queue rules see it.
  int send_buffer = 0;
  std::string token;
  std::string port_file;  // write the bound port here (for --listen ...:0)
  int clients = 0;  // --clients N: exit after N client streams ended (0 = serve until signalled)
  double handshake_timeout_s = 5.0;  // --handshake-timeout: seconds a client has to send its Hello
  std::string record;  // --record FILE.fap: the --live timeline as broadcast, written at the end

  // Live input (encoder --livelink, docs/livelink.md).
  std::string livelink;  // --livelink [HOST:]PORT: Live Link Face UDP packets
  // --subject NAME: with --publish the NATS subject; with --livelink only this phone's packets
  // (both at once: the same name, docs/deployment.md).
  std::string subject;
  std::string livelink_port_file;  // write the bound UDP port here (for --livelink ...:0)
  bool quiet = false;
};

}  // namespace fapstream
