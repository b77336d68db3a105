// `--listen [HOST:]PORT`: the TCP transport. Accepts sockets and hands each to the hub as a
// Link; everything else (sessions, queues, timeouts, fan-out) is the hub's.
#include <chrono>
#include <cstdio>
#include <memory>
#include <optional>
#include <span>
#include <string>

#include <asio.hpp>

#include "fapstream/common/error.hpp"
#include "fapstream/common/files.hpp"
#include "fapstream/encoder/hub.hpp"

namespace fapstream {
namespace {

using asio::ip::tcp;

class TcpLink final : public Link {
 public:
  TcpLink(tcp::socket s, int send_buffer) : socket_(std::move(s)) {
    std::error_code ec;
    socket_.set_option(tcp::no_delay(true), ec);
    if (send_buffer > 0) socket_.set_option(asio::socket_base::send_buffer_size(send_buffer), ec);
    // try_write's send must never block the hub's thread (asynchronous operations are
    // unaffected by this flag).
    socket_.non_blocking(true, ec);
    const auto remote = socket_.remote_endpoint(ec);
    peer_ =
        ec ? std::string("?") : remote.address().to_string() + ":" + std::to_string(remote.port());
  }
  std::string peer() const override { return peer_; }
  asio::awaitable<std::size_t> read_some(std::span<std::uint8_t> buf,
                                         std::error_code& ec) override {
    co_return co_await socket_.async_read_some(asio::buffer(buf.data(), buf.size()),
                                               asio::redirect_error(asio::use_awaitable, ec));
  }
  asio::awaitable<void> write(std::span<const std::uint8_t> messages,
                              std::error_code& ec) override {
    co_await asio::async_write(socket_, asio::buffer(messages.data(), messages.size()),
                               asio::redirect_error(asio::use_awaitable, ec));
  }
  std::size_t try_write(std::span<const std::uint8_t> messages) override {
    std::error_code ec;
    const std::size_t n = socket_.write_some(asio::buffer(messages.data(), messages.size()), ec);
    return ec ? 0 : n;
  }
  void shutdown_send() override {
    std::error_code ec;
    socket_.shutdown(tcp::socket::shutdown_send, ec);
  }
  void close() override {
    std::error_code ec;
    socket_.shutdown(tcp::socket::shutdown_both, ec);
    socket_.close(ec);
  }

 private:
  tcp::socket socket_;
  std::string peer_;
};

class TcpTransport final : public Transport {
 public:
  explicit TcpTransport(const EncoderOptions& o) : o_(o), where_(parse_listen_address(o.listen)) {}

  void open(asio::io_context& io, Hub& hub) override {
    io_ = &io;
    hub_ = &hub;
    acceptor_.emplace(bind_tcp_listener(io, where_, "--listen", o_.listen));
    const tcp::endpoint bound = acceptor_->local_endpoint();
    if (!o_.port_file.empty()) write_file_atomic(o_.port_file, std::to_string(bound.port()) + "\n");
    if (!o_.quiet)
      std::fprintf(stderr, "listening on %s:%u (%s)\n", bound.address().to_string().c_str(),
                   static_cast<unsigned>(bound.port()), hub.describe().c_str());
  }

  void accept() override {
    asio::co_spawn(
        *io_,
        accept_tcp_loop(*acceptor_, *hub_, "tcp",
                        [this](tcp::socket s) {
                          hub_->adopt(std::make_unique<TcpLink>(std::move(s), o_.send_buffer));
                        }),
        asio::detached);
  }

  void stop() override {
    std::error_code ec;
    if (acceptor_) acceptor_->close(ec);
  }

 private:
  const EncoderOptions& o_;
  HostPort where_;
  asio::io_context* io_ = nullptr;
  Hub* hub_ = nullptr;
  std::optional<tcp::acceptor> acceptor_;
};

}  // namespace

std::unique_ptr<Transport> make_tcp_transport(const EncoderOptions& o) {
  return std::make_unique<TcpTransport>(o);
}

}  // namespace fapstream
