// `encoder --http [HOST:]PORT`: the viewer page and its WebSocket endpoint (fapstream_ws, the
// serve/websocket room; docs/web.md). A thin Transport for the hub (hub.hpp):
//   - binds HOST (default 127.0.0.1; PORT 0 picks a free one), prints
//     "http on http://HOST:PORT/ (web root DIR)" to stderr unless --quiet, and writes the bound
//     port (decimal + "\n") to --port-file when there is no --listen, else to FILE.http;
//   - GET / HEAD of a file below --web-root (default: the build's or the installed web root,
//     default_web_root()) with its content type; 404 for anything else, 405 for other methods,
//     400 / 431 / 505 for malformed or oversized heads; one request per connection;
//   - GET /ws with a valid RFC 6455 upgrade becomes a hub Link: the payloads of binary
//     messages are the fapstream bytes the viewer sends, each framed fapstream message the hub
//     writes goes out as one binary message; pings are answered; anything invalid gets a close
//     frame with its code (1002 protocol error, 1003 text, 1009 too big) and the socket closes.
//     Queues, slow-client rules, --token, timeouts and --max-clients are the hub's.
//   - a connection that has not sent its request head after --handshake-timeout seconds is
//     closed; at most kMaxHttpPending connections may be in the HTTP stage at once.
#pragma once
#include <memory>
#include <string>

#include "fapstream/encoder/hub.hpp"
#include "fapstream/encoder/options.hpp"

namespace fapstream {

// Connections reading their request head (or being served a file) at the same time.
inline constexpr int kMaxHttpPending = 64;
// The WebSocket path.
inline constexpr const char* kWebSocketPath = "/ws";

// The web root used without --web-root: FAPSTREAM_WEB_ROOT from the environment, else the
// build's web folder (compiled in), else <prefix>/share/fapstream/web next to the executable.
std::string default_web_root();

// The --http transport. Throws Error ("--http: ...") for a bad address.
std::unique_ptr<Transport> make_websocket_transport(const EncoderOptions& o);

}  // namespace fapstream
