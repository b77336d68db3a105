// Socket-free half of a stream receiver (fapstream_decoder), shared by `decoder --connect`
// (fapstream_client, TCP) and `decoder --subscribe` (fapstream_client_nats): everything done
// with a decoded frame (statistics, the sink, --save-fap, --frames) and at the end of a run
// (--stats-json, the summary line). The transports only move bytes into a StreamClient and
// hand its frames here.
#pragma once
#include <array>
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "fapstream/common/face_model.hpp"
#include "fapstream/common/fap_frame.hpp"
#include "fapstream/common/fat.hpp"
#include "fapstream/decoder/options.hpp"
#include "fapstream/protocol/session.hpp"

namespace fapstream {

class FrameSink;
class FaceAnimator;

// What one --connect / --subscribe run measured (all connections of a --reconnect run, all
// sessions of a --subscribe run summed).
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
  // --subscribe only (written to the JSON when transport == "nats"):
  std::string transport = "tcp";           // "tcp" (--connect) | "nats" (--subscribe)
  std::uint64_t messages_lost = 0;         // envelope sequence gaps: messages the encoder published
                                           // that never arrived (NATS restart, slow consumer)
  std::uint64_t garbage_messages = 0;      // messages on the subject that are no fapstream message
  std::uint64_t foreign_messages = 0;      // valid messages of a session we were not playing
  std::uint64_t slow_consumer = 0;         // times we were told we are a slow consumer
  std::uint64_t frames_waiting_intra = 0;  // inter frames dropped after a loss (until intra)
  std::uint64_t sessions = 0;              // encoder sessions played (encoder restarts + 1)
  std::uint64_t nats_reconnects = 0;       // reconnects of the NATS client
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

// Frames of one run, whatever transport brought them. Not thread-safe: one thread calls it.
class StreamReceiver {
 public:
  // `where` names the source in errors ("--connect HOST:PORT"). Loads the own model for
  // --lower (load_decoder_model; throws Error from the loaders).
  StreamReceiver(const DecoderOptions& o, std::string where);
  ~StreamReceiver();
  StreamReceiver(const StreamReceiver&) = delete;
  StreamReceiver& operator=(const StreamReceiver&) = delete;

  // A session's SessionInfo (every connection / session; the FAP mask, fps and codec go into
  // the stats).
  void note_session(const SessionInfo& info);
  // One decoded frame of `sc`. Returns false when the run should stop: the sink asked to
  // (window closed) or --frames N reached. Throws Error when a higher-mode frame arrives
  // before the model.
  bool on_frame(const StreamClient& sc, const DecodedFrame& f);
  // Adds one StreamClient's byte counts to the totals (once per client, when it is done).
  void account(const StreamClient& sc);
  // The model and sink are fixed by the first session; a later one with another vertex count
  // (an encoder restarted on another face) cannot be played into them. True when `sc`'s model
  // (higher mode) matches the one playing, or nothing plays yet, or --lower.
  bool model_compatible(const StreamClient& sc) const;
  // Ends the sink and writes --save-fap and --stats-json. `seconds` = wall clock of the run.
  void finish(double seconds);
  void print_summary() const;  // the one-line summary on stderr

  ConnectStats& stats() { return stats_; }
  const ConnectStats& stats() const { return stats_; }
  bool live() const { return live_; }  // the last SessionInfo had frame_count 0

 private:
  const DecoderOptions& o_;
  std::string where_;
  ConnectStats stats_;
  bool want_sink_ = false;
  bool live_ = false;
  FaceModel own_model_, received_model_;
  const FaceModel* model_ = nullptr;
  std::unique_ptr<FrameSink> sink_;
  std::unique_ptr<FaceAnimator> animator_;
  std::unique_ptr<FatRangeCounter> range_;
  FapSequence saved_;
  std::uint64_t conn_overhead_ = 0;
  std::uint64_t first_frame_time_us_ = 0;
};

}  // namespace fapstream
