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

namespace {

using asio::ip::tcp;
using Clock = std::chrono::steady_clock;

// "10" for 10.0: seconds in error messages.
std::string seconds_text(double s) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%g", s);
  return buf;
}

Clock::duration seconds_to_duration(double s) {
  return std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(s));
}

enum class Outcome {
  kEnded,    // complete stream (or the user closed the window)
  kDropped,  // transport failure or server shutting down: may reconnect to a live stream
  kFailed,   // refused, or bad bytes: never retried
};

class Receiver {
 public:
  explicit Receiver(const DecoderOptions& o)
      : o_(o),
        address_(parse_connect_address(o.connect)),
        rx_(o, "--connect " + o.connect),
        stats_(rx_.stats()) {}

  int run() {
    const auto t0 = Clock::now();
    Outcome outcome = Outcome::kFailed;
    std::string error;
    for (;;) {
      error.clear();
      outcome = connect_once(error);
      if (outcome != Outcome::kDropped || !o_.reconnect || !rx_.live() ||
          stats_.reconnects >= kMaxReconnects)
        break;
      ++stats_.reconnects;
      if (!o_.quiet)
        std::fprintf(stderr, "decoder: %s; reconnecting (%d/%d)\n", error.c_str(),
                     stats_.reconnects, kMaxReconnects);
      // Back off a little so a restarting encoder has time to bind again.
      std::this_thread::sleep_for(std::chrono::milliseconds(100 * std::min(stats_.reconnects, 10)));
    }
    rx_.finish(std::chrono::duration<double>(Clock::now() - t0).count());
    if (outcome != Outcome::kEnded) throw Error(error);
    if (!o_.quiet) rx_.print_summary();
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
    rx_.account(sc);
    if (failure) std::rethrow_exception(failure);
    return result.value_or(Outcome::kFailed);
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
          error = where + ": no data from the encoder for " + seconds_text(kIdleTimeoutSeconds) +
                  " s after " + std::to_string(stats_.frames) + " frames";
          co_return Outcome::kDropped;
        }
        if (sc.finish()) co_return Outcome::kEnded;
        error = where + ": encoder closed the connection mid-stream after " +
                std::to_string(stats_.frames) + " frames (" + sc.error() + ")";
        co_return Outcome::kDropped;
      }
      const bool ok = sc.feed(std::span<const std::uint8_t>(buf.data(), n));
      if (sc.session_info()) rx_.note_session(*sc.session_info());
      // Frames decoded before a failure in the same chunk are still shown and saved.
      DecodedFrame f;
      while (sc.pop_frame(f)) {
        if (!rx_.on_frame(sc, f)) co_return Outcome::kEnded;  // window closed or --frames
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

  const DecoderOptions& o_;
  ConnectAddress address_;
  asio::io_context io_;
  StreamReceiver rx_;
  ConnectStats& stats_;  // rx_'s
};

}  // namespace

int run_connect(const DecoderOptions& o) {
  Receiver r(o);
  return r.run();
}

}  // namespace fapstream
