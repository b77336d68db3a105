// `--http`: static files and the WebSocket endpoint over Asio. Every byte decision is in the
// socket-free websocket_codec.cpp; every stream decision is the hub's. This file only moves
// bytes, bounds the HTTP stage, and keeps control frames from interleaving with the hub's
// messages on the socket.
#include "fapstream/encoder/websocket.hpp"

#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <memory>
#include <optional>
#include <span>
#include <string>

#include <asio.hpp>

#include "fapstream/common/error.hpp"
#include "fapstream/common/files.hpp"
#include "fapstream/protocol/wire.hpp"
#include "websocket_codec.hpp"

#ifndef FAPSTREAM_BUILD_WEB_ROOT
#define FAPSTREAM_BUILD_WEB_ROOT ""
#endif

namespace fapstream {
namespace {

using asio::ip::tcp;
namespace fs = std::filesystem;

// The largest binary message a viewer may send: a whole framed Hello (the only message a
// viewer sends). More is a protocol violation, closed with 1009 before it is read.
constexpr std::uint64_t kMaxClientMessage = kFrameHeaderSize + kMaxHelloPayload;
// The largest file served: the page's files are a few MB (three.module.js ~1.2 MB).
constexpr std::uintmax_t kMaxFileBytes = 64u << 20;

// Writes one buffer at a time on a socket shared by the hub's writer and our control frames
// (pong, close): Asio forbids two async_writes in flight on one socket.
class SerialWriter {
 public:
  explicit SerialWriter(tcp::socket& s) : socket_(s), idle_(s.get_executor()) {}
  asio::awaitable<void> write(std::span<const std::uint8_t> bytes, std::error_code& ec) {
    while (busy_) {
      idle_.expires_at(asio::steady_timer::time_point::max());
      std::error_code wait_ec;
      co_await idle_.async_wait(asio::redirect_error(asio::use_awaitable, wait_ec));
      if (!socket_.is_open()) {
        ec = asio::error::operation_aborted;
        co_return;
      }
    }
    busy_ = true;
    co_await asio::async_write(socket_, asio::buffer(bytes.data(), bytes.size()),
                               asio::redirect_error(asio::use_awaitable, ec));
    busy_ = false;
    idle_.cancel();
  }
  void wake() { idle_.cancel(); }

 private:
  tcp::socket& socket_;
  asio::steady_timer idle_;
  bool busy_ = false;
};

// One upgraded connection. Shared: the close frame of shutdown_send is written by a detached
// coroutine that may still run after the hub has dropped the link.
class WsConn : public std::enable_shared_from_this<WsConn> {
 public:
  WsConn(tcp::socket s, std::string peer, ws::Bytes early)
      : socket_(std::move(s)),
        writer_(socket_),
        peer_(std::move(peer)),
        reader_(kMaxClientMessage),
        early_(std::move(early)) {}

  const std::string& peer() const { return peer_; }

  asio::awaitable<std::size_t> read_some(std::span<std::uint8_t> buf, std::error_code& ec) {
    std::array<std::uint8_t, 4096> raw;
    while (data_.empty()) {
      if (ended_) {
        ec = end_ec_;
        co_return 0;
      }
      std::size_t n = 0;
      if (!early_.empty()) {
        // Bytes that came in behind the upgrade request, in the same read.
        n = std::min(early_.size(), raw.size());
        std::copy_n(early_.begin(), n, raw.begin());
        early_.erase(early_.begin(), early_.begin() + static_cast<std::ptrdiff_t>(n));
      } else {
        n = co_await socket_.async_read_some(asio::buffer(raw),
                                             asio::redirect_error(asio::use_awaitable, ec));
        if (ec) {
          co_return 0;
        }
      }
      std::vector<ws::ControlFrame> controls;
      if (!reader_.feed(std::span(raw.data(), n), data_, controls)) {
        // A broken frame: say why in a close frame, then end the link (the hub closes it).
        co_await send_close(reader_.close_code(), reader_.error());
        if (!quiet_)
          std::fprintf(stderr, "encoder: ws %s: %s\n", peer_.c_str(), reader_.error().c_str());
        finish(asio::error::connection_aborted);
        break;
      }
      for (const ws::ControlFrame& c : controls) {
        if (c.op == ws::Opcode::kPing) {
          ws::Bytes pong;
          ws::append_frame(pong, ws::Opcode::kPong, c.payload);
          std::error_code wec;
          co_await writer_.write(pong, wec);
        } else if (c.op == ws::Opcode::kClose) {
          // The viewer is leaving: echo its code (RFC 6455 section 5.5.1) and report EOF.
          co_await send_close(c.close_code == ws::kCloseNoStatus ? ws::kCloseNormal : c.close_code,
                              "");
          finish(asio::error::eof);
        }
      }
    }
    if (data_.empty()) {  // the reader failed with nothing valid before the violation
      ec = end_ec_;
      co_return 0;
    }
    const std::size_t n = std::min(buf.size(), data_.size());
    std::copy_n(data_.begin(), n, buf.begin());
    data_.erase(data_.begin(), data_.begin() + static_cast<std::ptrdiff_t>(n));
    co_return n;
  }

