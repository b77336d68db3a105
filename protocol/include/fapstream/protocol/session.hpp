// Session layer without sockets: what the encoder sends to one client, and what the decoder
// makes of the bytes it receives. The Asio transport only moves bytes between these and sockets.
//
// Stream order (docs/protocol.md): decoder sends Hello; encoder answers SessionInfo (or Error
// and closes); in higher mode Model, Fdps, Fat follow; then FapFrame messages; then EndOfStream
// (finite streams, or a live stream that is stopped) or Error(kShuttingDown).
#pragma once
#include <array>
#include <cstdint>
#include <deque>
#include <memory>
#include <optional>
#include <span>
#include <string>
#include <string_view>
#include <vector>

#include <glm/vec3.hpp>

#include "fapstream/common/face_model.hpp"
#include "fapstream/common/fap_frame.hpp"
#include "fapstream/protocol/fap_codec.hpp"
#include "fapstream/protocol/framing.hpp"
#include "fapstream/protocol/messages.hpp"
#include "fapstream/protocol/wire.hpp"

namespace fapstream {

// Constant-time token compare: every byte up to max(sizes, kMaxTokenBytes) is examined whatever
// the tokens hold, so the reply time tells nothing about how much of a guess was right.
bool tokens_equal(std::string_view got, std::string_view secret);

// Microseconds of the steady (CLOCK_MONOTONIC) clock: the FapFrame send-time base, shared by
// processes on one host, so the decoder can measure same-host latency.
std::uint64_t steady_now_us();

// A framed Error message, ready to write (e.g. kTooManyClients before any session exists).
Bytes error_frame(ErrorCode code, std::string_view text);

// What the server streams; shared by all its sessions.
struct ServerConfig {
  std::string token;   // required Hello token; empty = any token accepted
  CodecParams codec;   // codec, fap_quant, intra period, mask of FAPs sent
  QuantTuning tuning;  // encoder-side level choice (not sent)
  double fps = 25.0;
  std::uint32_t frame_count = 0;      // 0 = live
  bool has_head_translation = false;  // frames carry FapSequence::head_translation
};

// Mask of every FAP present in any frame of `seq` (FAPs 1/2 included when present).
std::bitset<kNumFaps> sequence_mask(const FapSequence& seq);

// The three framed preamble messages (Model, Fdps, Fat), built once per model (coding a large
// FAT takes a while) and shared by all higher-mode sessions; Model and Fat use the model's
// FAPU ES0 and the default PreambleQuant (preamble.hpp), so a model that is its own
// reconstruct_preamble() reaches the decoder unchanged. Throws Error when the model is invalid
// or too large for the limits in wire.hpp.
std::shared_ptr<const Bytes> build_preamble(const FaceModel& model);
// The same from payloads already coded (code_preamble): `model` is what they decode to (its FDPs
// are coded here), model_payload / fat_payload are framed as they are.
std::shared_ptr<const Bytes> build_preamble(const FaceModel& model,
                                            std::span<const std::uint8_t> model_payload,
                                            std::span<const std::uint8_t> fat_payload);

// SessionInfo for `config` (vertex_count and FAPUs from `model` when not null).
SessionInfo make_session_info(const ServerConfig& config, const FaceModel* model);

// A broadcast timeline's frames coded once for every session that streams it. The sessions of
// one server share its ServerConfig, and a decoder can start at any intra frame, so every
// session that entered at an intra frame and was given every coded frame since expects the same
// bytes: coding per session would repeat the same work N times.
// Use: code each timeline frame at most once, in timeline order, and hand it to every session
// that receives that frame; a frame that no session receives need not be coded, but then the
// next coded frame must be intra for every receiver (force it with `intra`).
class BroadcastCoder {
 public:
  struct Coded {
    std::shared_ptr<const Bytes> framed;  // the framed FapFrame message
    bool intra = false;                   // as coded (the first frame is always intra)
  };
  // Throws Error on invalid config.codec (check_codec_params).
  explicit BroadcastCoder(const ServerConfig& config);
  // Codes timeline frame `index` (mask = config.codec.mask) stamped with `send_time_us`
  // (steady_now_us() clock); `head_translation` is sent when non-null and the config has the
  // channel. Intra when `intra`, when it is the first frame coded, or when index %
  // intra_period == 0.
  Coded code(std::uint32_t index, const FapFrame& frame, const glm::vec3* head_translation,
             std::uint64_t send_time_us, bool intra);
  // As code(), appending the framed message to `out`; returns whether it was coded intra.
  bool append(std::uint32_t index, const FapFrame& frame, const glm::vec3* head_translation,
              std::uint64_t send_time_us, bool intra, Bytes& out);
  // As code(), but the frame is `leader`'s last reconstruction, coded exactly
  // (FapFrameEncoder::encode_following): a late joiner's own chain until the timeline's next
  // intra frame. Same config.codec as the leader's (else Error).
  Coded code_following(const BroadcastCoder& leader, std::uint32_t index,
                       const glm::vec3* head_translation, std::uint64_t send_time_us);
  // Frames coded so far.
  std::uint64_t frames_coded() const { return coded_; }
  // What decoders output for the last coded frame (its closed-loop reconstruction, FAP units;
  // mask = config.codec.mask).
  const FapFrame& reconstructed() const { return encoder_.reconstructed(); }

