// `encoder --listen [HOST:]PORT`: the TCP server (fapstream_serve, the only encoder code that
// uses Asio). It moves bytes between sockets and protocol/session.hpp's EncoderSession; every
// protocol decision (Hello checks, token, framing, coding, intra frames) is made there.
//
// Behaviour (docs/security.md, docs/protocol.md):
//   - binds HOST (default 127.0.0.1); PORT 0 picks a free port; prints "listening on HOST:PORT"
//     to stderr (unless --quiet) and writes the port (decimal + "\n") to --port-file atomically;
//   - every decoder gets its own timeline from frame 0 (paced at fps with --realtime, else as
//     fast as it reads), or with --live one shared, fps-paced timeline that a late joiner
//     enters at the next intra frame; --loop repeats the animation forever;
//   - a per-client queue is bounded: a client too slow for --realtime is dropped, a client
//     too slow for --live skips to the next intra frame (counted); a write that makes no
//     progress for kWriteTimeoutSeconds drops the client;
//   - clients beyond --max-clients get Error(kTooManyClients); a client that has not completed
//     its Hello after --handshake-timeout seconds is sent Error(kBadMessage) and closed;
//   - SIGINT / SIGTERM: every client gets Error(kShuttingDown), sockets close, exit 0;
//   - keeps serving until signalled, unless --clients N: exits 0 once N client streams (clients
//     that completed the handshake) have ended, for any reason.
//   - a live input (encoder --livelink, fapstream_live) pushes frames into the same live
//     timeline instead of the clip: one core (timeline, intra refresh, fan-out, --record), two
//     sources (the file clip paced by a timer, frames pushed as they arrive).
#pragma once
#include <bitset>
#include <cstdint>
#include <functional>
#include <memory>
#include <string>
#include <string_view>
#include <vector>

#include <glm/vec3.hpp>

#include "fapstream/common/face_model.hpp"
#include "fapstream/common/fap_frame.hpp"
#include "fapstream/encoder/options.hpp"
#include "fapstream/protocol/fap_codec.hpp"

namespace asio {
class io_context;
}

namespace fapstream {

// Seconds a write may make no progress before the client is dropped as dead.
inline constexpr double kWriteTimeoutSeconds = 10.0;
// Seconds a closing connection may take to read our last message before it is cut.
inline constexpr double kLingerSeconds = 2.0;

// What --listen streams.
struct ServeSource {
  FaceModel model;   // sent to higher-mode clients
  FapSequence faps;  // frames, fps, optional head translation (one vector per frame)
  // Frames pushed by a live input (run_listen's `input`): then `faps` only trains the codec
  // (its frames may be empty; its fps is ignored), `mask` is the FAPs the pushed frames carry
  // and `widen` (optional) widens the fitted ranges for values the training did not show.
  bool pushed = false;
  std::bitset<kNumFaps> mask;
  std::function<void(CodecParams&)> widen;
};

// One frame a live input pushes into the live timeline.
struct LiveFrame {
  std::uint64_t index = 0;  // timeline index (stream frames since the input's first frame);
                            // increasing, gaps allowed (decoders hold the last frame)
  FapFrame frame;
  glm::vec3 head_translation{0.f};  // model units, head frame
  std::uint64_t arrival_us = 0;     // steady_now_us() at the packet's arrival: its send time
};

// The server side a live input talks to (all calls on the server's io_context thread).
class LiveSink {
 public:
  virtual ~LiveSink() = default;
  // The input's frame rate (frames per second, from its first packet). Returns the stream's
  // rate, which the input converts its timecodes to: --fps when given, else the first rate
  // offered. The server accepts decoders once the rate is known.
  virtual double offer_rate(double fps) = 0;
  // One frame, broadcast to every streaming decoder (index must exceed the previous one).
  virtual void push(std::shared_ptr<const LiveFrame> frame) = 0;
};

// A source of pushed frames (fapstream_live's Live Link UDP input).
class LiveInput {
 public:
  virtual ~LiveInput() = default;
  // Opens the input on `io` (the server's) and starts delivering to `sink`. Throws Error when
  // it cannot be opened (address in use, ...).
  virtual void start(asio::io_context& io, LiveSink& sink) = 0;
  virtual void stop() = 0;                  // closes it (server shutting down)
  virtual std::string summary() const = 0;  // one line of counters for the final log
};

// --fap FILE: that file on --model DIR (or the built-in face); --input: extract(); otherwise
// the built-in face and its scripted performance (--seconds, --seed, --vertices; --fps, or
// 25). --fps overrides the frame rate of a --fap file. Throws Error from the readers, or when
// the sequence has no frames.
ServeSource load_serve_source(const EncoderOptions& o);

// Splits "[HOST:]PORT" (HOST may be "[v6]"); host defaults to 127.0.0.1. Throws Error
// ("--listen: ...") for a missing or out-of-range port.
struct HostPort {
  std::string host;
  std::uint16_t port = 0;
};
HostPort parse_listen_address(std::string_view text);

// The transports a run serves through (--listen, --http, --publish), made by the executable
// (encoder/main.cpp) so that each lives in its own library; see hub.hpp.
class Transport;
using Transports = std::vector<std::unique_ptr<Transport>>;

// Runs the server until signalled or until o.clients streams ended. Returns the exit code
// (0 after a clean shutdown). Throws Error when an address cannot be bound or the source
// cannot be loaded, or when `transports` is empty.
int run_listen(const EncoderOptions& o, Transports transports);
// The same with a given source and, when src.pushed, the live input that feeds it (a --live
// broadcast; --record FILE.fap writes the broadcast timeline, gaps held, at the end).
int run_listen(const EncoderOptions& o, ServeSource src, LiveInput* input, Transports transports);

}  // namespace fapstream
