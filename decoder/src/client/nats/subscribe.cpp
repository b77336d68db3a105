// `decoder --subscribe` (subscribe.hpp). One io_context thread does all the work; the nats.c
// callbacks (messages, disconnect/reconnect, async errors) run on the library's threads and
// only copy the message, destroy it and post a handler. An atomic count of posted-but-not-yet-
// handled messages bounds that queue (--max-pending): past it the callback drops the message
// and reports a slow consumer, as the library would with its own pending limit.
#include <nats/nats.h>

#include <atomic>
#include <chrono>
#include <csignal>
#include <cstdio>
#include <functional>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <vector>

#include <asio.hpp>

#include "fapstream/common/error.hpp"
#include "fapstream/decoder/receiver.hpp"
#include "fapstream/decoder/subscribe.hpp"
#include "fapstream/protocol/crc32.hpp"
#include "fapstream/protocol/nats_wire.hpp"
#include "fapstream/protocol/session.hpp"

namespace fapstream {

namespace {

using Clock = std::chrono::steady_clock;

// The library's last error text for this thread ("(conn.c:2088): No server available..."),
// without its source location, or the status's generic text.
std::string status_text(natsStatus s) {
  std::string last = nats_GetLastError(nullptr) ? nats_GetLastError(nullptr) : "";
  if (!last.empty() && last.front() == '(') {
    const auto close = last.find("): ");
    if (close != std::string::npos) last = last.substr(close + 3);
  }
  return last.empty() ? std::string(natsStatus_GetText(s)) : last;
}

// What the library threads may touch. Switched off (io = nullptr) before the connection is
// closed; freed only after nats_CloseAndWait has joined those threads.
struct Gate {
  std::mutex m;
  asio::io_context* io = nullptr;
  std::atomic<int> in_flight{0};      // frame messages posted, not yet handled
  std::atomic<bool> overflow{false};  // dropped one since the io thread last looked
  int max_in_flight = 256;
  std::function<void(std::vector<std::uint8_t>)> on_frame, on_manifest;
  std::function<void(natsStatus)> on_error;
  std::function<void(bool)> on_connection;  // true = reconnected, false = disconnected

  void post(std::function<void()> f) {
    std::lock_guard lock(m);
    if (io) asio::post(*io, std::move(f));
  }
};

std::vector<std::uint8_t> take(natsMsg* msg) {
  const auto* d = reinterpret_cast<const std::uint8_t*>(natsMsg_GetData(msg));
  std::vector<std::uint8_t> v(d, d + natsMsg_GetDataLength(msg));
  natsMsg_Destroy(msg);
  return v;
}

void frame_cb(natsConnection*, natsSubscription*, natsMsg* msg, void* closure) {
  auto* g = static_cast<Gate*>(closure);
  if (g->in_flight.load() >= g->max_in_flight) {
    natsMsg_Destroy(msg);
    if (!g->overflow.exchange(true)) g->post([g] { g->on_error(NATS_SLOW_CONSUMER); });
    return;
  }
  ++g->in_flight;
  auto data = std::make_shared<std::vector<std::uint8_t>>(take(msg));
  g->post([g, data] {
    --g->in_flight;
    g->on_frame(std::move(*data));
  });
}

void manifest_cb(natsConnection*, natsSubscription*, natsMsg* msg, void* closure) {
  auto* g = static_cast<Gate*>(closure);
  auto data = std::make_shared<std::vector<std::uint8_t>>(take(msg));
  g->post([g, data] { g->on_manifest(std::move(*data)); });
}

void error_cb(natsConnection*, natsSubscription*, natsStatus err, void* closure) {
  auto* g = static_cast<Gate*>(closure);
  g->post([g, err] { g->on_error(err); });
}
void disconnected_cb(natsConnection*, void* closure) {
  auto* g = static_cast<Gate*>(closure);
  g->post([g] { g->on_connection(false); });
}
void reconnected_cb(natsConnection*, void* closure) {
  auto* g = static_cast<Gate*>(closure);
  g->post([g] { g->on_connection(true); });
}

class Subscriber {
 public:
  explicit Subscriber(const DecoderOptions& o)
      : o_(o),
        urls_(parse_nats_urls(o.subscribe, "--subscribe")),
        where_("--subscribe " + o.subscribe + " " + o.subject),
        rx_(o, where_),
        idle_(io_),
        retry_(io_),
        signals_(io_, SIGINT, SIGTERM) {
    if (o.subject.empty()) throw Error("--subscribe needs --subject NAME");
    check_nats_subject(o.subject, "--subject");
    if (o.max_pending < 1) throw Error("--max-pending must be at least 1");
    rx_.stats().transport = "nats";
    gate_.max_in_flight = o.max_pending;
    gate_.on_frame = [this](std::vector<std::uint8_t> d) { on_frame_message(d); };
    gate_.on_manifest = [this](std::vector<std::uint8_t> d) { on_manifest_message(d); };
    gate_.on_error = [this](natsStatus s) { on_async_error(s); };
    gate_.on_connection = [this](bool up) { on_connection(up); };
  }

