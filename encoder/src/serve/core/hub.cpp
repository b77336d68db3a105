// The serving core behind `encoder --listen / --http / --publish` (hub.hpp). One thread, one
// io_context, C++20 coroutines: per viewer a reader (feeds EncoderSession) and a writer (drains
// a bounded queue) over the Link its transport gave it; per viewer a producer coroutine (own
// timeline) or one shared live timeline; one sweeper for every timeout. Single-threaded on
// purpose: no locks, and the machine has few cores. The live timeline is one core with two
// sources: the clip, paced by a timer (live_timeline), and frames a LiveInput pushes as they
// arrive (push); both end in broadcast(). Transports (serve/tcp, serve/websocket, serve/nats)
// only accept or open links.
#include <algorithm>
#include <array>
#include <chrono>
#include <cstdio>
#include <deque>
#include <functional>
#include <map>
#include <memory>
#include <optional>
#include <span>
#include <string>
#include <vector>

#include <asio.hpp>

#include "fapstream/common/error.hpp"
#include "fapstream/common/fap_file.hpp"
#include "fapstream/common/files.hpp"
#include "fapstream/encoder/hub.hpp"
#include "fapstream/encoder/serve.hpp"
#include "fapstream/encoder/tuning.hpp"
#include "fapstream/protocol/preamble.hpp"
#include "fapstream/protocol/session.hpp"

namespace fapstream {
namespace {

using Clock = std::chrono::steady_clock;

Clock::duration seconds_to_duration(double s) {
  return std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(s));
}

// One queued write. A viewer's own timeline (kFrame) and EndOfStream are coded by the writer
// just before they are written, so the send time in such a frame is the moment it goes to the
// socket, and the session's frame count always matches what was coded. A shared timeline's
// frame (kCoded) is coded once in broadcast() for every viewer and stamped there; it is written
// from the shared buffer (from `offset` on when the link took a prefix at once, enqueue_coded).
struct Out {
  enum Kind { kBytes, kFrame, kCoded, kEnd } kind = kBytes;
  Bytes bytes;                         // kBytes
  std::uint64_t frame = 0;             // kFrame: timeline index (kCoded carries its own)
  bool intra = false;                  // kFrame: the timeline's refresh frame; kCoded: as coded
  std::shared_ptr<const Bytes> coded;  // kCoded: the framed message, shared by every viewer
  std::size_t offset = 0;              // kCoded: bytes of it already written
  bool counted = false;                // kCoded: the session has counted it (note_coded)
};

struct Conn {
  Conn(asio::io_context& io, std::unique_ptr<Link> l, std::uint64_t n)
      : id(n), peer(l->peer()), link(std::move(l)), wake(io), drained(io) {}

  std::uint64_t id;
  std::string peer;
  std::unique_ptr<Link> link;
  std::optional<EncoderSession> session;  // empty for a refused connection
  std::deque<Out> queue;                  // writes waiting for the writer
  asio::steady_timer wake;                // the writer waits here for work
  asio::steady_timer drained;             // a producer waits here for the queue to shrink
  Clock::time_point connected_at = Clock::now();
  Clock::time_point write_started;
  bool write_pending = false;
  bool streaming = false;  // completed the handshake (counts as a stream)
  bool flushing = false;   // write what is queued, then close
  bool shut_send = false;  // our side is shut down, waiting for the peer's EOF
  bool reader_done = false;
  bool closed = false;
  Clock::time_point linger_deadline;
  std::string reason;
  // --live
  bool joined = false, skipping = false;
  // A viewer that joined between two intra frames of the shared timeline: until the next one,
  // its frames are the timeline's reconstruction coded by this coder of its own (hold 0).
  std::optional<BroadcastCoder> bridge;
  std::uint64_t skipped = 0, skip_events = 0;

  std::size_t pending() const { return queue.size() + (write_pending ? 1 : 0); }
};
using ConnPtr = std::shared_ptr<Conn>;

}  // namespace