  asio::awaitable<void> write(std::span<const std::uint8_t> messages, std::error_code& ec) {
    if (close_sent_) {
      ec = asio::error::shut_down;
      co_return;
    }
    out_.clear();
    if (!ws::append_fapstream_messages(out_, messages)) {
      // The hub writes whole framed messages; anything else is a bug here, not the peer's.
      ec = asio::error::invalid_argument;
      co_return;
    }
    co_await writer_.write(out_, ec);
  }

  void shutdown_send() {
    // The close frame goes out behind whatever is being written; then the TCP half-close.
    asio::co_spawn(
        socket_.get_executor(),
        [self = shared_from_this()]() -> asio::awaitable<void> {
          co_await self->send_close(ws::kCloseNormal, "end of stream");
          std::error_code ec;
          if (self->socket_.is_open()) self->socket_.shutdown(tcp::socket::shutdown_send, ec);
        },
        asio::detached);
  }

  void close() {
    std::error_code ec;
    socket_.shutdown(tcp::socket::shutdown_both, ec);
    socket_.close(ec);
    writer_.wake();
  }

  void set_quiet(bool q) { quiet_ = q; }

 private:
  asio::awaitable<void> send_close(std::uint16_t code, const std::string& reason) {
    if (close_sent_) co_return;
    close_sent_ = true;
    ws::Bytes frame;
    ws::append_frame(frame, ws::Opcode::kClose, ws::close_payload(code, reason));
    std::error_code ec;
    co_await writer_.write(frame, ec);
  }
  void finish(std::error_code ec) {
    ended_ = true;
    end_ec_ = ec;
  }

  tcp::socket socket_;
  SerialWriter writer_;
  std::string peer_;
  ws::FrameReader reader_;
  ws::Bytes early_;
  ws::Bytes data_;  // payload bytes read, not yet returned (<= one 4 KiB read's worth)
  ws::Bytes out_;
  bool close_sent_ = false;
  bool ended_ = false;
  bool quiet_ = false;
  std::error_code end_ec_;
};

// The hub's view of a WsConn. The awaited calls keep the connection alive while they run.
class WsLink final : public Link {
 public:
  explicit WsLink(std::shared_ptr<WsConn> c) : c_(std::move(c)) {}
  ~WsLink() override { c_->close(); }
  std::string peer() const override { return "ws " + c_->peer(); }
  asio::awaitable<std::size_t> read_some(std::span<std::uint8_t> buf,
                                         std::error_code& ec) override {
    auto c = c_;
    co_return co_await c->read_some(buf, ec);
  }
  asio::awaitable<void> write(std::span<const std::uint8_t> messages,
                              std::error_code& ec) override {
    auto c = c_;
    co_await c->write(messages, ec);
  }
  void shutdown_send() override { c_->shutdown_send(); }
  void close() override { c_->close(); }

 private:
  std::shared_ptr<WsConn> c_;
};

std::string peer_of(const tcp::socket& s) {
  std::error_code ec;
  const auto remote = s.remote_endpoint(ec);
  return ec ? std::string("?") : remote.address().to_string() + ":" + std::to_string(remote.port());
}

class WsTransport final : public Transport {
 public:
  explicit WsTransport(const EncoderOptions& o) : o_(o) {
    try {
      where_ = parse_listen_address(o.http);
    } catch (const Error& e) {
      std::string what = e.what();
      if (what.rfind("--listen", 0) == 0) what = "--http" + what.substr(8);
      throw Error(what);
    }
    root_ = o.web_root.empty() ? default_web_root() : o.web_root;
  }

