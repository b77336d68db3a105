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

// What one --connect run measured (all connections of a --reconnect run summed).
struct ConnectStats {
  std::uint64_t frames = 0;  // frames decoded
  double fps = 0;            // stream frame rate (SessionInfo)
  std::string codec;         // "fapstream" | "mpeg4"
  int fap_quant = 0;
  int intra_period = 0;                             // frames
  int fap_mask_count = 0;                           // FAPs in the session mask
  std::uint32_t vertex_count = 0;                   // of the animated model
  std::uint64_t preamble_bytes = 0;                 // Model + Fdps + Fat messages, framing included
  std::uint64_t fap_message_bytes = 0;              // FapFrame messages, framing included
  std::uint64_t fap_payload_bytes = 0;              // FAP codec payloads only (the bitstream)
  std::uint64_t total_bytes = 0;                    // every byte received
  std::array<std::uint64_t, 9> bytes_by_message{};  // index = MsgType number
  std::vector<std::uint32_t> latency_us;  // per frame: decoded time - send time (same host)
  std::int64_t first_frame_index = -1;    // stream index of the first frame decoded
  std::uint64_t frames_skipped = 0;       // inter frames dropped before an intra (late join)
  // Frames with a FAP outside the range its FAT table covers (fat_range: the motion the FAT
  // was fitted on); the model extrapolates there. Counted on the model played (own or sent).
  std::uint64_t frames_outside_fat_range = 0;
  int fap_most_outside = 0;  // the FAP outside its range most often (0 = none)
  // Jumps in the stream's frame index between consecutive decoded frames: a live input's
  // pause or lost face (the decoder holds the last frame), or a server-side skip.
  std::uint64_t index_gaps = 0;       // consecutive frames whose indices differ by more than 1
  std::uint64_t indices_missing = 0;  // timeline frames not received between them
  double longest_hold_s = 0;          // largest index step / fps: the longest frame held
  std::int64_t last_index = -1;
  int reconnects = 0;
  bool higher = true;
  double seconds = 0;  // wall clock from connect to end
  // Send-time spacing: consecutive frames sent at least half a frame period apart, and all
  // pairs seen. An unpaced stream (encoder without --realtime) is sent as fast as the decoder
  // reads, so its latency is mostly the wait in the socket buffers, not the transport.
  std::uint64_t paced_intervals = 0, intervals = 0;
  std::uint64_t last_send_us = 0;
  bool paced() const;  // >= 90% of the intervals paced (true with fewer than 2 frames)

  double fap_bits_per_frame() const;            // fap_payload_bytes * 8 / frames (0 without frames)
  double fap_kbit_per_s() const;                // bits per frame * fps / 1000
  double raw_vertex_stream_kbit_per_s() const;  // vertex_count * 3 * 32 bits * fps / 1000
  // Nearest-rank percentile of latency_us (p in [0, 100]); 0 without samples.
  double latency_percentile(double p) const;
};

// JSON object with the keys above (and fap_bits_per_frame, fap_kbit_per_s,
// raw_vertex_stream_kbit_per_s, latency_us_p50, latency_us_p99, latency_us_max,
// bytes_by_message as {"SessionInfo": n, ...}).
std::string format_connect_stats_json(const ConnectStats& s);

// --connect: connects, streams, renders/dumps, writes --save-fap and --stats-json. Returns 0
// after a complete stream (or the user closing the window); throws Error otherwise.
int run_connect(const DecoderOptions& o);

}  // namespace fapstream