struct Hub::Impl final : public LiveSink {
  Impl(Hub& hub, asio::io_context& io, const EncoderOptions& o, ServeSource src, LiveInput* input)
      : hub_(hub),
        o_(o),
        src_(std::move(src)),
        input_(input),
        io_(io),
        signals_(io_, SIGINT, SIGTERM),
        sweep_timer_(io_),
        stop_timer_(io_) {
    // The decoders get the quantised preamble (preamble.hpp): the encoder's level choice and
    // everything it reports use that same model, so both sides agree bit for bit.
    // Coded once: the payloads that carry the reconstruction are framed as they are.
    if (!src_.model.mesh.positions.empty()) {
      CodedPreamble coded = code_preamble(src_.model);
      src_.model = std::move(coded.model);
      model_payload_ = std::move(coded.model_payload);
      fat_payload_ = std::move(coded.fat_payload);
    }
    // --publish is a broadcast: its viewers share one timeline.
    live_ = o.live || input_ != nullptr || !o.publish.empty();
    // A pushed timeline's rate is that of its input, known at its first packet unless --fps
    // says it; decoders that connect before wait in the listen backlog.
    if (!src_.pushed)
      configure(src_.faps.fps);
    else if (o.fps > 0)
      configure(o.fps);
  }

  // The codec, the session config and the queue bound for a stream at `fps`.
  void configure(double fps) {
    const std::size_t n = src_.faps.frames.size();
    // The token is checked here, in constant time (tokens_equal), not by the session's string
    // compare: the session sees an open server and the transport refuses a wrong token.
    config_.token.clear();
    config_.codec.codec = o_.codec == "mpeg4" ? CodecId::kMpeg4 : CodecId::kFapstream;
    config_.codec.fap_quant = o_.fap_quant;
    config_.codec.intra_period = intra_period_for(fps, o_.intra_period_s);
    config_.codec.mask = src_.pushed ? src_.mask : sequence_mask(src_.faps);
    {
      // Ranges that fit the whole clip, so real captures beyond the table's ranges are not
      // clamped (a loop also jumps from the last frame back to the first), and the cross-FAP
      // predictors of the fapstream codec; the hold follows both.
      const std::vector<FapFrame>& frames = src_.faps.frames;
      std::vector<FapFrame> looped;  // copied only when looping
      if (o_.loop && !frames.empty()) {
        looped = frames;
        looped.push_back(frames.front());
      }
      const std::span<const FapFrame> fit = looped.empty() ? std::span(frames) : std::span(looped);
      config_.tuning = hold_tuning(src_.model, o_.fap_quant, o_.fap_hold);
      // The transform is fitted to the motion it codes: a clip known in full gets one where it
      // codes that clip better (choose_transform); live input gets the one fitted on the
      // model's training FAPs, which codes other captures of the head at about half the
      // scalar codec's error for fewer bits (bench_generalisation --codec, docs/codec.md).
      if (o_.fap_transform == "on" && !fit.empty()) {
        if (!src_.pushed) {
          transformed_ = choose_transform(config_.codec, src_.model, fit, config_.tuning);
        } else {
          transformed_ = fit_transform(config_.codec, src_.model, fit);
          // No trained priors: the training FAPs only stand in for what the phone will send.
          fit_codec(config_.codec, fit, config_.tuning, false);
        }
      } else if (!fit.empty()) {
        fit_codec(config_.codec, fit, config_.tuning, !src_.pushed);
      }
      if (src_.widen) src_.widen(config_.codec);
    }
    config_.fps = fps;
    config_.frame_count = (live_ || o_.loop) ? 0u : static_cast<std::uint32_t>(n);
    config_.has_head_translation = src_.pushed || src_.faps.head_translation.size() == n;
    check_codec_params(config_.codec);
    preamble_ = model_payload_.empty() ? build_preamble(src_.model)
                                       : build_preamble(src_.model, model_payload_, fat_payload_);
    period_ = seconds_to_duration(1.0 / config_.fps);
    // Bounded queue: about two seconds of frames (never fewer than 16).
    queue_frames_ = std::max<std::size_t>(16, static_cast<std::size_t>(2 * config_.fps));
    configured_ = true;
  }

  double offer_rate(double fps) override {
    if (!configured_) {
      configure(fps);
      if (!o_.quiet)
        std::fprintf(stderr, "encoder: live input at %g fps, %s; accepting decoders\n", fps,
                     coding().c_str());
      for (Transport* t : transports_) t->accept();
    }
    return config_.fps;
  }

  // A pushed frame: refresh when its index reaches or passes the next multiple of the intra
  // period (a timeline with gaps may skip the multiple itself), then the common fan-out.
  void push(std::shared_ptr<const LiveFrame> f) override {
    if (stopping_ || !configured_) return;
    if (pushed_any_ && f->index <= last_pushed_) return;
    const auto period = static_cast<std::uint64_t>(std::max(config_.codec.intra_period, 1));
    const bool intra = !pushed_any_ || f->index / period != last_pushed_ / period ||
                       is_intra_index(f->index, config_.codec.intra_period);
    last_pushed_ = f->index;
    pushed_any_ = true;
    record(f->index, f->frame, &f->head_translation);
    broadcast(f->index, intra, f);
  }