  void open(asio::io_context& io, Hub& hub) override {
    io_ = &io;
    hub_ = &hub;
    acceptor_.emplace(bind_tcp_listener(io, where_, "--http", o_.http));
    std::error_code ec;
    const tcp::endpoint bound = acceptor_->local_endpoint();
    if (!o_.port_file.empty()) {
      // --port-file belongs to --listen when both run; the HTTP port then goes next to it.
      const std::string file = o_.listen.empty() ? o_.port_file : o_.port_file + ".http";
      write_file_atomic(file, std::to_string(bound.port()) + "\n");
    }
    if (!fs::is_regular_file(fs::path(root_) / "index.html", ec))
      std::fprintf(stderr, "encoder: warning: --http: no index.html in the web root '%s'\n",
                   root_.c_str());
    if (!o_.quiet)
      std::fprintf(stderr, "http on http://%s:%u/ (web root %s; WebSocket %s)\n",
                   bound.address().to_string().c_str(), static_cast<unsigned>(bound.port()),
                   root_.c_str(), kWebSocketPath);
  }

  void accept() override {
    asio::co_spawn(*io_,
                   accept_tcp_loop(*acceptor_, *hub_, "http",
                                   [this](tcp::socket s) {
                                     std::error_code ec;
                                     if (stopped_) return;
                                     if (pending_ >= kMaxHttpPending) {
                                       // A flood of half-open requests: refuse unread.
                                       s.close(ec);
                                       return;
                                     }
                                     asio::co_spawn(*io_, serve(std::move(s)), asio::detached);
                                   }),
                   asio::detached);
  }

  void stop() override {
    stopped_ = true;
    std::error_code ec;
    if (acceptor_) acceptor_->close(ec);
  }

 private:
  // One HTTP connection: read the head (bounded in size and time), then a file, an error, or
  // the upgrade.
  asio::awaitable<void> serve(tcp::socket s) {
    ++pending_;
    struct Done {
      int& n;
      ~Done() { --n; }
    } done{pending_};
    std::error_code ec;
    s.set_option(tcp::no_delay(true), ec);
    const std::string peer = peer_of(s);
    // The head must be in within the Hello timeout; the hub's own timeout starts at adopt().
    asio::steady_timer deadline(*io_);
    deadline.expires_after(std::chrono::duration_cast<asio::steady_timer::duration>(
        std::chrono::duration<double>(o_.handshake_timeout_s)));
    deadline.async_wait([&s](std::error_code e) {
      if (!e) {
        std::error_code c;
        s.close(c);
      }
    });
    ws::Bytes head;
    ws::HttpParse p;
    std::array<std::uint8_t, 2048> buf;
    while (p.status == ws::HttpParse::Status::kNeedMore) {
      const std::size_t n = co_await s.async_read_some(
          asio::buffer(buf), asio::redirect_error(asio::use_awaitable, ec));
      if (ec) co_return;  // closed, reset or timed out before a whole head
      head.insert(head.end(), buf.begin(), buf.begin() + static_cast<std::ptrdiff_t>(n));
      p = ws::parse_request_head(head);
    }
    if (p.status == ws::HttpParse::Status::kError) {
      co_await respond(s, ws::error_response(p.http_status), {});
      co_return;
    }
    const ws::HttpRequest& req = p.request;
    const bool head_only = req.method == "HEAD";
    if (req.path == kWebSocketPath) {
      if (req.upgrade.empty()) {
        co_await respond(s, ws::error_response(426, head_only, "Upgrade: websocket\r\n"), {});
        co_return;
      }
      const std::string why = ws::check_upgrade(req);
      if (!why.empty()) {
        if (!o_.quiet)
          std::fprintf(stderr, "encoder: http %s: bad upgrade: %s\n", peer.c_str(), why.c_str());
        co_await respond(s, ws::error_response(400), {});
        co_return;
      }
      deadline.cancel();
      const std::string ok = ws::upgrade_response(req);
      co_await asio::async_write(s, asio::buffer(ok),
                                 asio::redirect_error(asio::use_awaitable, ec));
      if (ec || hub_->stopping()) co_return;
      ws::Bytes early(head.begin() + static_cast<std::ptrdiff_t>(p.head_size), head.end());
      auto conn = std::make_shared<WsConn>(std::move(s), peer, std::move(early));
      conn->set_quiet(o_.quiet);
      hub_->adopt(std::make_unique<WsLink>(std::move(conn)));
      co_return;
    }
    if (req.method != "GET" && !head_only) {
      co_await respond(s, ws::error_response(405, false, "Allow: GET, HEAD\r\n"), {});
      co_return;
    }
    const auto rel = ws::resolve_path(req.path);
    std::optional<std::string> body = rel ? read_file(*rel) : std::nullopt;
    if (!body) {
      co_await respond(s, ws::error_response(404, head_only), {});
      co_return;
    }
    std::string out = ws::response_head(200, ws::content_type_for(*rel), body->size());
    if (head_only) body->clear();
    co_await respond(s, std::move(out), std::move(*body));
  }