 private:
  // Frames scratch_ (the payload just coded) as timeline frame `index` into `out`.
  void frame_payload(std::uint32_t index, const glm::vec3* head_translation,
                     std::uint64_t send_time_us, bool intra, Bytes& out);

  ServerConfig config_;
  FapFrameEncoder encoder_;
  std::vector<std::uint8_t> scratch_;
  std::uint64_t coded_ = 0;
};

// One client, encoder side.
class EncoderSession {
 public:
  enum class State { kAwaitHello, kStreaming, kClosed };

  // `model` and `preamble` may be null: then higher-mode clients get Error(kUnsupportedMode).
  // The model must outlive the session. Throws Error on invalid config.codec.
  EncoderSession(ServerConfig config, const FaceModel* model, std::shared_ptr<const Bytes> preamble,
                 std::string source = "client");

  // Bytes received from the client. Appends what to send to `out`: after a valid Hello the
  // SessionInfo frame (+ preamble in higher mode) and the session is kStreaming; on a bad
  // Hello (version mismatch, bad token, bad message, anything after the Hello) an Error frame,
  // and the session is kClosed: the transport writes `out` and then closes.
  void on_received(std::span<const std::uint8_t> bytes, Bytes& out);
  // The client closed its side; returns true when that is fine (it has sent its Hello).
  bool on_client_eof();

  // Appends the framed FapFrame for timeline frame `index` (must be kStreaming). Intra when
  // it is this session's first frame, index % intra_period == 0 or `force_intra` (a timeline
  // with gaps: its refresh frame need not fall on a multiple), so a late joiner starts at
  // an intra frame. `head_translation` is sent when non-null and the config has the channel.
  void append_frame(std::uint32_t index, const FapFrame& frame, const glm::vec3* head_translation,
                    std::uint64_t send_time_us, Bytes& out, bool force_intra = false);
  // Appends a FapFrame message that a BroadcastCoder framed (`intra` as it returned) and counts
  // it as sent. Throws Error when not kStreaming, or when it is this session's first frame and
  // not intra (a decoder can enter only at an intra frame). After it, append_frame's next
  // frame is intra (its own coder did not see the broadcast frames).
  void append_coded(std::span<const std::uint8_t> framed, bool intra, Bytes& out);
  // As append_coded for a frame the transport sends itself (counts it, same checks, no copy).
  void note_coded(bool intra);
  // Appends EndOfStream{frames_sent()} and closes the session.
  void append_end_of_stream(Bytes& out);
  // Appends an Error frame and closes the session (e.g. kShuttingDown).
  void append_error(ErrorCode code, std::string_view text, Bytes& out);

  State state() const { return state_; }
  bool higher() const { return mode_ == ClientMode::kHigher; }
  const Hello& hello() const { return hello_; }
  std::uint32_t frames_sent() const { return frames_sent_; }
  // Why the session closed ("" while open or after a normal end).
  const std::string& close_reason() const { return close_reason_; }
  const SessionInfo& session_info() const { return info_; }