  ~Subscriber() { close(); }

  int run() {
    const auto t0 = Clock::now();
    connect();
    signals_.async_wait([this](const std::error_code& ec, int) {
      if (!ec) stop("");
    });
    asio::post(io_, [this] { fetch_manifest(); });
    arm_idle();
    io_.run();
    close();
    if (sc_) rx_.account(*sc_);
    rx_.finish(std::chrono::duration<double>(Clock::now() - t0).count());
    if (!error_.empty()) throw Error(error_);
    if (!o_.quiet) rx_.print_summary();
    return 0;
  }

 private:
  void connect() {
    {
      std::lock_guard lock(gate_.m);
      gate_.io = &io_;
    }
    natsOptions* opts = nullptr;
    natsStatus s = natsOptions_Create(&opts);
    std::vector<const char*> servers;
    for (const auto& u : urls_) servers.push_back(u.c_str());
    const std::string name = "fapstream decoder " + o_.subject;
    if (s == NATS_OK)
      s = natsOptions_SetServers(opts, servers.data(), static_cast<int>(servers.size()));
    if (s == NATS_OK) s = natsOptions_SetName(opts, name.c_str());
    if (s == NATS_OK) s = natsOptions_SetTimeout(opts, 5000);
    if (s == NATS_OK) s = natsOptions_SetMaxReconnect(opts, -1);
    if (s == NATS_OK) s = natsOptions_SetReconnectWait(opts, 250);
    if (s == NATS_OK) s = natsOptions_SetErrorHandler(opts, error_cb, &gate_);
    if (s == NATS_OK) s = natsOptions_SetDisconnectedCB(opts, disconnected_cb, &gate_);
    if (s == NATS_OK) s = natsOptions_SetReconnectedCB(opts, reconnected_cb, &gate_);
    if (s == NATS_OK) s = natsConnection_Connect(&nc_, opts);
    if (opts) natsOptions_Destroy(opts);
    if (s != NATS_OK) throw Error(where_ + ": cannot connect to NATS: " + status_text(s));
    s = natsConnection_JetStream(&js_, nc_, nullptr);
    if (s == NATS_OK)
      s = natsConnection_Subscribe(&frames_, nc_, o_.subject.c_str(), frame_cb, &gate_);
    const std::string session_subject = nats_session_subject(o_.subject);
    if (s == NATS_OK)
      s = natsConnection_Subscribe(&manifests_, nc_, session_subject.c_str(), manifest_cb, &gate_);
    if (s != NATS_OK) throw Error(where_ + ": cannot subscribe: " + status_text(s));
  }

