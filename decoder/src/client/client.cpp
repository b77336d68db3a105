// The Asio client behind `decoder --connect`. One connection at a time on one io_context, a
// coroutine per connection plus a watchdog timer that closes the socket on a connect or idle
// timeout (a blocked read then completes with an error instead of hanging forever).
#include <algorithm>
#include <array>
#include <charconv>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <exception>
#include <memory>
#include <optional>
#include <string>
#include <thread>
#include <vector>

#include <asio.hpp>

#include "fapstream/common/error.hpp"
#include "fapstream/common/fap_file.hpp"
#include "fapstream/common/files.hpp"
#include "fapstream/decoder/client.hpp"
#include "fapstream/decoder/deform.hpp"
#include "fapstream/decoder/play.hpp"
#include "fapstream/decoder/sink.hpp"
#include "fapstream/protocol/session.hpp"

namespace fapstream {

ConnectAddress parse_connect_address(std::string_view text) {
  ConnectAddress a;
  std::string_view port_text;
  if (!text.empty() && text.front() == '[') {
    const auto close = text.find(']');
    if (close == std::string_view::npos || close + 1 >= text.size() || text[close + 1] != ':')
      throw Error("--connect: expected [HOST]:PORT, got '" + std::string(text) + "'");
    a.host = std::string(text.substr(1, close - 1));
    port_text = text.substr(close + 2);
  } else {
    const auto colon = text.rfind(':');
    if (colon == std::string_view::npos || colon == 0)
      throw Error("--connect: expected HOST:PORT, got '" + std::string(text) + "'");
    a.host = std::string(text.substr(0, colon));
    port_text = text.substr(colon + 1);
  }
  unsigned value = 0;
  const auto* end = port_text.data() + port_text.size();
  const auto [ptr, ec] = std::from_chars(port_text.data(), end, value);
  if (port_text.empty() || ec != std::errc() || ptr != end || value == 0 || value > 65535)
    throw Error("--connect: bad port '" + std::string(port_text) + "' (expected 1..65535)");
  a.port = static_cast<std::uint16_t>(value);
  return a;
}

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

using asio::ip::tcp;
using Clock = std::chrono::steady_clock;

Clock::duration seconds_to_duration(double s) {
  return std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(s));
}

// Fixed part of a FapFrame message around the codec payload (messages.hpp layout): frame
// header, u32 index, u64 send time, u8 flags, u16 payload length; + 3 x f32 head translation.
constexpr std::uint64_t kFapFrameOverhead = kFrameHeaderSize + 4 + 8 + 1 + 2;
constexpr std::uint64_t kHeadTranslationBytes = 12;
// Latency samples kept (a ring beyond that): 8 MB, hours of frames.
constexpr std::size_t kMaxLatencySamples = std::size_t{1} << 21;

enum class Outcome {
  kEnded,    // complete stream (or the user closed the window)
  kDropped,  // transport failure or server shutting down: may reconnect to a live stream
  kFailed,   // refused, or bad bytes: never retried
};

class Receiver {
 public:
  explicit Receiver(const DecoderOptions& o) : o_(o), address_(parse_connect_address(o.connect)) {
    stats_.higher = !o.lower;
    // An empty DISPLAY (as in `DISPLAY= decoder ...`) means no display, like an unset one.
    auto set = [](const char* v) { return v != nullptr && *v != '\0'; };
    const bool display = set(std::getenv("DISPLAY")) || set(std::getenv("WAYLAND_DISPLAY"));
    want_sink_ = !o.dump.empty() || o.window || display;
    if (o.lower) own_model_ = load_decoder_model(o);
  }

  int run() {
    const auto t0 = Clock::now();
    Outcome outcome = Outcome::kFailed;
    std::string error;
    for (;;) {
      error.clear();
      outcome = connect_once(error);
      if (outcome != Outcome::kDropped || !o_.reconnect || !live_ ||
          stats_.reconnects >= kMaxReconnects)
        break;
      ++stats_.reconnects;
      if (!o_.quiet)
        std::fprintf(stderr, "decoder: %s; reconnecting (%d/%d)\n", error.c_str(),
                     stats_.reconnects, kMaxReconnects);
      // Back off a little so a restarting encoder has time to bind again.
      std::this_thread::sleep_for(std::chrono::milliseconds(100 * std::min(stats_.reconnects, 10)));
    }
    stats_.seconds = std::chrono::duration<double>(Clock::now() - t0).count();
    if (sink_) sink_->end();
    write_outputs();
    if (outcome != Outcome::kEnded) throw Error(error);
    if (!o_.quiet) print_summary();
    return 0;
  }

