// The NATS publisher (fapstream_nats): a Transport with one Link of its own. The hub treats the
// link as a higher-mode viewer and writes it exactly what a TCP viewer would read; the link cuts
// that byte stream at frame headers and publishes (layout: protocol/nats_wire.hpp).
//
// Threads: everything here runs on the hub's io_context thread except the library callbacks
// (disconnected / reconnected / closed / async errors), which only post a handler there. The
// callbacks reach the io_context through a Gate that is switched off under its mutex before the
// connection is closed, and freed only after nats_CloseAndWait has joined the library's threads.
#include <nats/nats.h>

#include <chrono>
#include <cstdio>
#include <cstring>
#include <functional>
#include <limits>
#include <memory>
#include <mutex>
#include <random>
#include <string>
#include <vector>

#include <asio.hpp>

#include "fapstream/common/error.hpp"
#include "fapstream/encoder/nats.hpp"
#include "fapstream/protocol/crc32.hpp"
#include "fapstream/protocol/messages.hpp"
#include "fapstream/protocol/nats_wire.hpp"
#include "fapstream/protocol/session.hpp"

namespace fapstream {

namespace {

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

std::uint32_t read_u32(const std::uint8_t* p) {
  return static_cast<std::uint32_t>(p[0]) | static_cast<std::uint32_t>(p[1]) << 8 |
         static_cast<std::uint32_t>(p[2]) << 16 | static_cast<std::uint32_t>(p[3]) << 24;
}

// A random session id: a restarted encoder must never reuse its predecessor's, or subscribers
// would splice two sessions' frames together.
std::uint32_t new_session_id() {
  std::random_device rd;
  const auto t =
      static_cast<std::uint64_t>(std::chrono::steady_clock::now().time_since_epoch().count());
  std::uint32_t id = rd() ^ static_cast<std::uint32_t>(t ^ (t >> 32));
  return id == 0 ? 1 : id;
}

// The library's threads reach the io_context only through this.
struct Gate {
  std::mutex m;
  asio::io_context* io = nullptr;
  std::function<void()> on_reconnected;  // runs on the io thread
  bool quiet = false;
  std::string name;

  void post(std::function<void()> f) {
    std::lock_guard lock(m);
    if (io) asio::post(*io, std::move(f));
  }
};

void on_disconnected(natsConnection*, void* closure) {
  auto* g = static_cast<Gate*>(closure);
  g->post([g] {
    if (!g->quiet)
      std::fprintf(stderr,
                   "encoder: --publish %s: disconnected from NATS; reconnecting (frames "
                   "until then are dropped)\n",
                   g->name.c_str());
  });
}

void on_reconnected(natsConnection*, void* closure) {
  auto* g = static_cast<Gate*>(closure);
  g->post([g] {
    if (!g->quiet) std::fprintf(stderr, "encoder: --publish %s: reconnected\n", g->name.c_str());
    if (g->on_reconnected) g->on_reconnected();
  });
}

void on_async_error(natsConnection*, natsSubscription*, natsStatus err, void* closure) {
  auto* g = static_cast<Gate*>(closure);
  g->post([g, err] {
    if (!g->quiet)
      std::fprintf(stderr, "encoder: --publish %s: NATS error: %s\n", g->name.c_str(),
                   natsStatus_GetText(err));
  });
}

// The connection, the JetStream context and what the current session has published. Owned by
// the transport; the link points at it (the transport outlives the hub's links).
class Publisher {
 public:
  explicit Publisher(const EncoderOptions& o)
      : o_(o),
        urls_(parse_nats_urls(o.publish, "--publish")),
        subject_(o.subject),
        stream_(nats_stream_name(o.subject)) {
    check_nats_subject(subject_, "--subject");
    gate_.quiet = o.quiet;
    gate_.name = o.publish + " " + subject_;
  }

  ~Publisher() { close(); }