  // "50 FAPs transform-coded (27 coefficients)" or "FAP by FAP" (a pushed timeline's codec,
  // once configured): the coefficients that are not silent (docs/codec.md).
  std::string coding() const {
    if (!transformed_) return "FAP by FAP";
    const std::vector<std::uint8_t>& faps = config_.codec.transform.faps;
    const auto coded = std::count_if(faps.begin(), faps.end(),
                                     [&](std::uint8_t f) { return !is_silent(config_.codec, f); });
    return std::to_string(faps.size()) + " FAPs transform-coded (" + std::to_string(coded) +
           " coefficients)";
  }

  // What the transports print next to their address.
  std::string describe() const {
    char buf[256];
    if (src_.pushed)
      std::snprintf(buf, sizeof buf, "live input%s, %s, fap_quant %d, hold %g%s%s",
                    configured_ ? "" : "; decoders accepted from its first packet",
                    o_.codec.c_str(), o_.fap_quant, o_.fap_hold, configured_ ? ", " : "",
                    configured_ ? coding().c_str() : "");
    else
      std::snprintf(
          buf, sizeof buf, "%zu frames at %g fps, %s, fap_quant %d, hold %g, %s%s%s%s",
          src_.faps.frames.size(), config_.fps, o_.codec.c_str(), o_.fap_quant, o_.fap_hold,
          transformed_ ? coding().c_str()
                       : (std::to_string(config_.tuning.exempt.count()) + " FAPs exempt").c_str(),
          live_ ? ", live" : "", o_.realtime ? ", realtime" : "", o_.loop ? ", loop" : "");
    return buf;
  }

  int run() {
    if (transports_.empty()) throw Error("nothing to serve on: give --listen, --http or --publish");
    for (Transport* t : transports_) t->open(io_, hub_);
    signals_.async_wait([this](const std::error_code& e, int sig) {
      if (!e) shutdown(sig == SIGINT ? "SIGINT" : "SIGTERM", true);
    });
    if (configured_)
      for (Transport* t : transports_) t->accept();
    asio::co_spawn(io_, sweeper(), hub_task("the connection sweeper"));
    if (input_) input_->start(io_, *this);
    io_.run();
    write_record();
    // A failed core task stopped the server: the caller reports it like any other Error.
    if (!failure_.empty()) throw Error(failure_);
    if (!o_.quiet && input_) std::fprintf(stderr, "encoder: %s\n", input_->summary().c_str());
    if (!o_.quiet)
      std::fprintf(stderr, "encoder: served %d stream%s\n", streams_ended_,
                   streams_ended_ == 1 ? "" : "s");
    return 0;
  }

  // A transport's new viewer.
  void adopt(std::unique_ptr<Link> link) {
    if (stopping_) {
      link->close();
      return;
    }
    if (conns_.size() >= static_cast<std::size_t>(o_.max_clients) + 64) {
      link->close();  // flood: not even an Error message
      return;
    }
    auto c = std::make_shared<Conn>(io_, std::move(link), next_id_++);
    const bool full = accepted_open() >= static_cast<std::size_t>(o_.max_clients);
    conns_[c->id] = c;
    if (full) {
      log(*c, "refused: too many clients");
      enqueue(*c, error_frame(ErrorCode::kTooManyClients,
                              "server has " + std::to_string(o_.max_clients) + " clients"));
      flush_then_close(c, "refused: too many clients");
    } else {
      c->session.emplace(config_, &src_.model, preamble_, "client " + std::to_string(c->id));
      log(*c, "connected");
    }
    asio::co_spawn(io_, reader(c), conn_task(c, Task::kReader));
    asio::co_spawn(io_, writer(c), conn_task(c, Task::kWriter));
  }

