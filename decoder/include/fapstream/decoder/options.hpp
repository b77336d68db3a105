// Everything `decoder` can be told on its command line; filled by decoder/main.cpp.
#pragma once
#include <cstdint>
#include <string>

namespace fapstream {

struct DecoderOptions {
  std::string connect;    // HOST:PORT
  std::string subscribe;  // --subscribe nats://HOST:PORT[,...] (client/nats)
  std::string subject;    // --subject NAME: the NATS subject of the face
  int max_pending = 256;  // --max-pending N: NATS messages queued undecoded before we are
                          // a slow consumer (and skip to the next intra frame)
  bool lower = false;     // lower mode: FAP frames only, own model
  std::string play;       // --play FILE.fap
  std::string model_dir;  // --model DIR (from encoder --extract)
  // --retarget-from DIR: with --play and --model, the model folder of the head the FAPs were
  // made on; each FAP side is scaled from that FAT's fitted range to --model's (FapRangeMap).
  std::string retarget_from;
  bool window = false;         // --window (default when a display exists and no --dump)
  std::string dump;            // --dump DIR
  std::string format = "png";  // png | obj | ply
  int width = 640, height = 480;
  std::string save_fap;       // --save-fap FILE.fap
  bool fap_integers = false;  // --fap-integers: --save-fap in whole FAP units
  std::string stats_json;     // --stats-json FILE
  std::string token;
  bool reconnect = false;
  std::uint64_t max_frames = 0;  // --frames N: stop after N decoded frames (0 = to the end)
  bool quiet = false;
};

}  // namespace fapstream