  void connect(asio::io_context& io) {
    {
      std::lock_guard lock(gate_.m);
      gate_.io = &io;
    }
    gate_.on_reconnected = [this] { on_reconnect(); };
    natsOptions* opts = nullptr;
    check(natsOptions_Create(&opts), "options");
    std::vector<const char*> servers;
    for (const auto& u : urls_) servers.push_back(u.c_str());
    natsStatus s = natsOptions_SetServers(opts, servers.data(), static_cast<int>(servers.size()));
    const std::string name = "fapstream encoder " + subject_;
    if (s == NATS_OK) s = natsOptions_SetName(opts, name.c_str());
    if (s == NATS_OK) s = natsOptions_SetTimeout(opts, 5000);
    // Forever: a broadcast outlives server restarts; 250 ms keeps the gap short.
    if (s == NATS_OK) s = natsOptions_SetMaxReconnect(opts, -1);
    if (s == NATS_OK) s = natsOptions_SetReconnectWait(opts, 250);
    // Frames are live: one sent late is worse than one lost, so we do not publish while
    // disconnected, and the library's reconnect buffer only holds the few that race the drop.
    if (s == NATS_OK) s = natsOptions_SetReconnectBufSize(opts, 64 * 1024);
    // One small message per frame: write it now instead of waiting for the flusher.
    if (s == NATS_OK) s = natsOptions_SetSendAsap(opts, true);
    if (s == NATS_OK) s = natsOptions_SetDisconnectedCB(opts, on_disconnected, &gate_);
    if (s == NATS_OK) s = natsOptions_SetReconnectedCB(opts, on_reconnected, &gate_);
    if (s == NATS_OK) s = natsOptions_SetErrorHandler(opts, on_async_error, &gate_);
    if (s == NATS_OK) s = natsConnection_Connect(&nc_, opts);
    natsOptions_Destroy(opts);
    if (s != NATS_OK)
      throw Error("--publish " + o_.publish + ": cannot connect to NATS: " + status_text(s));
    check(natsConnection_JetStream(&js_, nc_, nullptr), "JetStream context");
    create_stream(6);
    const std::int64_t max_payload = natsConnection_GetMaxPayload(nc_);
    if (max_payload < static_cast<std::int64_t>(kMinNatsChunkBytes + kNatsChunkOverhead))
      throw Error("--publish " + o_.publish + ": the server's max_payload (" +
                  std::to_string(max_payload) + " B) is too small for preamble chunks");
    chunk_bytes_ = static_cast<std::uint32_t>(
        std::min<std::int64_t>(max_payload - kNatsChunkOverhead, kMaxNatsChunkBytes));
    if (!o_.quiet)
      std::fprintf(stderr, "publishing on nats %s subject %s (stream %s, chunks of %u B)\n",
                   o_.publish.c_str(), subject_.c_str(), stream_.c_str(), chunk_bytes_);
  }

  void detach() {
    std::lock_guard lock(gate_.m);
    gate_.io = nullptr;
  }

  // Switches the callbacks off, flushes what is queued, closes, and joins the library threads.
  void close() {
    detach();
    if (nc_) {
      natsConnection_FlushTimeout(nc_, 1000);
      natsConnection_Close(nc_);
    }
    if (js_) jsCtx_Destroy(js_);
    js_ = nullptr;
    if (nc_) natsConnection_Destroy(nc_);
    if (nc_) nats_CloseAndWait(2000);
    nc_ = nullptr;
  }

  // Bytes the hub wrote to the link: whole frames, cut at their headers.
  void on_bytes(std::span<const std::uint8_t> bytes) {
    pending_.insert(pending_.end(), bytes.begin(), bytes.end());
    std::size_t pos = 0;
    while (pending_.size() - pos >= kFrameHeaderSize) {
      const std::uint8_t* h = pending_.data() + pos;
      const std::size_t len = read_u32(h + 1);
      if (pending_.size() - pos - kFrameHeaderSize < len) break;
      on_message(static_cast<MsgType>(h[0]),
                 std::span<const std::uint8_t>(h, kFrameHeaderSize + len));
      pos += kFrameHeaderSize + len;
    }
    pending_.erase(pending_.begin(), pending_.begin() + static_cast<std::ptrdiff_t>(pos));
  }

  void flush() {
    if (nc_) natsConnection_FlushTimeout(nc_, 1000);
  }

