#include "fapstream/protocol/session.hpp"

#include <algorithm>
#include <chrono>
#include <string>

#include "fapstream/common/error.hpp"
#include "fapstream/protocol/preamble.hpp"

namespace fapstream {
namespace {}  // namespace

// Token compare in constant time: every byte of both tokens up to kMaxTokenBytes is looked at
// whatever they hold, so the reply time does not tell an attacker how much of a guess was
// right (nor the secret's length).
bool tokens_equal(std::string_view got, std::string_view secret) {
  unsigned diff = got.size() == secret.size() ? 0u : 1u;
  const std::size_t n = std::max({got.size(), secret.size(), kMaxTokenBytes});
  for (std::size_t i = 0; i < n; ++i) {
    const unsigned a = i < got.size() ? static_cast<unsigned char>(got[i]) : 0u;
    const unsigned b = i < secret.size() ? static_cast<unsigned char>(secret[i]) : 0u;
    diff |= a ^ b;
  }
  return diff == 0;
}

std::uint64_t steady_now_us() {
  return static_cast<std::uint64_t>(std::chrono::duration_cast<std::chrono::microseconds>(
                                        std::chrono::steady_clock::now().time_since_epoch())
                                        .count());
}

Bytes error_frame(ErrorCode code, std::string_view text) {
  return frame_message(MsgType::kError, encode_error(ErrorMessage{code, std::string(text)}));
}

std::bitset<kNumFaps> sequence_mask(const FapSequence& seq) {
  std::bitset<kNumFaps> m;
  for (const FapFrame& f : seq.frames) m |= f.mask;
  return m;
}

std::shared_ptr<const Bytes> build_preamble(const FaceModel& model) {
  validate_face_model(model, "model");
  // code_preamble's payloads: it chooses whether the Fat payload uses the model's targets.
  const CodedPreamble c = code_preamble(model);
  return build_preamble(model, c.model_payload, c.fat_payload);
}

std::shared_ptr<const Bytes> build_preamble(const FaceModel& model,
                                            std::span<const std::uint8_t> model_payload,
                                            std::span<const std::uint8_t> fat_payload) {
  validate_face_model(model, "model");
  auto out = std::make_shared<Bytes>();
  append_frame(*out, MsgType::kModel, model_payload);
  append_frame(*out, MsgType::kFdps, encode_fdps(model.fdps));
  append_frame(*out, MsgType::kFat, fat_payload);
  return out;
}

SessionInfo make_session_info(const ServerConfig& config, const FaceModel* model) {
  SessionInfo info;
  info.fps = config.fps;
  info.frame_count = config.frame_count;
  info.codec = config.codec;
  info.has_head_translation = config.has_head_translation;
  if (model) {
    info.fapu = model->fapu;
    info.vertex_count = static_cast<std::uint32_t>(model->mesh.positions.size());
  }
  return info;
}

// ---------------- EncoderSession ----------------

EncoderSession::EncoderSession(ServerConfig config, const FaceModel* model,
                               std::shared_ptr<const Bytes> preamble, std::string source)
    : config_(std::move(config)),
      model_(model),
      preamble_(std::move(preamble)),
      info_(make_session_info(config_, model)),
      parser_(Direction::kToEncoder, std::move(source)),
      coder_(config_) {}

void EncoderSession::refuse(ErrorCode code, std::string text, Bytes& out) {
  fapstream::append_frame(out, MsgType::kError, encode_error(ErrorMessage{code, text}));
  close_reason_ = std::string(error_code_name(code)) + ": " + text;
  state_ = State::kClosed;
}

void EncoderSession::on_received(std::span<const std::uint8_t> bytes, Bytes& out) {
  if (state_ == State::kClosed) return;
  parser_.feed(bytes);
  Message msg;
  for (;;) {
    const auto r = parser_.pop(msg);
    if (r == FrameParser::Result::kNeedMore) return;
    if (r == FrameParser::Result::kError) {
      refuse(ErrorCode::kBadMessage, parser_.error(), out);
      return;
    }
    if (state_ != State::kAwaitHello) {
      refuse(ErrorCode::kBadMessage, "unexpected message after Hello", out);
      return;
    }
    try {
      hello_ = decode_hello(msg.payload);
    } catch (const Error& e) {
      refuse(ErrorCode::kBadMessage, e.what(), out);
      return;
    }
    if (hello_.version != kProtocolVersion) {
      refuse(ErrorCode::kVersionMismatch,
             "client speaks protocol version " + std::to_string(hello_.version) +
                 ", this server speaks " + std::to_string(kProtocolVersion),
             out);
      return;
    }
    if (!config_.token.empty() && !tokens_equal(hello_.token, config_.token)) {
      refuse(ErrorCode::kBadToken, "the token does not match", out);
      return;
    }
    mode_ = hello_.mode;
    if (mode_ == ClientMode::kHigher && (!model_ || !preamble_)) {
      refuse(ErrorCode::kUnsupportedMode, "this server has no face model (higher mode)", out);
      return;
    }
    fapstream::append_frame(out, MsgType::kSessionInfo, encode_session_info(info_));
    if (mode_ == ClientMode::kHigher) out.insert(out.end(), preamble_->begin(), preamble_->end());
    state_ = State::kStreaming;
  }
}

bool EncoderSession::on_client_eof() {
  const bool ok = state_ != State::kAwaitHello && parser_.buffered() == 0;
  if (state_ == State::kAwaitHello) {
    close_reason_ = "client closed before sending Hello";
    state_ = State::kClosed;
  }
  return ok;
}

void EncoderSession::append_frame(std::uint32_t index, const FapFrame& frame,
                                  const glm::vec3* head_translation, std::uint64_t send_time_us,
                                  Bytes& out, bool force_intra) {
  if (state_ != State::kStreaming) throw Error("EncoderSession: not streaming");
  coder_.append(index, frame, head_translation, send_time_us, force_intra || !own_chain_, out);
  own_chain_ = true;
  ++frames_sent_;
}

void EncoderSession::append_coded(std::span<const std::uint8_t> framed, bool intra, Bytes& out) {
  note_coded(intra);
  out.insert(out.end(), framed.begin(), framed.end());
}

void EncoderSession::note_coded(bool intra) {
  if (state_ != State::kStreaming) throw Error("EncoderSession: not streaming");
  if (frames_sent_ == 0 && !intra)
    throw Error("EncoderSession: a session's first frame must be an intra frame");
  own_chain_ = false;
  ++frames_sent_;
}

BroadcastCoder::BroadcastCoder(const ServerConfig& config)
    : config_(config), encoder_(config_.codec, config_.tuning) {}

BroadcastCoder::Coded BroadcastCoder::code(std::uint32_t index, const FapFrame& frame,
                                           const glm::vec3* head_translation,
                                           std::uint64_t send_time_us, bool intra) {
  auto framed = std::make_shared<Bytes>();
  const bool coded_intra = append(index, frame, head_translation, send_time_us, intra, *framed);
  return Coded{std::move(framed), coded_intra};
}

bool BroadcastCoder::append(std::uint32_t index, const FapFrame& frame,
                            const glm::vec3* head_translation, std::uint64_t send_time_us,
                            bool intra, Bytes& out) {
  const bool want_intra = coded_ == 0 || intra || is_intra_index(index, config_.codec.intra_period);
  const bool coded_intra = encoder_.encode(frame, want_intra, scratch_);
  frame_payload(index, head_translation, send_time_us, coded_intra, out);
  return coded_intra;
}

void BroadcastCoder::frame_payload(std::uint32_t index, const glm::vec3* head_translation,
                                   std::uint64_t send_time_us, bool intra, Bytes& out) {
  FapFrameMessage m;
  m.index = index;
  m.send_time_us = send_time_us;
  m.intra = intra;
  m.payload = scratch_;
  if (head_translation && config_.has_head_translation) m.head_translation = *head_translation;
  fapstream::append_frame(out, MsgType::kFapFrame, encode_fap_frame(m));
  ++coded_;
}

BroadcastCoder::Coded BroadcastCoder::code_following(const BroadcastCoder& leader,
                                                     std::uint32_t index,
                                                     const glm::vec3* head_translation,
                                                     std::uint64_t send_time_us) {
  auto framed = std::make_shared<Bytes>();
  const bool intra = encoder_.encode_following(leader.encoder_, coded_ == 0, scratch_);
  frame_payload(index, head_translation, send_time_us, intra, *framed);
  return Coded{std::move(framed), intra};
}

void EncoderSession::append_end_of_stream(Bytes& out) {
  if (state_ != State::kStreaming) throw Error("EncoderSession: not streaming");
  fapstream::append_frame(out, MsgType::kEndOfStream,
                          encode_end_of_stream(EndOfStream{frames_sent_}));
  state_ = State::kClosed;
}

void EncoderSession::append_error(ErrorCode code, std::string_view text, Bytes& out) {
  if (state_ == State::kClosed) return;
  refuse(code, std::string(text), out);
}

// ---------------- StreamClient ----------------

StreamClient::StreamClient(Hello hello, std::string source)
    : hello_(std::move(hello)), source_(source), parser_(Direction::kToDecoder, source) {}

Bytes StreamClient::hello_bytes() const {
  return frame_message(MsgType::kHello, encode_hello(hello_));
}

bool StreamClient::fail(std::string reason) {
  if (state_ != State::kFailed) {
    state_ = State::kFailed;
    error_ = std::move(reason);
  }
  return false;
}

bool StreamClient::feed(std::span<const std::uint8_t> bytes) {
  if (state_ == State::kFailed) return false;
  parser_.feed(bytes);
  Message msg;
  for (;;) {
    const auto r = parser_.pop(msg);
    if (r == FrameParser::Result::kNeedMore) return true;
    if (r == FrameParser::Result::kError) return fail(parser_.error());
    bytes_by_type_[static_cast<std::size_t>(msg.type)] += kFrameHeaderSize + msg.payload.size();
    try {
      handle(msg);
    } catch (const Error& e) {
      return fail(e.what());
    }
    if (state_ == State::kFailed) return false;
  }
}

void StreamClient::handle(const Message& msg) {
  const std::string where =
      source_ + ": " + std::string(msg_type_name(msg.type)) + " at offset " +
      std::to_string(parser_.bytes_consumed() - kFrameHeaderSize - msg.payload.size());
  if (msg.type == MsgType::kError) {
    server_error_ = decode_error(msg.payload, where);
    fail(source_ + ": server error (" + std::string(error_code_name(server_error_->code)) +
         "): " + server_error_->text);
    return;
  }
  if (state_ == State::kEnded) throw Error(where + ": message after EndOfStream");
  switch (msg.type) {
    case MsgType::kSessionInfo: {
      if (state_ != State::kAwaitSessionInfo) throw Error(where + ": second SessionInfo");
      info_ = decode_session_info(msg.payload, where);
      decoder_.emplace(info_->codec);
      if (hello_.mode == ClientMode::kHigher) {
        if (info_->vertex_count == 0) throw Error(where + ": higher mode but no model vertices");
        state_ = State::kPreamble;
      } else {
        state_ = State::kStreaming;
      }
      return;
    }
    case MsgType::kModel:
    case MsgType::kFdps:
    case MsgType::kFat: {
      if (state_ != State::kPreamble) {
        throw Error(where + ": preamble message outside the higher-mode preamble");
      }
      const std::uint32_t nv = info_->vertex_count;
      if (msg.type == MsgType::kModel) {
        if (have_mesh_) throw Error(where + ": second Model");
        model_.mesh = decode_model(msg.payload, where);
        if (model_.mesh.positions.size() != nv) {
          throw Error(where + ": model has " + std::to_string(model_.mesh.positions.size()) +
                      " vertices, SessionInfo says " + std::to_string(nv));
        }
        have_mesh_ = true;
      } else if (msg.type == MsgType::kFdps) {
        if (have_fdps_) throw Error(where + ": second Fdps");
        model_.fdps = decode_fdps(msg.payload, nv, where);
        have_fdps_ = true;
      } else {
        if (have_fat_) throw Error(where + ": second Fat");
        // The FAT is predicted over the Model's triangles: it must come after the Model.
        if (!have_mesh_) throw Error(where + ": Fat before Model");
        model_.fat = decode_fat_message(msg.payload, nv, model_.mesh.triangles, where);
        have_fat_ = true;
      }
      if (have_mesh_ && have_fdps_ && have_fat_) {
        model_.fapu = info_->fapu;
        validate_face_model(model_, where);
        model_ready_ = true;
        state_ = State::kStreaming;
      }
      return;
    }
    case MsgType::kFapFrame: {
      if (state_ != State::kStreaming) {
        throw Error(where + (state_ == State::kPreamble
                                 ? ": FapFrame before the preamble is complete"
                                 : ": FapFrame before SessionInfo"));
      }
      FapFrameMessage m = decode_fap_frame(msg.payload, where);
      if (last_index_ && m.index <= *last_index_) {
        throw Error(where + ": frame index " + std::to_string(m.index) + " after " +
                    std::to_string(*last_index_));
      }
      if (info_->frame_count > 0 && m.index >= info_->frame_count) {
        throw Error(where + ": frame index " + std::to_string(m.index) + " >= frame count " +
                    std::to_string(info_->frame_count));
      }
      if (m.head_translation && !info_->has_head_translation) {
        throw Error(where + ": head translation in a session without that channel");
      }
      last_index_ = m.index;
      ++frames_received_;
      if (!m.intra && !decoder_->has_state()) {
        ++frames_skipped_;  // late join: wait for an intra frame
        return;
      }
      DecodedFrame d;
      d.index = m.index;
      d.send_time_us = m.send_time_us;
      d.intra = m.intra;
      d.head_translation = m.head_translation;
      const Status st = decoder_->decode(m.payload, m.intra, d.frame);
      if (!st) throw Error(where + ": frame " + std::to_string(m.index) + ": " + st.reason);
      frames_.push_back(std::move(d));
      ++frames_decoded_;
      return;
    }
    case MsgType::kEndOfStream: {
      if (state_ != State::kStreaming) throw Error(where + ": EndOfStream before the frames");
      const EndOfStream e = decode_end_of_stream(msg.payload, where);
      if (e.frames_sent != frames_received_) {
        throw Error(where + ": EndOfStream says " + std::to_string(e.frames_sent) +
                    " frames were sent, " + std::to_string(frames_received_) + " arrived");
      }
      if (info_->frame_count > 0 && e.frames_sent > info_->frame_count) {
        throw Error(where + ": more frames than the stated frame count");
      }
      eos_count_ = e.frames_sent;
      state_ = State::kEnded;
      return;
    }
    case MsgType::kHello:
    case MsgType::kError:
      break;
  }
  throw Error(where + ": unexpected message");
}

bool StreamClient::finish() {
  if (state_ == State::kFailed) return false;
  if (!parser_.finish()) return fail(parser_.error());
  if (state_ != State::kEnded) {
    const char* what = state_ == State::kAwaitSessionInfo ? "before SessionInfo"
                       : state_ == State::kPreamble       ? "inside the preamble"
                                                          : "before EndOfStream";
    return fail(source_ + ": offset " + std::to_string(parser_.bytes_consumed()) +
                ": stream ended " + what);
  }
  return true;
}

bool StreamClient::pop_frame(DecodedFrame& out) {
  if (frames_.empty()) return false;
  out = std::move(frames_.front());
  frames_.pop_front();
  return true;
}

}  // namespace fapstream