  // Drains the subscriptions (messages already on their way are still handed to the
  // callbacks, which now post nowhere and destroy them), closes, joins the library threads.
  void close() {
    if (!nc_) return;
    for (natsSubscription* sub : {frames_, manifests_}) {
      if (!sub) continue;
      if (natsSubscription_Drain(sub) == NATS_OK)
        natsSubscription_WaitForDrainCompletion(sub, 1000);
    }
    {
      std::lock_guard lock(gate_.m);
      gate_.io = nullptr;
    }
    natsConnection_Close(nc_);
    for (natsSubscription* sub : {frames_, manifests_})
      if (sub) natsSubscription_Destroy(sub);
    frames_ = manifests_ = nullptr;
    if (js_) jsCtx_Destroy(js_);
    js_ = nullptr;
    natsConnection_Destroy(nc_);
    nc_ = nullptr;
    nats_CloseAndWait(2000);
  }

  void stop(std::string error) {
    if (error_.empty()) error_ = std::move(error);
    io_.stop();
  }

  void arm_idle() {
    idle_.expires_after(std::chrono::duration_cast<Clock::duration>(
        std::chrono::duration<double>(kSubscribeIdleTimeoutSeconds)));
    idle_.async_wait([this](const std::error_code& ec) {
      if (ec) return;
      stop(where_ + ": no frame for " +
           std::to_string(static_cast<int>(kSubscribeIdleTimeoutSeconds)) + " s after " +
           std::to_string(rx_.stats().frames) + " frames" +
           (manifest_ ? "" : " (no session stored: is the encoder publishing on this subject?)"));
    });
  }

  // Latest message stored on `subject` in the face's stream; nullopt when there is none yet.
  std::optional<std::vector<std::uint8_t>> last_stored(const std::string& subject,
                                                       std::string& why) {
    natsMsg* msg = nullptr;
    jsErrCode jerr = static_cast<jsErrCode>(0);
    const std::string stream = nats_stream_name(o_.subject);
    const natsStatus s = js_GetLastMsg(&msg, js_, stream.c_str(), subject.c_str(), nullptr, &jerr);
    if (s != NATS_OK) {
      why = subject + ": " + status_text(s);
      if (msg) natsMsg_Destroy(msg);
      return std::nullopt;
    }
    return take(msg);
  }

  void fetch_manifest() {
    last_fetch_ = Clock::now();
    std::string why;
    auto data = last_stored(nats_session_subject(o_.subject), why);
    if (!data) {
      // The encoder may not have started yet: the NAME.session subscription tells us when it
      // stores one; poll slowly as well in case that notice was lost in a reconnect.
      if (!o_.quiet && !said_waiting_)
        std::fprintf(stderr, "decoder: %s: no session stored yet (%s); waiting\n", where_.c_str(),
                     why.c_str());
      said_waiting_ = true;
      retry_after(1.0);
      return;
    }
    on_manifest_message(*data);
  }

  void retry_after(double s) {
    retry_.expires_after(
        std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(s)));
    retry_.async_wait([this](const std::error_code& ec) {
      if (!ec) fetch_manifest();
    });
  }

  void on_manifest_message(const std::vector<std::uint8_t>& data) {
    std::string why;
    auto m = decode_nats_manifest(data, why);
    if (!m) {
      ++rx_.stats().garbage_messages;
      if (!o_.quiet)
        std::fprintf(stderr, "decoder: %s: bad manifest dropped: %s\n", where_.c_str(),
                     why.c_str());
      return;
    }
    if (manifest_ && m->session == manifest_->session) return;
    enter_session(*m);
  }