  std::string summary() const {
    return "nats " + subject_ + ": " + std::to_string(published_) + " messages published, " +
           std::to_string(dropped_) + " dropped while disconnected, " + std::to_string(sessions_) +
           " sessions";
  }

  const std::string& subject() const { return subject_; }
  bool connected_once() const { return chunk_bytes_ > 0; }

 private:
  void check(natsStatus s, const char* what) {
    if (s != NATS_OK) throw Error("--publish " + o_.publish + ": " + what + ": " + status_text(s));
  }

  // `attempts` > 1 only at start: on a reconnect this runs on the io thread, which must not
  // stall other clients for long.
  void create_stream(int attempts) {
    const std::string session = nats_session_subject(subject_);
    const std::string preamble = nats_preamble_wildcard(subject_);
    const char* subjects[] = {session.c_str(), preamble.c_str()};
    jsStreamConfig cfg;
    jsStreamConfig_Init(&cfg);
    cfg.Name = stream_.c_str();
    cfg.Subjects = subjects;
    cfg.SubjectsLen = 2;
    // The latest manifest and chunk per subject is all a joiner needs.
    cfg.MaxMsgsPerSubject = 1;
    // Memory: the encoder republishes the session after every (re)connect, so storing it on
    // disk would only keep a dead encoder's session alive across server restarts.
    cfg.Storage = js_MemoryStorage;
    cfg.Replicas = 1;
    natsStatus s = NATS_OK;
    jsErrCode jerr = static_cast<jsErrCode>(0);
    // A cluster that has just formed (or a loaded one) may not answer the first request within
    // the context's 5 s, or say its JetStream is not available yet: retry a bounded number of
    // times (6 at start: at most ~30 s). No responders means no JetStream at all: fail at once.
    for (int attempt = 1;; ++attempt) {
      jsStreamInfo* si = nullptr;
      jerr = static_cast<jsErrCode>(0);
      s = js_AddStream(&si, js_, &cfg, nullptr, &jerr);
      if (s != NATS_OK && jerr == JSStreamNameExistErr)
        s = js_UpdateStream(&si, js_, &cfg, nullptr, &jerr);
      if (si) jsStreamInfo_Destroy(si);
      const bool transient = s == NATS_TIMEOUT || jerr == JSClusterNotAvailErr;
      if (s == NATS_OK || !transient || attempt >= attempts) break;
      if (!o_.quiet)
        std::fprintf(stderr, "encoder: --publish %s: JetStream not ready (%s), retrying (%d/%d)\n",
                     o_.publish.c_str(), status_text(s).c_str(), attempt, attempts - 1);
      if (jerr == JSClusterNotAvailErr) nats_Sleep(1000);  // answered at once: pace the retries
    }
    if (s == NATS_OK) return;
    std::string why = status_text(s);
    if (jerr == JSNotEnabledErr || jerr == JSNotEnabledForAccountErr || s == NATS_NO_RESPONDERS ||
        s == NATS_TIMEOUT)
      why += "; the server needs JetStream (nats-server -js) for the session and preamble";
    else if (jerr != 0)
      why += " (JetStream error " + std::to_string(static_cast<int>(jerr)) + ")";
    throw Error("--publish " + o_.publish + ": cannot create the JetStream stream " + stream_ +
                " for subject " + subject_ + ".session / .preamble.*: " + why);
  }

  void on_message(MsgType type, std::span<const std::uint8_t> framed) {
    switch (type) {
      case MsgType::kSessionInfo:
        // A new hub session on this link: a new id, so subscribers never mix two.
        session_ = new_session_id();
        seq_ = 0;
        ++sessions_;
        session_info_.assign(framed.begin(), framed.end());
        preamble_.clear();
        stored_ = false;
        return;
      case MsgType::kModel:
      case MsgType::kFdps:
        preamble_.insert(preamble_.end(), framed.begin(), framed.end());
        return;
      case MsgType::kFat:
        preamble_.insert(preamble_.end(), framed.begin(), framed.end());
        store_session();  // the higher-mode preamble ends with the Fat
        return;
      case MsgType::kFapFrame: {
        if (!stored_) store_session();  // (a lower-mode answer has no preamble)
        const bool intra = framed.size() > kFrameHeaderSize + 12 &&
                           (framed[kFrameHeaderSize + 12] & kFrameFlagIntra) != 0;
        publish_frame(framed, intra);
        return;
      }
      case MsgType::kEndOfStream:
      case MsgType::kError:
        if (type == MsgType::kError && !o_.quiet && session_info_.empty())
          std::fprintf(stderr, "encoder: --publish: the hub refused the NATS link\n");
        publish_frame(framed, false);
        flush();
        return;
      case MsgType::kHello:
        return;
    }
  }

