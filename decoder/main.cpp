// decoder: options only; every mode lives in the fapstream_decoder / _client / _render libraries.
#include <cstdio>
#include <exception>

#include <CLI/CLI.hpp>

#include "fapstream/common/error.hpp"
#include "fapstream/decoder/app.hpp"
#include "fapstream/decoder/client.hpp"
#include "fapstream/decoder/play.hpp"
#include "fapstream/decoder/subscribe.hpp"

int main(int argc, char** argv) {
  fapstream::DecoderOptions o;
  CLI::App app{
      "fapstream decoder: receives an MPEG-4 face stream (or plays a .fap file), applies the FAT "
      "to\n"
      "the model and shows it in a window or dumps frames.",
      "decoder"};
  app.set_version_flag("--version", "decoder (fapstream) " FAPSTREAM_VERSION);
  app.get_formatter()->column_width(34);

  app.add_option("--connect", o.connect, "Receive from an encoder at HOST:PORT");
  app.add_option("--subscribe", o.subscribe,
                 "Receive a face published on NATS: nats://HOST:PORT[,nats://HOST:PORT...]");
  app.add_option("--subject", o.subject, "With --subscribe: the face's NATS subject");
  app.add_option("--max-pending", o.max_pending,
                 "With --subscribe: messages waiting undecoded before this decoder is a slow "
                 "consumer and skips to the next intra frame")
      ->capture_default_str();
  app.add_flag("--lower", o.lower, "Lower mode: receive FAP frames only, animate our own model");
  app.add_option("--play", o.play, "Play a standard .fap file (no network)");
  app.add_option("--model", o.model_dir,
                 "Model folder from 'encoder --extract' (default: built-in face)");
  app.add_option("--retarget-from", o.retarget_from,
                 "With --play and --model: the model folder of the head the FAPs were made on; "
                 "each FAP is scaled from that head's fitted FAT range to --model's "
                 "(docs/retargeting.md)");
  app.add_flag("--window", o.window, "Show a window (default when a display exists and no --dump)");
  app.add_option("--dump", o.dump, "Write one file per frame to DIR (frame_000000.png ...)");
  app.add_option("--format", o.format, "Dump format: png, obj or ply")
      ->check(CLI::IsMember({"png", "obj", "ply"}))
      ->capture_default_str();
  app.add_option("--save-fap", o.save_fap, "Write the received FAPs as a .fap file");
  app.add_flag("--fap-integers", o.fap_integers,
               "--save-fap in whole FAP units, for players that read only integers (default: "
               "exactly the decoded values, 1/256 units for a transform-coded stream)");
  app.add_option("--stats-json", o.stats_json, "Write stream statistics as JSON");
  app.add_option("--token", o.token, "Shared secret for the encoder");
  app.add_flag("--reconnect", o.reconnect, "Reconnect to a live stream when it drops");
  app.add_option(
      "--frames", o.max_frames,
      "With --connect / --subscribe: stop after N decoded frames (a live stream has no end)");
  app.add_flag("-q,--quiet", o.quiet, "Print only errors");
  std::string size;
  app.add_option("--size", size, "Image size WxH for PNG dumps and the window (default 640x480)");

  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    return app.exit(e);
  }
  try {
    if (!size.empty()) fapstream::parse_size(size, o);
    // Mode dispatch: one line per mode, in order of precedence.
    if (!o.connect.empty() && !o.subscribe.empty())
      throw fapstream::Error("--connect and --subscribe are alternatives: give one");
    if (!o.subject.empty() && o.subscribe.empty())
      throw fapstream::Error("--subject needs --subscribe");
    if (!o.retarget_from.empty() && (o.play.empty() || o.model_dir.empty()))
      throw fapstream::Error("--retarget-from needs --play FILE.fap and --model DIR");
    if (!o.connect.empty()) return fapstream::run_connect(o);
    if (!o.subscribe.empty()) return fapstream::run_subscribe(o);
    if (!o.play.empty()) return fapstream::run_play(o);
    if (!o.dump.empty() || o.window) return fapstream::run_demo(o);  // built-in performance
    std::fputs(app.help().c_str(), stdout);                          // no mode given
    return 0;
  } catch (const fapstream::Error& e) {
    std::fprintf(stderr, "decoder: %s\n", e.what());
    return 1;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "decoder: error: %s\n", e.what());
    return 1;
  }
}
