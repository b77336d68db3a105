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
#pragma once
#include <cstdint>
#include <string>
#include <string_view>

#include "fapstream/common/face_model.hpp"
#include "fapstream/common/fap_frame.hpp"
#include "fapstream/encoder/options.hpp"

namespace fapstream {

// Seconds a write may make no progress before the client is dropped as dead.
inline constexpr double kWriteTimeoutSeconds = 10.0;
// Seconds a closing connection may take to read our last message before it is cut.
inline constexpr double kLingerSeconds = 2.0;

// What --listen streams.
struct ServeSource {
  FaceModel model;   // sent to higher-mode clients
  FapSequence faps;  // frames, fps, optional head translation (one vector per frame)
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

// Runs the server until signalled or until o.clients streams ended. Returns the exit code
// (0 after a clean shutdown). Throws Error when the address cannot be bound or the source
// cannot be loaded.
int run_listen(const EncoderOptions& o);

}  // namespace fapstream