 private:
  void refuse(ErrorCode code, std::string text, Bytes& out);
  ServerConfig config_;
  const FaceModel* model_;
  std::shared_ptr<const Bytes> preamble_;
  SessionInfo info_;
  FrameParser parser_;
  BroadcastCoder coder_;  // this session's own coding chain (append_frame)
  State state_ = State::kAwaitHello;
  ClientMode mode_ = ClientMode::kLower;
  Hello hello_;
  std::uint32_t frames_sent_ = 0;
  std::string close_reason_;
  // The last frame sent came from coder_: false at the start and after append_coded, whose
  // frames coder_ has not seen, so append_frame's next frame must be intra.
  bool own_chain_ = false;
};

// One decoded frame, in stream order.
struct DecodedFrame {
  std::uint32_t index = 0;
  std::uint64_t send_time_us = 0;
  bool intra = false;
  FapFrame frame;                             // mask = session FAP mask
  std::optional<glm::vec3> head_translation;  // model units
};

// Decoder side of one connection: validates and decodes everything it is fed.
class StreamClient {
 public:
  enum class State { kAwaitSessionInfo, kPreamble, kStreaming, kEnded, kFailed };

  explicit StreamClient(Hello hello, std::string source = "stream");
  // The framed Hello to send first.
  Bytes hello_bytes() const;

  // Bytes received from the encoder. Returns false once the stream has failed: a framing /
  // CRC / size error, a malformed or unexpected message, a frame that does not decode, or an
  // Error message from the server (server_error() has it). error() says why.
  bool feed(std::span<const std::uint8_t> bytes);
  // The connection ended. Returns true only for a complete stream: EndOfStream received, its
  // count matching, no partial frame buffered. Otherwise false with error() set.
  bool finish();

  State state() const { return state_; }
  bool failed() const { return state_ == State::kFailed; }
  bool ended() const { return state_ == State::kEnded; }
  const std::string& error() const { return error_; }
  const std::optional<ErrorMessage>& server_error() const { return server_error_; }
  const std::optional<SessionInfo>& session_info() const { return info_; }
  // Higher mode: the received model, once Model, Fdps and Fat have all arrived (FAPUs from
  // SessionInfo); null before that and in lower mode.
  const FaceModel* model() const { return model_ready_ ? &model_ : nullptr; }

  // Decoded frames not yet taken, oldest first.
  bool pop_frame(DecodedFrame& out);
  std::size_t pending_frames() const { return frames_.size(); }
  std::uint32_t frames_decoded() const { return frames_decoded_; }
  // Inter frames dropped because no intra frame had been seen yet (late join).
  std::uint32_t frames_skipped() const { return frames_skipped_; }
  std::optional<std::uint32_t> end_of_stream_count() const { return eos_count_; }

  // Bytes received per message type, frame headers included (index = type number 0..8;
  // index 0 is unused).
  std::uint64_t bytes_by_message(MsgType type) const {
    return bytes_by_type_[static_cast<std::size_t>(type)];
  }
  const std::array<std::uint64_t, kMaxMsgType + 1>& bytes_by_message() const {
    return bytes_by_type_;
  }
  std::uint64_t bytes_received() const { return parser_.bytes_fed(); }

 private:
  bool fail(std::string reason);
  void handle(const Message& msg);  // throws Error on bad content
  Hello hello_;
  std::string source_;
  FrameParser parser_;
  State state_ = State::kAwaitSessionInfo;
  std::string error_;
  std::optional<ErrorMessage> server_error_;
  std::optional<SessionInfo> info_;
  std::optional<FapFrameDecoder> decoder_;
  FaceModel model_;
  bool have_mesh_ = false, have_fdps_ = false, have_fat_ = false, model_ready_ = false;
  std::deque<DecodedFrame> frames_;
  std::uint32_t frames_decoded_ = 0, frames_skipped_ = 0, frames_received_ = 0;
  std::optional<std::uint32_t> last_index_;
  std::optional<std::uint32_t> eos_count_;
  std::array<std::uint64_t, kMaxMsgType + 1> bytes_by_type_{};
};

}  // namespace fapstream