  // Completion handlers for the coroutines. asio::detached would drop an exception and leave
  // the connection (or every viewer, for the shared timeline) silently stuck; instead a
  // connection's task failing closes that connection alone, with the reason in the log and, when
  // its writer still runs, an Error(kInternal) to the viewer; a core task failing stops the
  // server and run() throws.
  static std::string what_of(const std::exception_ptr& e) {
    try {
      std::rethrow_exception(e);
    } catch (const std::exception& x) {
      return x.what();
    } catch (...) {
      return "unknown exception";
    }
  }
  enum class Task { kReader, kWriter, kTimeline };
  std::function<void(std::exception_ptr)> conn_task(ConnPtr c, Task task) {
    return [this, c, task](std::exception_ptr e) {
      if (!e || c->closed) return;
      static constexpr const char* kName[] = {"reader", "writer", "timeline"};
      const std::string why =
          std::string("internal error in the ") + kName[static_cast<int>(task)] + ": " + what_of(e);
      if (task == Task::kWriter) {
        close_conn(c, why);
        return;
      }
      if (task == Task::kReader) c->reader_done = true;
      c->queue.clear();
      enqueue(*c, error_frame(ErrorCode::kInternal, why));
      flush_then_close(c, why);
    };
  }
  std::function<void(std::exception_ptr)> hub_task(const char* task) {
    return [this, task](std::exception_ptr e) {
      if (!e) return;
      if (failure_.empty()) failure_ = std::string(task) + " failed: " + what_of(e);
      if (!o_.quiet) std::fprintf(stderr, "encoder: %s\n", failure_.c_str());
      shutdown(failure_, false);  // viewers get Error(kShuttingDown); the linger bounds the rest
    };
  }
  std::string failure_;

  // Stops accepting; open sessions get Error(kShuttingDown) after the frame being written.
  void shutdown(const std::string& why, bool signalled) {
    if (stopping_) return;
    stopping_ = true;
    if (!o_.quiet) std::fprintf(stderr, "encoder: shutting down (%s)\n", why.c_str());
    if (input_) input_->stop();
    for (Transport* t : transports_) t->stop();
    signals_.cancel();
    std::vector<ConnPtr> all;
    for (const auto& [id, c] : conns_) all.push_back(c);
    for (const auto& c : all) {
      if (c->closed || c->flushing) continue;
      c->queue.clear();
      if (c->session && c->session->state() != EncoderSession::State::kClosed) {
        Bytes out;
        c->session->append_error(
            ErrorCode::kShuttingDown,
            signalled ? "server shutting down (" + why + ")" : "server shutting down", out);
        enqueue(*c, std::move(out));
      }
      flush_then_close(c, "server shutting down");
    }
    if (conns_.empty()) {
      io_.stop();
      return;
    }
    // Whatever is still open after this is cut.
    stop_timer_.expires_after(seconds_to_duration(kLingerSeconds + 1.0));
    stop_timer_.async_wait([this](const std::error_code& e) {
      if (!e) io_.stop();
    });
  }

  std::vector<Transport*> transports_;
  bool stopping_ = false;

  void log(const Conn& c, const std::string& what) {
    if (!o_.quiet)
      std::fprintf(stderr, "encoder: client %llu %s %s\n", static_cast<unsigned long long>(c.id),
                   c.peer.c_str(), what.c_str());
  }

  std::size_t accepted_open() const {
    std::size_t n = 0;
    for (const auto& [id, c] : conns_) n += (c->session && !c->flushing) ? 1 : 0;
    return n;
  }

  asio::awaitable<void> reader(ConnPtr c) {
    std::array<std::uint8_t, 4096> buf;
    for (;;) {
      std::error_code ec;
      const std::size_t n = co_await c->link->read_some(buf, ec);
      if (c->closed) co_return;
      if (ec || n == 0) {
        if (!ec) ec = asio::error::eof;
        c->reader_done = true;
        if (c->flushing) {
          // Our last message is queued or written; the peer has gone, nothing left to read.
          if (c->shut_send || c->pending() == 0) close_conn(c, c->reason);
          co_return;
        }
        // Decoders never half-close: EOF while streaming means the decoder went away.
        std::string why = ec == asio::error::eof ? (c->streaming ? "client closed the connection"
                                                                 : "closed before Hello")
                                                 : "read failed: " + ec.message();
        close_conn(c, why);
        co_return;
      }
      // While refusing / closing, input is discarded (the linger deadline bounds it).
      if (c->flushing || !c->session || c->session->state() == EncoderSession::State::kClosed)
        continue;
      Bytes out;
      const auto before = c->session->state();
      c->session->on_received(std::span<const std::uint8_t>(buf.data(), n), out);
      if (!out.empty()) enqueue(*c, std::move(out));
      const auto after = c->session->state();
      if (after == EncoderSession::State::kClosed) {
        std::string why = c->session->close_reason();
        flush_then_close(c, "refused: " + (why.empty() ? std::string("bad message") : why));
      } else if (before == EncoderSession::State::kAwaitHello &&
                 after == EncoderSession::State::kStreaming) {
        if (!o_.token.empty() && !tokens_equal(c->session->hello().token, o_.token)) {
          c->queue.clear();  // SessionInfo and preamble must not leave
          enqueue(*c, error_frame(ErrorCode::kBadToken, "the token does not match"));
          flush_then_close(c, "refused: bad token");
          continue;
        }
        start_stream(c);
      }
    }
  }