 private:
  Outcome connect_once(std::string& error) {
    io_.restart();
    StreamClient sc(
        Hello{kProtocolVersion, o_.lower ? ClientMode::kLower : ClientMode::kHigher, o_.token},
        o_.connect);
    std::optional<Outcome> result;
    std::exception_ptr failure;
    asio::co_spawn(io_, session(sc, error), [&](std::exception_ptr e, Outcome r) {
      failure = e;
      result = r;
    });
    io_.run();
    account(sc);
    if (failure) std::rethrow_exception(failure);
    return result.value_or(Outcome::kFailed);
  }

  // Adds one connection's byte counts to the totals.
  void account(const StreamClient& sc) {
    for (std::size_t t = 0; t < stats_.bytes_by_message.size(); ++t)
      stats_.bytes_by_message[t] += sc.bytes_by_message()[t];
    stats_.preamble_bytes += sc.bytes_by_message(MsgType::kModel) +
                             sc.bytes_by_message(MsgType::kFdps) +
                             sc.bytes_by_message(MsgType::kFat);
    stats_.fap_message_bytes += sc.bytes_by_message(MsgType::kFapFrame);
    stats_.total_bytes += sc.bytes_received();
    stats_.frames_skipped += sc.frames_skipped();
    // Skipped frames carried no head translation we could see; count their fixed part only.
    const std::uint64_t overhead = conn_overhead_ + sc.frames_skipped() * kFapFrameOverhead;
    const std::uint64_t fap = sc.bytes_by_message(MsgType::kFapFrame);
    stats_.fap_payload_bytes += fap > overhead ? fap - overhead : 0;
    conn_overhead_ = 0;
  }

  // One connection's socket and its watchdog, shared with the watchdog coroutine (which may
  // resume after session() has returned).
  struct Link {
    explicit Link(asio::io_context& io) : socket(io), watchdog(io) {}
    tcp::socket socket;
    asio::steady_timer watchdog;
    Clock::time_point deadline;
    bool done = false, timed_out = false;
  };

  // Closes the socket when the deadline passes; every read pushes the deadline on.
  static asio::awaitable<void> watch(std::shared_ptr<Link> link) {
    while (!link->done) {
      link->watchdog.expires_at(link->deadline);
      std::error_code ec;
      co_await link->watchdog.async_wait(asio::redirect_error(asio::use_awaitable, ec));
      if (link->done) co_return;
      if (Clock::now() >= link->deadline) {
        link->timed_out = true;
        std::error_code ignored;
        link->socket.close(ignored);
        co_return;
      }
    }
  }

  asio::awaitable<Outcome> session(StreamClient& sc, std::string& error) {
    auto link = std::make_shared<Link>(io_);
    link->deadline = Clock::now() + seconds_to_duration(kConnectTimeoutSeconds);
    asio::co_spawn(io_, watch(link), asio::detached);
    struct Finish {  // ends the watchdog on every exit path
      Link& l;
      ~Finish() {
        l.done = true;
        l.watchdog.cancel();
      }
    } finish{*link};
    tcp::socket& socket = link->socket;
    bool& timed_out = link->timed_out;
    Clock::time_point& deadline = link->deadline;

    const std::string where = "--connect " + o_.connect;
    std::error_code ec;
    tcp::resolver resolver(io_);
    auto endpoints = co_await resolver.async_resolve(address_.host, std::to_string(address_.port),
                                                     asio::redirect_error(asio::use_awaitable, ec));
    if (ec) {
      error = where + ": cannot resolve host: " + ec.message();
      co_return Outcome::kDropped;
    }
    co_await asio::async_connect(socket, endpoints, asio::redirect_error(asio::use_awaitable, ec));
    if (ec) {
      error = where + ": " + (timed_out ? std::string("connect timed out") : ec.message());
      co_return Outcome::kDropped;
    }
    socket.set_option(tcp::no_delay(true), ec);
    const Bytes hello = sc.hello_bytes();
    co_await asio::async_write(socket, asio::buffer(hello),
                               asio::redirect_error(asio::use_awaitable, ec));
    if (ec) {
      error = where + ": cannot send Hello: " + ec.message();
      co_return Outcome::kDropped;
    }
    std::vector<std::uint8_t> buf(64 * 1024);
    for (;;) {
      deadline = Clock::now() + seconds_to_duration(kIdleTimeoutSeconds);
      const std::size_t n = co_await socket.async_read_some(
          asio::buffer(buf), asio::redirect_error(asio::use_awaitable, ec));
      if (ec) {
        if (timed_out) {
          error = where + ": no data from the encoder for " + json_number(kIdleTimeoutSeconds) +
                  " s after " + std::to_string(stats_.frames) + " frames";
          co_return Outcome::kDropped;
        }
        if (sc.finish()) co_return Outcome::kEnded;
        error = where + ": encoder closed the connection mid-stream after " +
                std::to_string(stats_.frames) + " frames (" + sc.error() + ")";
        co_return Outcome::kDropped;
      }
      const bool ok = sc.feed(std::span<const std::uint8_t>(buf.data(), n));
      if (sc.session_info()) note_session(*sc.session_info());
      // Frames decoded before a failure in the same chunk are still shown and saved.
      DecodedFrame f;
      while (sc.pop_frame(f)) {
        if (!on_frame(sc, f)) co_return Outcome::kEnded;  // window closed
      }
      if (!ok) {
        const auto& se = sc.server_error();
        if (se) {
          error = where + ": encoder sent Error: " + std::string(error_code_name(se->code)) + ": " +
                  se->text;
          co_return se->code == ErrorCode::kShuttingDown ? Outcome::kDropped : Outcome::kFailed;
        }
        error = where + ": bad data from the encoder: " + sc.error();
        co_return Outcome::kFailed;
      }
      if (sc.ended()) {
        // EndOfStream: nothing may follow; closing now lets the server count us as done.
        if (sc.finish()) co_return Outcome::kEnded;
        error = where + ": " + sc.error();
        co_return Outcome::kFailed;
      }
    }
  }

