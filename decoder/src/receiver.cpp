// The socket-free half of `decoder --connect` and `decoder --subscribe` (receiver.hpp): what
// happens to a decoded frame and at the end of a run, whatever transport brought the bytes.
#include "fapstream/decoder/receiver.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>

#include "fapstream/common/error.hpp"
#include "fapstream/common/fap_file.hpp"
#include "fapstream/common/files.hpp"
#include "fapstream/decoder/deform.hpp"
#include "fapstream/decoder/play.hpp"
#include "fapstream/decoder/sink.hpp"

namespace fapstream {

double ConnectStats::fap_bits_per_frame() const {
  return frames ? static_cast<double>(fap_payload_bytes) * 8.0 / static_cast<double>(frames) : 0;
}
double ConnectStats::fap_kbit_per_s() const { return fap_bits_per_frame() * fps / 1000.0; }
double ConnectStats::raw_vertex_stream_kbit_per_s() const {
  return static_cast<double>(vertex_count) * 3.0 * 32.0 * fps / 1000.0;
}
bool ConnectStats::paced() const {
  return intervals == 0 ||
         static_cast<double>(paced_intervals) >= 0.9 * static_cast<double>(intervals);
}

double ConnectStats::latency_percentile(double p) const {
  if (latency_us.empty()) return 0;
  std::vector<std::uint32_t> v = latency_us;
  const double n = static_cast<double>(v.size());
  auto rank = static_cast<std::size_t>(std::ceil(std::clamp(p, 0.0, 100.0) / 100.0 * n));
  const std::size_t idx = rank == 0 ? 0 : rank - 1;
  std::nth_element(v.begin(), v.begin() + static_cast<std::ptrdiff_t>(idx), v.end());
  return v[idx];
}

namespace {

std::string json_number(double x) {
  if (!std::isfinite(x)) return "0";
  char buf[64];
  std::snprintf(buf, sizeof buf, "%.6g", x);
  return buf;
}

}  // namespace

std::string format_connect_stats_json(const ConnectStats& s) {
  std::string j = "{\n";
  auto field = [&j](const char* key, const std::string& value) {
    j += "  \"";
    j += key;
    j += "\": " + value + ",\n";
  };
  auto u = [](std::uint64_t v) { return std::to_string(v); };
  field("frames", u(s.frames));
  field("fps", json_number(s.fps));
  field("codec", "\"" + s.codec + "\"");
  field("fap_quant", std::to_string(s.fap_quant));
  field("intra_period", std::to_string(s.intra_period));
  field("fap_mask_count", std::to_string(s.fap_mask_count));
  field("mode", s.higher ? "\"higher\"" : "\"lower\"");
  field("vertex_count", u(s.vertex_count));
  field("preamble_bytes", u(s.preamble_bytes));
  field("fap_message_bytes", u(s.fap_message_bytes));
  field("fap_payload_bytes", u(s.fap_payload_bytes));
  field("fap_bits_per_frame", json_number(s.fap_bits_per_frame()));
  field("fap_kbit_per_s", json_number(s.fap_kbit_per_s()));
  field("total_bytes", u(s.total_bytes));
  field("raw_vertex_stream_kbit_per_s", json_number(s.raw_vertex_stream_kbit_per_s()));
  field("latency_us_p50", json_number(s.latency_percentile(50)));
  field("latency_us_p99", json_number(s.latency_percentile(99)));
  field("latency_us_max", json_number(s.latency_percentile(100)));
  field("paced", s.paced() ? "true" : "false");
  field("first_frame_index", std::to_string(s.first_frame_index));
  field("frames_skipped", u(s.frames_skipped));
  field("frames_outside_fat_range", u(s.frames_outside_fat_range));
  field("fap_most_outside_fat_range", std::to_string(s.fap_most_outside));
  field("index_gaps", u(s.index_gaps));
  field("indices_missing", u(s.indices_missing));
  field("longest_hold_s", json_number(s.longest_hold_s));
  field("reconnects", std::to_string(s.reconnects));
  field("seconds", json_number(s.seconds));
  field("transport", "\"" + s.transport + "\"");
  if (s.transport == "nats") {
    field("messages_lost", u(s.messages_lost));
    field("garbage_messages", u(s.garbage_messages));
    field("foreign_messages", u(s.foreign_messages));
    field("slow_consumer", u(s.slow_consumer));
    field("frames_waiting_intra", u(s.frames_waiting_intra));
    field("sessions", u(s.sessions));
    field("nats_reconnects", u(s.nats_reconnects));
  }
  j += "  \"bytes_by_message\": {";
  bool first = true;
  for (std::uint8_t t = kMinMsgType; t <= kMaxMsgType; ++t) {
    if (!first) j += ", ";
    first = false;
    j += "\"" + std::string(msg_type_name(static_cast<MsgType>(t))) +
         "\": " + u(s.bytes_by_message[t]);
  }
  j += "}\n}\n";
  return j;
}

namespace {

using Clock = std::chrono::steady_clock;

// Fixed part of a FapFrame message around the codec payload (messages.hpp layout): frame
// header, u32 index, u64 send time, u8 flags, u16 payload length; + 3 x f32 head translation.
constexpr std::uint64_t kFapFrameOverhead = kFrameHeaderSize + 4 + 8 + 1 + 2;
constexpr std::uint64_t kHeadTranslationBytes = 12;
// Latency samples kept (a ring beyond that): 8 MB, hours of frames.
constexpr std::size_t kMaxLatencySamples = std::size_t{1} << 21;

}  // namespace

StreamReceiver::StreamReceiver(const DecoderOptions& o, std::string where)
    : o_(o), where_(std::move(where)) {
  stats_.higher = !o.lower;
  // An empty DISPLAY (as in `DISPLAY= decoder ...`) means no display, like an unset one.
  auto set = [](const char* v) { return v != nullptr && *v != '\0'; };
  const bool display = set(std::getenv("DISPLAY")) || set(std::getenv("WAYLAND_DISPLAY"));
  want_sink_ = !o.dump.empty() || o.window || display;
  if (o.lower) own_model_ = load_decoder_model(o);
}

StreamReceiver::~StreamReceiver() = default;

void StreamReceiver::account(const StreamClient& sc) {
  for (std::size_t t = 0; t < stats_.bytes_by_message.size(); ++t)
    stats_.bytes_by_message[t] += sc.bytes_by_message()[t];
  stats_.preamble_bytes += sc.bytes_by_message(MsgType::kModel) +
                           sc.bytes_by_message(MsgType::kFdps) + sc.bytes_by_message(MsgType::kFat);
  stats_.fap_message_bytes += sc.bytes_by_message(MsgType::kFapFrame);
  stats_.total_bytes += sc.bytes_received();
  stats_.frames_skipped += sc.frames_skipped();
  // Skipped frames carried no head translation we could see; count their fixed part only.
  const std::uint64_t overhead = conn_overhead_ + sc.frames_skipped() * kFapFrameOverhead;
  const std::uint64_t fap = sc.bytes_by_message(MsgType::kFapFrame);
  stats_.fap_payload_bytes += fap > overhead ? fap - overhead : 0;
  conn_overhead_ = 0;
}

bool StreamReceiver::model_compatible(const StreamClient& sc) const {
  if (!model_ || o_.lower || !sc.model()) return true;
  return sc.model()->mesh.vertex_count() == model_->mesh.vertex_count();
}

void StreamReceiver::note_session(const SessionInfo& info) {
  stats_.fps = info.fps;
  stats_.codec = std::string(codec_name(info.codec.codec));
  stats_.fap_quant = info.codec.fap_quant;
  stats_.intra_period = info.codec.intra_period;
  stats_.fap_mask_count = static_cast<int>(info.codec.mask.count());
  live_ = info.frame_count == 0;
  saved_.fps = info.fps;
}

bool StreamReceiver::on_frame(const StreamClient& sc, const DecodedFrame& f) {
  const std::uint64_t now = steady_now_us();
  const std::uint32_t latency =
      now > f.send_time_us
          ? static_cast<std::uint32_t>(std::min<std::uint64_t>(now - f.send_time_us, UINT32_MAX))
          : 0;
  if (stats_.latency_us.size() < kMaxLatencySamples)
    stats_.latency_us.push_back(latency);
  else
    stats_.latency_us[stats_.frames % kMaxLatencySamples] = latency;
  if (stats_.first_frame_index < 0) stats_.first_frame_index = f.index;
  if (stats_.last_index >= 0 && f.index > stats_.last_index) {
    const auto step = static_cast<std::uint64_t>(f.index - stats_.last_index);
    if (step > 1) {
      ++stats_.index_gaps;
      stats_.indices_missing += step - 1;
    }
    if (stats_.fps > 0)
      stats_.longest_hold_s =
          std::max(stats_.longest_hold_s, static_cast<double>(step) / stats_.fps);
  }
  stats_.last_index = f.index;
  if (stats_.frames > 0 && stats_.fps > 0) {
    ++stats_.intervals;
    const double half_period_us = 0.5e6 / stats_.fps;
    if (static_cast<double>(f.send_time_us) >=
        static_cast<double>(stats_.last_send_us) + half_period_us)
      ++stats_.paced_intervals;
  }
  stats_.last_send_us = f.send_time_us;
  conn_overhead_ += kFapFrameOverhead + (f.head_translation ? kHeadTranslationBytes : 0);
  ++stats_.frames;

  if (!model_) {
    // The model is fixed by the first connection; a reconnect's preamble is the same.
    if (o_.lower) {
      model_ = &own_model_;
    } else {
      if (!sc.model()) throw Error(where_ + ": frame before the model");
      received_model_ = *sc.model();
      model_ = &received_model_;
    }
    stats_.vertex_count = static_cast<std::uint32_t>(model_->mesh.vertex_count());
    if (want_sink_) {
      sink_ = make_sink(o_);
      sink_->begin(*model_, stats_.fps);
      animator_ = std::make_unique<FaceAnimator>(*model_);
    } else if (!o_.quiet) {
      std::fprintf(stderr, "decoder: no display and no --dump: decoding only\n");
    }
    first_frame_time_us_ = steady_now_us();
    range_ = std::make_unique<FatRangeCounter>(model_->fat);
  }
  range_->add(f.frame);
  stats_.frames_outside_fat_range = range_->frames_outside();
  stats_.fap_most_outside = range_->most_often().first;
  if (!o_.save_fap.empty()) {
    saved_.frames.push_back(f.frame);
    if (f.head_translation) {
      saved_.head_translation.resize(saved_.frames.size() - 1, glm::vec3(0.f));
      saved_.head_translation.push_back(*f.head_translation);
    }
  }
  if (sink_) {
    const glm::vec3* ht = f.head_translation ? &*f.head_translation : nullptr;
    animator_->update(f.frame, ht);
    FrameStats fs;
    fs.frame = f.index;
    fs.fps = stats_.fps;
    const double secs = static_cast<double>(now - first_frame_time_us_) / 1e6;
    fs.kbit_per_s = secs > 0 ? static_cast<double>(sc.bytes_received()) * 8.0 / secs / 1000.0 : 0;
    if (!sink_->frame(fs, animator_->positions(), animator_->normals())) return false;
  }
  // --frames N: a live stream has no end of its own; stop as a closed window does.
  return o_.max_frames == 0 || stats_.frames < o_.max_frames;
}

void StreamReceiver::finish(double seconds) {
  stats_.seconds = seconds;
  if (sink_) sink_->end();
  if (!o_.save_fap.empty() && !saved_.frames.empty()) {
    if (!saved_.head_translation.empty())
      saved_.head_translation.resize(saved_.frames.size(), glm::vec3(0.f));
    write_fap_file(o_.save_fap, o_.fap_integers ? whole_units(saved_) : saved_);
  }
  if (!o_.stats_json.empty()) write_file_atomic(o_.stats_json, format_connect_stats_json(stats_));
}

void StreamReceiver::print_summary() const {
  std::fprintf(
      stderr,
      "decoder: %llu frames at %g fps, %s fap_quant %d: %.1f bits/frame (%.2f kbit/s; "
      "raw vertices %.0f kbit/s), preamble %llu B, total %llu B, latency p50 %.0f us "
      "p99 %.0f us%s\n",
      static_cast<unsigned long long>(stats_.frames), stats_.fps, stats_.codec.c_str(),
      stats_.fap_quant, stats_.fap_bits_per_frame(), stats_.fap_kbit_per_s(),
      stats_.raw_vertex_stream_kbit_per_s(), static_cast<unsigned long long>(stats_.preamble_bytes),
      static_cast<unsigned long long>(stats_.total_bytes), stats_.latency_percentile(50),
      stats_.latency_percentile(99),
      stats_.paced() ? ""
                     : " (stream not paced: frames waited in the socket while this decoder "
                       "worked; encoder --realtime measures transport latency)");
  if (stats_.frames_outside_fat_range > 0)
    std::fprintf(stderr,
                 "decoder: %llu of %llu frames have a FAP outside the range the FAT was fitted "
                 "on (most often FAP %d): the model extrapolates there\n",
                 static_cast<unsigned long long>(stats_.frames_outside_fat_range),
                 static_cast<unsigned long long>(stats_.frames), stats_.fap_most_outside);
  if (stats_.transport == "nats")
    std::fprintf(stderr,
                 "decoder: nats: %llu sessions, %llu messages lost, %llu inter frames dropped "
                 "waiting for an intra frame, %llu garbage and %llu foreign messages dropped, "
                 "slow consumer %llu times, %llu reconnects\n",
                 static_cast<unsigned long long>(stats_.sessions),
                 static_cast<unsigned long long>(stats_.messages_lost),
                 static_cast<unsigned long long>(stats_.frames_waiting_intra),
                 static_cast<unsigned long long>(stats_.garbage_messages),
                 static_cast<unsigned long long>(stats_.foreign_messages),
                 static_cast<unsigned long long>(stats_.slow_consumer),
                 static_cast<unsigned long long>(stats_.nats_reconnects));
}

}  // namespace fapstream