  asio::awaitable<void> writer(ConnPtr c) {
    for (;;) {
      while (c->queue.empty() && !c->closed && !c->flushing) {
        std::error_code ec;
        c->wake.expires_at(Clock::time_point::max());
        co_await c->wake.async_wait(asio::redirect_error(asio::use_awaitable, ec));
      }
      if (c->closed) co_return;
      if (c->queue.empty()) {  // flushing and everything written
        if (c->reader_done) {
          close_conn(c, c->reason);
        } else {
          // Half-close and let the peer read our last message before the socket goes.
          c->link->shutdown_send();
          c->shut_send = true;
          c->linger_deadline = Clock::now() + seconds_to_duration(kLingerSeconds);
        }
        co_return;
      }
      Out next = std::move(c->queue.front());
      c->queue.pop_front();
      Bytes buf = std::move(next.bytes);
      // A shared frame is written from its shared buffer; the rest from `buf`, once filled.
      std::span<const std::uint8_t> shared;
      if (next.kind == Out::kCoded && next.counted) {
        shared = std::span<const std::uint8_t>(*next.coded).subspan(next.offset);
      } else if (next.kind != Out::kBytes) {
        if (!c->session || c->session->state() != EncoderSession::State::kStreaming) continue;
        const std::uint64_t k = next.frame;
        if (next.kind == Out::kCoded) {
          c->session->note_coded(next.intra);
          shared = *next.coded;
        } else if (next.kind == Out::kFrame) {
          c->session->append_frame(static_cast<std::uint32_t>(k),
                                   src_.faps.frames[k % src_.faps.frames.size()],
                                   head_translation(k), steady_now_us(), buf);
        } else {
          c->session->append_end_of_stream(buf);
        }
      }
      const std::span<const std::uint8_t> data =
          next.kind == Out::kCoded ? shared : std::span<const std::uint8_t>(buf);
      c->write_pending = true;
      c->write_started = Clock::now();
      std::error_code ec;
      // One contiguous buffer per frame: the link writes it in as few syscalls as the kernel
      // allows, and no other write can interleave.
      co_await c->link->write(data, ec);
      c->write_pending = false;
      c->drained.cancel();
      if (c->closed) co_return;
      if (ec) {
        close_conn(c, "write failed: " + ec.message());
        co_return;
      }
    }
  }

  asio::awaitable<void> sweeper() {
    const auto handshake = seconds_to_duration(o_.handshake_timeout_s);
    const auto write_timeout = seconds_to_duration(kWriteTimeoutSeconds);
    while (!io_.stopped()) {
      std::error_code ec;
      sweep_timer_.expires_after(std::chrono::milliseconds(50));
      co_await sweep_timer_.async_wait(asio::redirect_error(asio::use_awaitable, ec));
      if (ec) co_return;
      const auto now = Clock::now();
      std::vector<ConnPtr> all;
      for (const auto& [id, c] : conns_) all.push_back(c);
      for (const auto& c : all) {
        if (c->closed) continue;
        if (c->shut_send && now > c->linger_deadline) {
          close_conn(c, c->reason);
        } else if (c->write_pending && now - c->write_started > write_timeout) {
          close_conn(c, "dropped: write timeout (client not reading)");
        } else if (c->session && !c->flushing &&
                   c->session->state() == EncoderSession::State::kAwaitHello &&
                   now - c->connected_at > handshake) {
          enqueue(*c, error_frame(ErrorCode::kBadMessage, "handshake timeout: no Hello"));
          flush_then_close(c, "dropped: handshake timeout");
        }
      }
      if (stopping_ && conns_.empty()) io_.stop();
    }
  }