  void note_session(const SessionInfo& info) {
    stats_.fps = info.fps;
    stats_.codec = std::string(codec_name(info.codec.codec));
    stats_.fap_quant = info.codec.fap_quant;
    stats_.intra_period = info.codec.intra_period;
    stats_.fap_mask_count = static_cast<int>(info.codec.mask.count());
    live_ = info.frame_count == 0;
    saved_.fps = info.fps;
  }

  // Returns false when the sink asks to stop (window closed).
  bool on_frame(const StreamClient& sc, const DecodedFrame& f) {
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
        if (!sc.model()) throw Error("--connect " + o_.connect + ": frame before the model");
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
      first_frame_time_ = Clock::now();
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
      const double secs = std::chrono::duration<double>(Clock::now() - first_frame_time_).count();
      fs.kbit_per_s = secs > 0 ? static_cast<double>(sc.bytes_received()) * 8.0 / secs / 1000.0 : 0;
      if (!sink_->frame(fs, animator_->positions(), animator_->normals())) return false;
    }
    // --frames N: a live stream has no end of its own; stop as a closed window does.
    return o_.max_frames == 0 || stats_.frames < o_.max_frames;
  }

  void write_outputs() {
    if (!o_.save_fap.empty() && !saved_.frames.empty()) {
      if (!saved_.head_translation.empty())
        saved_.head_translation.resize(saved_.frames.size(), glm::vec3(0.f));
      write_fap_file(o_.save_fap, saved_);
    }
    if (!o_.stats_json.empty()) write_file_atomic(o_.stats_json, format_connect_stats_json(stats_));
  }

  void print_summary() const {
    std::fprintf(stderr,
                 "decoder: %llu frames at %g fps, %s fap_quant %d: %.1f bits/frame (%.2f kbit/s; "
                 "raw vertices %.0f kbit/s), preamble %llu B, total %llu B, latency p50 %.0f us "
                 "p99 %.0f us%s\n",
                 static_cast<unsigned long long>(stats_.frames), stats_.fps, stats_.codec.c_str(),
                 stats_.fap_quant, stats_.fap_bits_per_frame(), stats_.fap_kbit_per_s(),
                 stats_.raw_vertex_stream_kbit_per_s(),
                 static_cast<unsigned long long>(stats_.preamble_bytes),
                 static_cast<unsigned long long>(stats_.total_bytes), stats_.latency_percentile(50),
                 stats_.latency_percentile(99),
                 stats_.paced()
                     ? ""
                     : " (stream not paced: frames waited in the socket while this decoder "
                       "worked; encoder --realtime measures transport latency)");
    if (stats_.frames_outside_fat_range > 0)
      std::fprintf(stderr,
                   "decoder: %llu of %llu frames have a FAP outside the range the FAT was fitted "
                   "on (most often FAP %d): the model extrapolates there\n",
                   static_cast<unsigned long long>(stats_.frames_outside_fat_range),
                   static_cast<unsigned long long>(stats_.frames), stats_.fap_most_outside);
  }

  const DecoderOptions& o_;
  ConnectAddress address_;
  asio::io_context io_;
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
  Clock::time_point first_frame_time_;
};

}  // namespace

int run_connect(const DecoderOptions& o) {
  Receiver r(o);
  return r.run();
}

}  // namespace fapstream