  // A regular file below the root (symlinks followed only when they stay inside it).
  std::optional<std::string> read_file(const std::string& rel) const {
    std::error_code ec;
    const fs::path root = fs::weakly_canonical(root_, ec);
    if (ec) return std::nullopt;
    const fs::path file = fs::weakly_canonical(root / rel, ec);
    if (ec) return std::nullopt;
    const auto [r, f] = std::mismatch(root.begin(), root.end(), file.begin(), file.end());
    if (r != root.end()) return std::nullopt;
    if (!fs::is_regular_file(file, ec) || fs::file_size(file, ec) > kMaxFileBytes || ec)
      return std::nullopt;
    std::ifstream in(file, std::ios::binary);
    if (!in) return std::nullopt;
    std::string s((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
    return s;
  }

  // Writes head + body, then closes cleanly: half-close, and the socket goes when the peer
  // closes or after the linger time (so the peer reads the whole answer).
  asio::awaitable<void> respond(tcp::socket& s, std::string head, std::string body) {
    std::error_code ec;
    std::array<asio::const_buffer, 2> bufs = {asio::buffer(head), asio::buffer(body)};
    co_await asio::async_write(s, bufs, asio::redirect_error(asio::use_awaitable, ec));
    if (ec) co_return;
    s.shutdown(tcp::socket::shutdown_send, ec);
    asio::steady_timer linger(*io_);
    linger.expires_after(std::chrono::duration_cast<asio::steady_timer::duration>(
        std::chrono::duration<double>(kLingerSeconds)));
    linger.async_wait([&s](std::error_code e) {
      if (!e) {
        std::error_code c;
        s.close(c);
      }
    });
    std::array<std::uint8_t, 1024> sink;
    while (s.is_open()) {
      co_await s.async_read_some(asio::buffer(sink), asio::redirect_error(asio::use_awaitable, ec));
      if (ec) break;
    }
    linger.cancel();
    s.close(ec);
  }

  const EncoderOptions& o_;
  HostPort where_;
  std::string root_;
  asio::io_context* io_ = nullptr;
  Hub* hub_ = nullptr;
  std::optional<tcp::acceptor> acceptor_;
  int pending_ = 0;
  bool stopped_ = false;
};

}  // namespace

std::string default_web_root() {
  if (const char* env = std::getenv("FAPSTREAM_WEB_ROOT"); env && *env) return env;
  std::error_code ec;
  const std::string built = FAPSTREAM_BUILD_WEB_ROOT;
  if (!built.empty() && fs::is_regular_file(fs::path(built) / "index.html", ec)) return built;
  // Installed: <prefix>/bin/encoder -> <prefix>/share/fapstream/web.
  const fs::path exe = fs::read_symlink("/proc/self/exe", ec);
  if (!ec) return (exe.parent_path().parent_path() / "share" / "fapstream" / "web").string();
  return "web";
}

std::unique_ptr<Transport> make_websocket_transport(const EncoderOptions& o) {
  return std::make_unique<WsTransport>(o);
}

}  // namespace fapstream