  void enqueue(Conn& c, Bytes bytes) {
    c.queue.push_back(Out{Out::kBytes, std::move(bytes), 0, false, nullptr, 0, false});
    c.wake.cancel();
  }
  void enqueue_frame(Conn& c, std::uint64_t k) {
    c.queue.push_back(Out{Out::kFrame, {}, k, false, nullptr, 0, false});
    c.wake.cancel();
  }
  void enqueue_coded(Conn& c, const BroadcastCoder::Coded& coded) {
    // Nothing queued and no write in flight: the link takes the frame now, from here, instead
    // of after a trip through its writer coroutine (the 10th viewer's latency is then the 9
    // writes before it, as with plain sockets); what it does not take is queued.
    Out out{Out::kCoded, {}, 0, coded.intra, coded.framed, 0, false};
    if (c.queue.empty() && !c.write_pending) {
      c.session->note_coded(coded.intra);
      out.counted = true;
      out.offset = c.link->try_write(*coded.framed);
      if (out.offset == coded.framed->size()) return;
    }
    c.queue.push_back(std::move(out));
    c.wake.cancel();
  }
  void enqueue_end(Conn& c) {
    c.queue.push_back(Out{Out::kEnd, {}, 0, false, nullptr, 0, false});
    c.wake.cancel();
  }

  void flush_then_close(const ConnPtr& c, std::string reason) {
    if (c->closed || c->flushing) return;
    c->flushing = true;
    c->reason = std::move(reason);
    c->wake.cancel();
    c->drained.cancel();
  }

  void close_conn(const ConnPtr& c, const std::string& reason) {
    if (c->closed) return;
    c->closed = true;
    c->link->close();
    c->wake.cancel();
    c->drained.cancel();
    std::string what = "disconnected: " + reason;
    if (c->session && c->streaming)
      what += " (" + std::to_string(c->session->frames_sent()) + " frames sent";
    if (c->streaming && live_) what += ", " + std::to_string(c->skipped) + " skipped";
    if (c->session && c->streaming) what += ")";
    log(*c, what);
    conns_.erase(c->id);
    if (c->streaming) {
      ++streams_ended_;
      if (o_.clients > 0 && streams_ended_ >= o_.clients && !stopping_)
        shutdown("served " + std::to_string(streams_ended_) + " streams", false);
    }
    if (stopping_ && conns_.empty()) io_.stop();
  }

  void start_stream(const ConnPtr& c) {
    c->streaming = true;
    log(*c, std::string("streaming (") + (c->session->higher() ? "higher" : "lower") + " mode)");
    if (src_.pushed) {
      // The input drives the timeline; this decoder joins at its next refresh frame.
    } else if (o_.live) {
      // --live-wait N: the first N decoders all see the timeline from frame 0.
      std::size_t streaming = 0;
      for (const auto& [id, other] : conns_) streaming += other->streaming && !other->closed;
      if (!live_running_ && streaming >= static_cast<std::size_t>(o_.live_wait)) {
        live_running_ = true;
        asio::co_spawn(io_, live_timeline(), hub_task("the shared timeline"));
      }
    } else {
      asio::co_spawn(io_, own_timeline(c), conn_task(c, Task::kTimeline));
    }
  }

  const glm::vec3* head_translation(std::uint64_t k) const {
    const auto& ht = src_.faps.head_translation;
    return ht.empty() ? nullptr : &ht[k % ht.size()];
  }

  bool can_stream(const Conn& c) const {
    return !c.closed && !c.flushing && c.session &&
           c.session->state() == EncoderSession::State::kStreaming;
  }

  // Each client from frame 0: paced at fps (--realtime) or by the client's reading speed.
  asio::awaitable<void> own_timeline(ConnPtr c) {
    const std::size_t n = src_.faps.frames.size();
    asio::steady_timer timer(io_);
    const auto start = Clock::now();
    for (std::uint64_t k = 0; o_.loop || k < n; ++k) {
      std::error_code ec;
      if (o_.realtime) {
        timer.expires_at(start + period_ * static_cast<long long>(k));
        co_await timer.async_wait(asio::redirect_error(asio::use_awaitable, ec));
        if (!can_stream(*c)) co_return;
        if (c->pending() >= queue_frames_) {
          c->queue.clear();
          enqueue(*c, error_frame(ErrorCode::kBadMessage, "client too slow for real time"));
          flush_then_close(c, "dropped: too slow for --realtime (queue full)");
          co_return;
        }
      } else {
        // Backpressure: produce the next frame only when the previous one is written, so the
        // send time stamped into it is close to the moment it leaves.
        while (can_stream(*c) && c->pending() >= 1) {
          c->drained.expires_at(Clock::time_point::max());
          co_await c->drained.async_wait(asio::redirect_error(asio::use_awaitable, ec));
        }
      }
      if (!can_stream(*c)) co_return;
      enqueue_frame(*c, k);
    }
    if (!can_stream(*c)) co_return;
    enqueue_end(*c);
    flush_then_close(c, "end of stream");
  }

