// `encoder --livelink [HOST:]PORT --listen ...` (or --http / --publish): a live face in
// (fapstream_live, the Live Link Face UDP input; Asio), broadcast as a --live stream by the server
// (serve.hpp). Each packet becomes one FAP frame (LiveFrameAnalyser, live_frame.hpp) pushed into
// the server's live timeline at its arrival (docs/livelink.md).
//
//   - the head: --input HEAD.glb with --fdp MAP (its model is built at start as --weights
//     builds it: from --weights CSV when given, else from the glTF's own animation) or with
//     --model DIR (a model extracted from that head before; DIR/anim.fap, when present, trains
//     the codec);
//   - packets are parsed strictly (livelink_packet.hpp); malformed ones, header-only (no face)
//     ones, other subjects (--subject NAME, else the first subject heard) and frames out of
//     order or repeated are counted and dropped; a timecode jumping back more than
//     kLiveLinkResyncSeconds (a restarted phone) starts a new base instead;
//   - timeline index = round((timecode - first timecode) x stream fps); the stream fps is --fps
//     or the first packet's rate; a gap is a jump in the index (decoders hold the last frame).
#pragma once
#include "fapstream/encoder/options.hpp"
#include "fapstream/encoder/serve.hpp"

namespace fapstream {

// A timecode this far behind the last one (seconds) is a new timeline, not a late packet.
inline constexpr double kLiveLinkResyncSeconds = 2.0;

// Checks the flags, builds the model and the per-packet analysis, then serves (run_listen with
// the UDP input, through `transports`) until signalled or o.clients streams ended. Returns the
// exit code; throws Error for bad flags, no transport, a model that does not fit the head, or a
// UDP address that cannot be bound.
int run_livelink(const EncoderOptions& o, Transports transports);

}  // namespace fapstream
