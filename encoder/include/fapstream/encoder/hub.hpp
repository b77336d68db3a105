// The serving core (fapstream_serve): one stream's timeline (each decoder's own, or the shared
// live one fed by the clip timer or a LiveInput), intra refresh, a session and a bounded queue
// per viewer, the fan-out, timeouts, --record and shutdown. Transports are thin adapters in
// their own rooms (serve/tcp: --listen, serve/websocket: --http, serve/nats: --publish): they
// accept or open connections and hand each one to the hub as a Link. The hub never knows which
// transport a viewer came by; every protocol decision is EncoderSession's (protocol/session.hpp).
//
// Everything here runs on one io_context thread: no locks.
#pragma once
#include <cstddef>
#include <cstdint>
#include <functional>
#include <memory>
#include <span>
#include <string>
#include <string_view>
#include <system_error>

#include <asio/awaitable.hpp>
#include <asio/ip/tcp.hpp>

#include "fapstream/encoder/serve.hpp"  // EncoderOptions, ServeSource, LiveInput

namespace asio {
class io_context;
}

namespace fapstream {

// One viewer's connection, as a transport provides it.
class Link {
 public:
  virtual ~Link() = default;
  // For the log: "127.0.0.1:5555", "ws 127.0.0.1:5555", "nats demo.face".
  virtual std::string peer() const = 0;
  // Reads bytes of the fapstream stream the viewer sends (TCP: socket bytes; WebSocket: the
  // payloads of binary messages, control frames handled inside). Returns the count (> 0), or
  // 0 with `ec` set when the link ended (asio::error::eof for a clean close by the peer).
  virtual asio::awaitable<std::size_t> read_some(std::span<std::uint8_t> buf,
                                                 std::error_code& ec) = 0;
  // Writes whole framed fapstream messages (framing.hpp), one or several back to back; a
  // message transport (WebSocket, NATS) sends one of its messages per fapstream message.
  // Sets `ec` on failure.
  virtual asio::awaitable<void> write(std::span<const std::uint8_t> messages,
                                      std::error_code& ec) = 0;
  // Writes what the link takes at once, without waiting (called by the hub, on its thread, only
  // when no write() is in flight); returns the bytes taken: a byte stream (TCP) may take a
  // prefix, a message transport all or nothing. 0 also on an error, which write() then meets.
  // The rest must follow through write(). Default: nothing (every write goes through write()).
  virtual std::size_t try_write(std::span<const std::uint8_t> messages) {
    (void)messages;
    return 0;
  }
  // Our last message is written: let the peer read it, then end (TCP: shutdown(send);
  // WebSocket: close frame). The hub closes the link after kLingerSeconds or the peer's EOF.
  virtual void shutdown_send() = 0;
  // Closes at once; pending read_some/write complete with an error. Idempotent.
  virtual void close() = 0;
};

// One endpoint kind (a TCP listener, the HTTP/WebSocket server, a NATS publisher).
class Hub;
class Transport {
 public:
  virtual ~Transport() = default;
  // Binds or connects (throws Error naming the flag and address when it cannot). Called once,
  // before the hub runs.
  virtual void open(asio::io_context& io, Hub& hub) = 0;
  // The hub takes viewers from now on (at once, or at a live input's first packet).
  virtual void accept() = 0;
  // The hub is shutting down: stop accepting (open links are the hub's to close).
  virtual void stop() = 0;
};

class Hub {
 public:
  // `o` must outlive the hub. Throws Error on invalid codec settings.
  Hub(asio::io_context& io, const EncoderOptions& o, ServeSource src, LiveInput* input);
  ~Hub();
  Hub(const Hub&) = delete;
  Hub& operator=(const Hub&) = delete;

  // Adds a transport (before run()).
  void add(Transport& t);
  // A new viewer from a transport. The hub reads its Hello, streams to it and closes it; beyond
  // --max-clients it is sent Error(kTooManyClients) and closed.
  void adopt(std::unique_ptr<Link> link);
  // Opens the transports, starts the timeline / live input and runs the io_context until
  // shutdown (signal, or --clients N streams ended). Returns the exit code.
  int run();
  // Stops as on SIGTERM (a transport's fatal error, tests).
  void shutdown(const std::string& why);

  const EncoderOptions& options() const;
  bool stopping() const;
  // What a transport prints after its address: "(N frames at F fps, codec, ...)" without the
  // parentheses.
  std::string describe() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

// For the transports that listen on TCP (serve/tcp, serve/websocket): an acceptor bound to
// `where` (a host name is resolved; SO_REUSEADDR; the system's backlog). Throws
// Error("<flag>: cannot resolve 'HOST': ...") or Error("<flag> <text>: <reason>").
asio::ip::tcp::acceptor bind_tcp_listener(asio::io_context& io, const HostPort& where,
                                          std::string_view flag, std::string_view text);

// Accepts on `acceptor` until it is closed or the hub stops, handing each socket to `take`. A
// failed accept (out of descriptors) is logged as "encoder: <what> accept failed: ..." (unless
// --quiet) and retried after 100 ms instead of spinning.
asio::awaitable<void> accept_tcp_loop(asio::ip::tcp::acceptor& acceptor, Hub& hub,
                                      std::string_view what,
                                      std::function<void(asio::ip::tcp::socket)> take);

// serve/tcp: `--listen [HOST:]PORT` (parse_listen_address), --port-file.
std::unique_ptr<Transport> make_tcp_transport(const EncoderOptions& o);

}  // namespace fapstream