  // --live: one timeline paced at fps, started by the first client; late joiners (and clients
  // that fell behind) enter at an intra frame.
  asio::awaitable<void> live_timeline() {
    const std::size_t n = src_.faps.frames.size();
    const int intra_period = config_.codec.intra_period;
    asio::steady_timer timer(io_);
    const auto start = Clock::now();
    std::uint64_t k = 0;
    for (; !stopping_ && (o_.loop || k < n); ++k) {
      std::error_code ec;
      timer.expires_at(start + period_ * static_cast<long long>(k));
      co_await timer.async_wait(asio::redirect_error(asio::use_awaitable, ec));
      if (stopping_) break;
      if (!o_.record.empty()) record(k, src_.faps.frames[k % n], head_translation(k));
      broadcast(k, is_intra_index(k, intra_period), nullptr);
    }
    live_running_ = false;
    if (stopping_) co_return;
    std::vector<ConnPtr> all;
    for (const auto& [id, c] : conns_)
      if (can_stream(*c) && c->streaming) all.push_back(c);
    for (const auto& c : all) {
      enqueue_end(*c);
      flush_then_close(c, "end of stream");
    }
  }

  // The fan-out of one timeline frame to every streaming decoder: a late joiner starts at once
  // (bridged to the next refresh frame), a decoder that fell behind resumes at a refresh frame;
  // a full queue starts skipping (never blocks).
  // The frame is coded once, for all its receivers (BroadcastCoder): a pushed frame stamped
  // with its packet's arrival (a decoder's latency then runs from the packet received to the
  // frame decoded), a clip frame with the moment of its fan-out.
  void broadcast(std::uint64_t k, bool intra, const std::shared_ptr<const LiveFrame>& pushed) {
    std::vector<ConnPtr> all;
    for (const auto& [id, c] : conns_)
      if (can_stream(*c) && c->streaming) all.push_back(c);
    const bool after_uncoded = !previous_coded_;
    previous_coded_ = false;
    std::optional<BroadcastCoder::Coded> coded;
    const glm::vec3* ht = pushed ? &pushed->head_translation : head_translation(k);
    const std::uint64_t stamp = pushed ? pushed->arrival_us : steady_now_us();
    auto code = [&]() -> const BroadcastCoder::Coded& {
      if (!coded) {
        if (!coder_) coder_.emplace(config_);
        // Every receiver of this coder's inter frame received its previous one (resuming is at
        // intra frames only, a joiner is bridged by its own coder), so an uncoded previous
        // frame means intra; forcing it keeps the stream decodable were that rule broken.
        const bool force = intra || after_uncoded;
        coded = coder_->code(static_cast<std::uint32_t>(k),
                             pushed ? pushed->frame : src_.faps.frames[k % src_.faps.frames.size()],
                             ht, stamp, force);
        previous_coded_ = true;
      }
      return *coded;
    };
    for (const auto& c : all) {
      if (!c->joined) {
        c->joined = true;
        // It starts now, not at the next intra frame (up to --intra-period away): the
        // timeline's reconstruction re-coded exactly, intra first, decodes to what every
        // other viewer decodes.
        if (!intra) c->bridge.emplace(config_);
      }
      if (c->skipping) {
        if (intra && c->pending() <= queue_frames_ / 4) {
          c->skipping = false;
        } else {
          ++c->skipped;
          continue;
        }
      }
      if (c->pending() >= queue_frames_) {
        c->skipping = true;
        c->bridge.reset();  // it resumes at an intra frame of the timeline
        ++c->skipped;
        ++c->skip_events;
        log(*c, "too slow: skipping to the next intra frame");
        continue;
      }
      if (c->bridge && intra) c->bridge.reset();
      if (c->bridge) {
        code();
        enqueue_coded(*c,
                      c->bridge->code_following(*coder_, static_cast<std::uint32_t>(k), ht, stamp));
        continue;
      }
      enqueue_coded(*c, code());
    }
  }

