// The TCP listener both socket transports bind and accept on (hub.hpp): one place for it.
#include <chrono>
#include <cstdio>
#include <string>

#include <asio.hpp>

#include "fapstream/common/error.hpp"
#include "fapstream/encoder/hub.hpp"

namespace fapstream {

asio::ip::tcp::acceptor bind_tcp_listener(asio::io_context& io, const HostPort& where,
                                          std::string_view flag, std::string_view text) {
  using asio::ip::tcp;
  std::error_code ec;
  const auto address = asio::ip::make_address(where.host, ec);
  tcp::endpoint ep;
  if (!ec) {
    ep = tcp::endpoint(address, where.port);
  } else {
    tcp::resolver resolver(io);
    auto results = resolver.resolve(where.host, std::to_string(where.port), ec);
    if (ec || results.empty())
      throw Error(std::string(flag) + ": cannot resolve '" + where.host + "': " + ec.message());
    ep = results.begin()->endpoint();
  }
  tcp::acceptor acceptor(io);
  acceptor.open(ep.protocol(), ec);
  if (!ec) acceptor.set_option(tcp::acceptor::reuse_address(true), ec);
  if (!ec) acceptor.bind(ep, ec);
  if (!ec) acceptor.listen(asio::socket_base::max_listen_connections, ec);
  if (ec) throw Error(std::string(flag) + " " + std::string(text) + ": " + ec.message());
  return acceptor;
}

asio::awaitable<void> accept_tcp_loop(asio::ip::tcp::acceptor& acceptor, Hub& hub,
                                      std::string_view what,
                                      std::function<void(asio::ip::tcp::socket)> take) {
  for (;;) {
    std::error_code ec;
    asio::ip::tcp::socket s =
        co_await acceptor.async_accept(asio::redirect_error(asio::use_awaitable, ec));
    if (hub.stopping()) co_return;
    if (ec) {
      if (ec == asio::error::operation_aborted) co_return;
      if (!hub.options().quiet)
        std::fprintf(stderr, "encoder: %.*s accept failed: %s\n", static_cast<int>(what.size()),
                     what.data(), ec.message().c_str());
      asio::steady_timer t(acceptor.get_executor(), std::chrono::milliseconds(100));
      co_await t.async_wait(asio::redirect_error(asio::use_awaitable, ec));
      continue;
    }
    take(std::move(s));
  }
}

}  // namespace fapstream