  void publish_frame(std::span<const std::uint8_t> framed, bool intra) {
    const std::vector<std::uint8_t> msg = encode_nats_frame({session_, seq_++, intra}, framed);
    if (natsConnection_Status(nc_) != NATS_CONN_STATUS_CONNECTED) {
      ++dropped_;
      return;
    }
    const natsStatus s =
        natsConnection_Publish(nc_, subject_.c_str(), msg.data(), static_cast<int>(msg.size()));
    if (s == NATS_OK)
      ++published_;
    else
      ++dropped_;
  }

  // Chunks first, the manifest last, each stored (acknowledged) before the next: a joiner that
  // sees the manifest finds every chunk it names.
  void store_session() {
    if (session_info_.empty()) return;
    NatsManifest m;
    m.session = session_;
    m.chunk_bytes = chunk_bytes_;
    m.preamble_bytes = preamble_.size();
    m.chunks = static_cast<std::uint32_t>((preamble_.size() + chunk_bytes_ - 1) / chunk_bytes_);
    m.preamble_crc = crc32_of(preamble_);
    m.session_info = session_info_;
    std::string error;
    for (std::uint32_t k = 0; k < m.chunks && error.empty(); ++k) {
      const std::size_t begin = std::size_t{k} * chunk_bytes_;
      const std::size_t n = std::min<std::size_t>(chunk_bytes_, preamble_.size() - begin);
      const auto chunk = encode_nats_chunk(
          session_, k, std::span<const std::uint8_t>(preamble_).subspan(begin, n));
      error = js_store(nats_preamble_subject(subject_, k), chunk);
    }
    if (error.empty()) error = js_store(nats_session_subject(subject_), encode_nats_manifest(m));
    stored_ = error.empty();
    if (!stored_) {
      // Not fatal: the next reconnect stores it again; until then joiners cannot enter.
      if (!o_.quiet)
        std::fprintf(stderr, "encoder: --publish %s: cannot store the session: %s\n",
                     subject_.c_str(), error.c_str());
      return;
    }
    if (!o_.quiet)
      std::fprintf(stderr,
                   "encoder: --publish %s: session %08x stored (SessionInfo + %zu preamble bytes "
                   "in %u chunks)\n",
                   subject_.c_str(), session_, preamble_.size(), m.chunks);
  }

  std::string js_store(const std::string& subject, const std::vector<std::uint8_t>& data) {
    jsPubAck* ack = nullptr;
    jsErrCode jerr = static_cast<jsErrCode>(0);
    const natsStatus s = js_Publish(&ack, js_, subject.c_str(), data.data(),
                                    static_cast<int>(data.size()), nullptr, &jerr);
    if (ack) jsPubAck_Destroy(ack);
    if (s == NATS_OK) return "";
    return subject + ": " + status_text(s) +
           (jerr != 0 ? " (JetStream error " + std::to_string(static_cast<int>(jerr)) + ")" : "");
  }

  void on_reconnect() {
    // The server (or the node we reached) may have lost the stored session: store it again.
    if (!session_info_.empty()) {
      try {
        create_stream(1);
      } catch (const Error& e) {
        if (!o_.quiet) std::fprintf(stderr, "encoder: %s\n", e.what());
      }
      store_session();
    }
  }