  // --record: the timeline as broadcast; a gap repeats the last frame (what a decoder shows),
  // at most kMaxRecordGapSeconds of it, and the file stops growing at kMaxRecordSeconds.
  static constexpr double kMaxRecordGapSeconds = 60.0;
  static constexpr double kMaxRecordSeconds = 4 * 3600.0;
  void record(std::uint64_t k, const FapFrame& f, const glm::vec3* ht) {
    if (o_.record.empty()) return;
    auto& rec = record_.frames;
    const auto cap = static_cast<std::size_t>(kMaxRecordSeconds * config_.fps);
    if (rec.empty()) {
      record_base_ = k;
      record_.fps = config_.fps;
      record_.name = "livelink";
    } else {
      const std::uint64_t want = k - record_base_;  // this frame's slot
      const auto gap_cap = static_cast<std::uint64_t>(kMaxRecordGapSeconds * config_.fps);
      const std::uint64_t fill = std::min<std::uint64_t>(want - rec.size(), gap_cap);
      for (std::uint64_t i = 0; i < fill && rec.size() < cap; ++i) {
        rec.push_back(rec.back());
        record_.head_translation.push_back(record_.head_translation.back());
      }
      record_base_ = k - rec.size();  // a capped gap shifts the slots, never reorders them
    }
    if (rec.size() >= cap) return;
    rec.push_back(f);
    record_.head_translation.push_back(ht ? *ht : glm::vec3(0.f));
  }
  void write_record() {
    if (o_.record.empty()) return;
    try {
      if (record_.frames.empty()) {
        if (!o_.quiet) std::fprintf(stderr, "encoder: --record: nothing was broadcast, no file\n");
        return;
      }
      // temp file + rename: whole or absent
      write_fap_file(o_.record, o_.fap_integers ? whole_units(record_) : record_);
      if (!o_.quiet)
        std::fprintf(stderr, "encoder: recorded %zu frames to %s\n", record_.frames.size(),
                     o_.record.c_str());
    } catch (const Error& e) {
      std::fprintf(stderr, "encoder: --record: %s\n", e.what());
    }
  }

  Hub& hub_;
  const EncoderOptions& o_;
  ServeSource src_;
  LiveInput* input_ = nullptr;
  bool live_ = false, configured_ = false, transformed_ = false;
  bool pushed_any_ = false;
  std::uint64_t last_pushed_ = 0;
  FapSequence record_;
  std::uint64_t record_base_ = 0;
  asio::io_context& io_;
  asio::signal_set signals_;
  asio::steady_timer sweep_timer_, stop_timer_;
  ServerConfig config_;
  std::shared_ptr<const Bytes> preamble_;
  std::vector<std::uint8_t> model_payload_, fat_payload_;  // code_preamble's, for preamble_
  Clock::duration period_{};
  std::size_t queue_frames_ = 16;
  std::map<std::uint64_t, ConnPtr> conns_;
  std::uint64_t next_id_ = 1;
  int streams_ended_ = 0;
  bool live_running_ = false;
  // The shared timeline's coder (made at its first frame, after configure) and whether the
  // previous broadcast was coded (no receiver means not), so a frame after a gap is intra.
  std::optional<BroadcastCoder> coder_;
  bool previous_coded_ = false;
};

Hub::Hub(asio::io_context& io, const EncoderOptions& o, ServeSource src, LiveInput* input)
    : impl_(std::make_unique<Impl>(*this, io, o, std::move(src), input)) {}
Hub::~Hub() = default;
void Hub::add(Transport& t) { impl_->transports_.push_back(&t); }
void Hub::adopt(std::unique_ptr<Link> link) { impl_->adopt(std::move(link)); }
int Hub::run() { return impl_->run(); }
void Hub::shutdown(const std::string& why) { impl_->shutdown(why, false); }
const EncoderOptions& Hub::options() const { return impl_->o_; }
bool Hub::stopping() const { return impl_->stopping_; }
std::string Hub::describe() const { return impl_->describe(); }

int run_listen(const EncoderOptions& o, Transports transports) {
  if (o.handshake_timeout_s <= 0 || o.handshake_timeout_s > 3600)
    throw Error("--handshake-timeout must be in (0, 3600] seconds");
  if (o.clients < 0) throw Error("--clients must be 0 (serve until signalled) or more");
  if (o.token.size() > kMaxTokenBytes)
    throw Error("--token is longer than " + std::to_string(kMaxTokenBytes) + " bytes");
  if (transports.empty()) throw Error("nothing to serve on: give --listen, --http or --publish");
  return run_listen(o, load_serve_source(o), nullptr, std::move(transports));
}

int run_listen(const EncoderOptions& o, ServeSource src, LiveInput* input, Transports transports) {
  if (src.pushed && !input) throw Error("--listen: a pushed source needs its live input");
  asio::io_context io;
  Hub hub(io, o, std::move(src), input);
  for (auto& t : transports) hub.add(*t);
  return hub.run();
}

}  // namespace fapstream