  void enter_session(const NatsManifest& m) {
    std::vector<std::uint8_t> preamble;
    if (!o_.lower && m.chunks > 0) {
      preamble.reserve(static_cast<std::size_t>(m.preamble_bytes));
      for (std::uint32_t k = 0; k < m.chunks; ++k) {
        std::string why;
        auto data = last_stored(nats_preamble_subject(o_.subject, k), why);
        std::optional<std::span<const std::uint8_t>> bytes;
        if (data) bytes = decode_nats_chunk(*data, m, k, why);
        if (!bytes) {
          // A newer session overwrote the chunks while we read them: fetch its manifest.
          if (!o_.quiet)
            std::fprintf(stderr, "decoder: %s: preamble chunk %u of session %08x: %s; retrying\n",
                         where_.c_str(), k, m.session, why.c_str());
          retry_after(0.2);
          return;
        }
        preamble.insert(preamble.end(), bytes->begin(), bytes->end());
      }
      if (crc32_of(preamble) != m.preamble_crc) {
        if (!o_.quiet)
          std::fprintf(stderr, "decoder: %s: preamble CRC mismatch; retrying\n", where_.c_str());
        retry_after(0.2);
        return;
      }
    }
    auto sc = std::make_unique<StreamClient>(
        Hello{kProtocolVersion, o_.lower ? ClientMode::kLower : ClientMode::kHigher, o_.token},
        where_);
    bool ok = sc->feed(m.session_info);
    if (ok && !o_.lower) ok = sc->feed(preamble);
    if (!ok || sc->state() != StreamClient::State::kStreaming) {
      ++rx_.stats().garbage_messages;
      if (!o_.quiet)
        std::fprintf(stderr,
                     "decoder: %s: session %08x does not decode (%s); waiting for another\n",
                     where_.c_str(), m.session, sc->error().c_str());
      return;
    }
    if (!rx_.model_compatible(*sc)) {
      stop(where_ + ": the new session's model has " +
           std::to_string(sc->model()->mesh.vertex_count()) +
           " vertices, not those of the model playing; restart the decoder for another face");
      return;
    }
    if (sc_) rx_.account(*sc_);
    sc_ = std::move(sc);
    manifest_ = m;
    preamble_ = std::move(preamble);
    last_seq_.reset();
    need_intra_ = true;
    announced_ = false;
    ++rx_.stats().sessions;
    rx_.note_session(*sc_->session_info());
    if (!o_.quiet)
      std::fprintf(stderr,
                   "decoder: %s: session %08x (%s mode, %llu preamble bytes fetched); waiting "
                   "for an intra frame\n",
                   where_.c_str(), m.session, o_.lower ? "lower" : "higher",
                   static_cast<unsigned long long>(preamble_.size()));
  }

  // A StreamClient that has failed on a frame (one that passed the envelope checks but does
  // not decode) is rebuilt from the stored session, and play resumes at the next intra frame.
  void rebuild_client() {
    auto sc = std::make_unique<StreamClient>(
        Hello{kProtocolVersion, o_.lower ? ClientMode::kLower : ClientMode::kHigher, o_.token},
        where_);
    sc->feed(manifest_->session_info);
    if (!o_.lower) sc->feed(preamble_);
    if (sc_) rx_.account(*sc_);
    sc_ = std::move(sc);
    need_intra_ = true;
  }