  const EncoderOptions& o_;
  std::vector<std::string> urls_;
  std::string subject_, stream_;
  Gate gate_;
  natsConnection* nc_ = nullptr;
  jsCtx* js_ = nullptr;
  std::uint32_t chunk_bytes_ = 0;
  std::vector<std::uint8_t> pending_;
  std::uint32_t session_ = 0, seq_ = 0;
  std::vector<std::uint8_t> session_info_, preamble_;
  bool stored_ = false;
  std::uint64_t published_ = 0, dropped_ = 0, sessions_ = 0;
};

// The hub's viewer: reads return one Hello, then block until the link closes.
class NatsLink final : public Link {
 public:
  NatsLink(asio::io_context& io, std::shared_ptr<Publisher> pub, const EncoderOptions& o)
      : pub_(std::move(pub)), wait_(io), o_(o) {
    wait_.expires_at(asio::steady_timer::time_point::max());
  }
  ~NatsLink() override { pub_->flush(); }

  std::string peer() const override { return "nats " + pub_->subject(); }

  asio::awaitable<std::size_t> read_some(std::span<std::uint8_t> buf,
                                         std::error_code& ec) override {
    if (!hello_sent_) {
      if (hello_.empty())
        hello_ = frame_message(
            MsgType::kHello, encode_hello(Hello{kProtocolVersion, ClientMode::kHigher, o_.token}));
      const std::size_t n = std::min(buf.size(), hello_.size() - hello_pos_);
      std::memcpy(buf.data(), hello_.data() + hello_pos_, n);
      hello_pos_ += n;
      hello_sent_ = hello_pos_ == hello_.size();
      ec = {};
      co_return n;
    }
    // Nothing more to say: wait until shutdown_send() or close() cancels the timer.
    if (!closed_ && !shut_) {
      std::error_code wait_ec;
      co_await wait_.async_wait(asio::redirect_error(asio::use_awaitable, wait_ec));
    }
    ec = closed_ ? std::error_code(asio::error::operation_aborted) : asio::error::eof;
    co_return 0;
  }

  asio::awaitable<void> write(std::span<const std::uint8_t> messages,
                              std::error_code& ec) override {
    if (closed_) {
      ec = asio::error::operation_aborted;
      co_return;
    }
    ec = {};
    pub_->on_bytes(messages);
    co_return;
  }
  // Publishing never waits on a viewer (the library buffers): always all of it.
  std::size_t try_write(std::span<const std::uint8_t> messages) override {
    if (closed_) return 0;
    pub_->on_bytes(messages);
    return messages.size();
  }

  void shutdown_send() override {
    // Our last message is published; the "peer" reads nothing, so end at once (EOF).
    pub_->flush();
    shut_ = true;
    wait_.cancel();
  }

  void close() override {
    closed_ = true;
    wait_.cancel();
  }

 private:
  std::shared_ptr<Publisher> pub_;  // shared: the hub may free its links after the transport
  asio::steady_timer wait_;
  const EncoderOptions& o_;
  Bytes hello_;
  std::size_t hello_pos_ = 0;
  bool hello_sent_ = false, shut_ = false, closed_ = false;
};

class NatsTransport final : public Transport {
 public:
  explicit NatsTransport(const EncoderOptions& o) : o_(o), pub_(std::make_shared<Publisher>(o)) {}
  ~NatsTransport() override {
    if (!o_.quiet && pub_->connected_once())
      std::fprintf(stderr, "encoder: %s\n", pub_->summary().c_str());
  }

  void open(asio::io_context& io, Hub& hub) override {
    io_ = &io;
    hub_ = &hub;
    pub_->connect(io);
  }
  void accept() override {
    if (accepted_) return;
    accepted_ = true;
    hub_->adopt(std::make_unique<NatsLink>(*io_, pub_, o_));
  }
  // The hub is shutting down: its io_context may be gone before the last link, so the
  // library's callbacks stop reaching it now (publishing the links' last messages still works).
  void stop() override { pub_->detach(); }

 private:
  const EncoderOptions& o_;
  std::shared_ptr<Publisher> pub_;
  asio::io_context* io_ = nullptr;
  Hub* hub_ = nullptr;
  bool accepted_ = false;
};

}  // namespace

std::unique_ptr<Transport> make_nats_transport(const EncoderOptions& o) {
  return std::make_unique<NatsTransport>(o);
}

}  // namespace fapstream
