// `decoder --connect HOST:PORT`: the TCP client (fapstream_client, the only decoder code that
// uses Asio). Bytes go into protocol/session.hpp's StreamClient, which validates and decodes
// everything; decoded frames go through FaceAnimator (deform.hpp) to the FrameSink (sink.hpp).
//
//   - higher mode (default) animates the model the encoder sends; --lower animates our own
//     (--model DIR, or the built-in face);
//   - output: --dump DIR / --window through make_sink(); with neither and no display, frames
//     are only decoded (for statistics, --save-fap and measurements);
//   - --save-fap FILE writes the received FAPs (write_fap_file); --stats-json FILE the numbers
//     below; a one-line summary goes to stderr unless --quiet;
//   - --reconnect: when a live stream (SessionInfo.frame_count == 0) drops, reconnects up to
//     kMaxReconnects times; the server resumes it at the next intra frame;
//   - a connection that cannot be made in kConnectTimeoutSeconds, or is silent for
//     kIdleTimeoutSeconds, fails.
// Errors (refused by the encoder, bad bytes, the encoder dying mid-stream) throw Error with a
// message naming the address; stats and --save-fap are still written for the frames received.
#pragma once
#include <array>
#include <cstdint>
#include <string>
#include <string_view>
#include <vector>

#include "fapstream/decoder/options.hpp"
#include "fapstream/decoder/receiver.hpp"  // ConnectStats, format_connect_stats_json

namespace fapstream {

inline constexpr double kConnectTimeoutSeconds = 5.0;
inline constexpr double kIdleTimeoutSeconds = 10.0;
inline constexpr int kMaxReconnects = 10;

// "HOST:PORT" or "[v6]:PORT". Throws Error("--connect: ...") when the port is missing or not
// 1..65535.
struct ConnectAddress {
  std::string host;
  std::uint16_t port = 0;
};
ConnectAddress parse_connect_address(std::string_view text);

// --connect: connects, streams, renders/dumps, writes --save-fap and --stats-json. Returns 0
// after a complete stream (or the user closing the window); throws Error otherwise.
int run_connect(const DecoderOptions& o);

}  // namespace fapstream