  void on_frame_message(const std::vector<std::uint8_t>& data) {
    if (gate_.overflow.load() && gate_.in_flight.load() == 0) gate_.overflow = false;
    NatsFrameEnvelope env;
    std::span<const std::uint8_t> framed;
    std::string why;
    if (!decode_nats_frame(data, env, framed, why)) {
      if (rx_.stats().garbage_messages++ == 0 && !o_.quiet)
        std::fprintf(stderr,
                     "decoder: %s: dropped a message that is no fapstream frame (%s); "
                     "counting the rest\n",
                     where_.c_str(), why.c_str());
      return;
    }
    if (!manifest_ || env.session != manifest_->session) {
      ++rx_.stats().foreign_messages;
      // An intra frame of an unknown session: maybe the encoder restarted and we missed its
      // manifest notice. Look at the stored manifest, at most twice a second (anyone can
      // publish such frames).
      if (env.intra && Clock::now() - last_fetch_ > std::chrono::milliseconds(500))
        fetch_manifest();
      return;
    }
    if (last_seq_ && env.seq <= *last_seq_) {
      ++rx_.stats().foreign_messages;  // a replay or a duplicate: not the encoder's next message
      return;
    }
    if (last_seq_ && env.seq > *last_seq_ + 1) {
      rx_.stats().messages_lost += env.seq - *last_seq_ - 1;
      need_intra_ = true;
    }
    last_seq_ = env.seq;
    arm_idle();
    const auto type = static_cast<MsgType>(framed[0]);
    if (type == MsgType::kEndOfStream) {
      if (!o_.quiet) std::fprintf(stderr, "decoder: %s: end of stream\n", where_.c_str());
      stop("");
      return;
    }
    if (type == MsgType::kError) {
      // Feeding it reports the encoder's reason; the encoder may come back as a new session.
      sc_->feed(framed);
      const auto& se = sc_->server_error();
      if (!o_.quiet)
        std::fprintf(stderr, "decoder: %s: encoder sent Error: %s; waiting for a new session\n",
                     where_.c_str(), se ? se->text.c_str() : sc_->error().c_str());
      rebuild_client();
      return;
    }
    if (need_intra_ && !env.intra) {
      ++rx_.stats().frames_waiting_intra;
      return;
    }
    need_intra_ = false;
    const bool ok = sc_->feed(framed);
    DecodedFrame f;
    while (sc_->pop_frame(f)) {
      if (!announced_) {
        announced_ = true;
        if (!o_.quiet)
          std::fprintf(stderr, "decoder: %s: session %08x: first frame %u\n", where_.c_str(),
                       manifest_->session, f.index);
      }
      if (!rx_.on_frame(*sc_, f)) {
        stop("");
        return;
      }
    }
    if (!ok) {
      ++rx_.stats().garbage_messages;
      if (!o_.quiet)
        std::fprintf(stderr, "decoder: %s: dropped a frame that does not decode (%s)\n",
                     where_.c_str(), sc_->error().c_str());
      rebuild_client();
    }
  }

  void on_async_error(natsStatus s) {
    if (s == NATS_SLOW_CONSUMER) {
      ++rx_.stats().slow_consumer;
      need_intra_ = true;
      if (!o_.quiet)
        std::fprintf(stderr,
                     "decoder: %s: slow consumer: more than %d messages waiting; dropping "
                     "them and catching up at the next intra frame\n",
                     where_.c_str(), o_.max_pending);
      return;
    }
    if (!o_.quiet)
      std::fprintf(stderr, "decoder: %s: NATS error: %s\n", where_.c_str(), natsStatus_GetText(s));
  }

  void on_connection(bool up) {
    if (up) {
      ++rx_.stats().nats_reconnects;
      // The encoder may have restarted while we were away.
      fetch_manifest();
    }
    if (!o_.quiet)
      std::fprintf(stderr, "decoder: %s: %s\n", where_.c_str(),
                   up ? "reconnected to NATS" : "disconnected from NATS; reconnecting");
  }

  const DecoderOptions& o_;
  std::vector<std::string> urls_;
  std::string where_;
  asio::io_context io_;
  StreamReceiver rx_;
  asio::steady_timer idle_, retry_;
  asio::signal_set signals_;
  Gate gate_;
  natsConnection* nc_ = nullptr;
  jsCtx* js_ = nullptr;
  natsSubscription *frames_ = nullptr, *manifests_ = nullptr;
  std::optional<NatsManifest> manifest_;
  std::vector<std::uint8_t> preamble_;
  std::unique_ptr<StreamClient> sc_;
  std::optional<std::uint32_t> last_seq_;
  bool need_intra_ = true, said_waiting_ = false, announced_ = false;
  Clock::time_point last_fetch_{};
  std::string error_;
};

}  // namespace

int run_subscribe(const DecoderOptions& o) {
  Subscriber s(o);
  return s.run();
}

}  // namespace fapstream
