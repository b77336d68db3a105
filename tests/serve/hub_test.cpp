// The serving core without a socket: in-memory Links through a test Transport. Shows that the
// hub's whole protocol (Hello, SessionInfo, preamble, frames, end, refusals) is transport-free,
// so every real transport (serve/tcp, serve/websocket, serve/nats) is only an adapter.
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <memory>
#include <stdexcept>
#include <string>
#include <vector>

#include <gtest/gtest.h>
#include <asio.hpp>

#include "fapstream/common/builtin_face.hpp"
#include "fapstream/common/error.hpp"
#include "fapstream/common/fap_table.hpp"
#include "fapstream/encoder/hub.hpp"
#include "fapstream/protocol/session.hpp"

namespace fapstream {
namespace {

// What one in-memory viewer received, decoded as the real decoder decodes it.
struct Viewer {
  explicit Viewer(ClientMode mode) : client(Hello{kProtocolVersion, mode, ""}, "viewer") {}
  StreamClient client;
  std::vector<DecodedFrame> frames;
  bool closed = false;
  // How many bytes its link's try_write takes at once (0: none, as a link without that path;
  // a few: a byte stream whose buffer is nearly full).
  std::size_t takes_at_once = 0;
  std::size_t taken_at_once = 0;  // bytes its try_write took
  // A link with a bug: its read after the Hello throws, or its write number `throw_at_write`
  // (0 = the first) throws.
  bool throw_on_read = false;
  int throw_at_write = -1;
  void take() {
    DecodedFrame f;
    while (client.pop_frame(f)) frames.push_back(f);
  }
};

// A Link whose peer is a StreamClient: the Hello comes from it, the hub's bytes go into it.
class MemoryLink final : public Link {
 public:
  MemoryLink(asio::io_context& io, Viewer& v) : viewer_(v), wait_(io) {}
  std::string peer() const override { return "memory"; }
  asio::awaitable<std::size_t> read_some(std::span<std::uint8_t> buf,
                                         std::error_code& ec) override {
    if (!hello_sent_) {
      hello_sent_ = true;
      const Bytes hello = viewer_.client.hello_bytes();
      EXPECT_LE(hello.size(), buf.size());
      std::copy(hello.begin(), hello.end(), buf.begin());
      co_return hello.size();
    }
    if (viewer_.throw_on_read) throw std::runtime_error("read broke");
    // The viewer sends nothing more; it ends when the hub half-closes (as a decoder does on
    // reading EndOfStream) or closes.
    while (!eof_ && !viewer_.closed) {
      wait_.expires_at(asio::steady_timer::time_point::max());
      std::error_code wait_ec;
      co_await wait_.async_wait(asio::redirect_error(asio::use_awaitable, wait_ec));
    }
    if (viewer_.closed)
      ec = asio::error::operation_aborted;
    else
      ec = asio::error::eof;
    co_return 0;
  }
  asio::awaitable<void> write(std::span<const std::uint8_t> messages,
                              std::error_code& ec) override {
    if (viewer_.closed) {
      ec = asio::error::broken_pipe;
      co_return;
    }
    if (writes_++ == viewer_.throw_at_write) throw std::runtime_error("write broke");
    viewer_.client.feed(messages);
    viewer_.take();
    co_return;
  }
  std::size_t try_write(std::span<const std::uint8_t> messages) override {
    if (viewer_.closed) return 0;
    const std::size_t n = std::min(messages.size(), viewer_.takes_at_once);
    viewer_.client.feed(messages.first(n));
    viewer_.take();
    viewer_.taken_at_once += n;
    return n;
  }
  void shutdown_send() override {
    eof_ = true;
    wait_.cancel();
  }
  void close() override {
    viewer_.closed = true;
    wait_.cancel();
  }

 private:
  Viewer& viewer_;
  asio::steady_timer wait_;
  bool hello_sent_ = false, eof_ = false;
  int writes_ = 0;
};

// Hands one MemoryLink per viewer to the hub when it starts accepting.
class MemoryTransport final : public Transport {
 public:
  explicit MemoryTransport(std::vector<Viewer*> v) : viewers_(std::move(v)) {}
  void open(asio::io_context& io, Hub& hub) override {
    io_ = &io;
    hub_ = &hub;
    ++opened;
  }
  void accept() override {
    for (Viewer* v : viewers_) hub_->adopt(std::make_unique<MemoryLink>(*io_, *v));
  }
  void stop() override { ++stopped; }
  int opened = 0, stopped = 0;

 private:
  std::vector<Viewer*> viewers_;
  asio::io_context* io_ = nullptr;
  Hub* hub_ = nullptr;
};

EncoderOptions small_face(int clients) {
  EncoderOptions o;
  o.vertices = 2000;
  o.seconds = 1.0;
  o.synth_fps = 25.0;
  o.fap_hold = 0;           // plain rounding: every value within half a step...
  o.fap_transform = "off";  // ...of its own FAP (the transform is pinned in tests/protocol)
  o.clients = clients;
  o.quiet = true;
  return o;
}

int serve(const EncoderOptions& o, MemoryTransport& t) {
  asio::io_context io;
  Hub hub(io, o, load_serve_source(o), nullptr);
  hub.add(t);
  return hub.run();
}

TEST(Hub, StreamsAWholeClipThroughAnInMemoryLink) {
  const EncoderOptions o = small_face(2);
  Viewer higher(ClientMode::kHigher), lower(ClientMode::kLower);
  MemoryTransport t({&higher, &lower});
  ASSERT_EQ(serve(o, t), 0);
  EXPECT_EQ(t.opened, 1);
  EXPECT_EQ(t.stopped, 1);  // --clients 2 reached: the hub shuts its transports down

  const BuiltinFace face = make_builtin_face(o.vertices, o.seed);
  const FapSequence src = make_builtin_performance(face, o.seconds, o.synth_fps, o.seed);
  ASSERT_EQ(src.frames.size(), 25u);
  for (Viewer* v : {&higher, &lower}) {
    ASSERT_TRUE(v->client.finish()) << v->client.error();
    ASSERT_EQ(v->frames.size(), src.frames.size());
    EXPECT_EQ(v->client.end_of_stream_count(), 25u);
  }
  ASSERT_NE(higher.client.model(), nullptr);  // the preamble arrived
  EXPECT_EQ(higher.client.model()->mesh.positions.size(), face.model.mesh.positions.size());
  EXPECT_EQ(lower.client.model(), nullptr);
  // Both modes decode the same FAPs, each within half a quantiser step of the source.
  double worst = 0;
  for (std::size_t k = 0; k < src.frames.size(); ++k) {
    EXPECT_EQ(higher.frames[k].index, k);
    for (int fap = 3; fap <= kNumFaps; ++fap) {
      if (!src.frames[k].has(fap)) continue;
      const double got = higher.frames[k].frame.value[fap - 1];
      EXPECT_EQ(got, lower.frames[k].frame.value[fap - 1]);
      const double step = fap_step(fap, o.fap_quant);
      worst = std::max(worst, std::abs(got - src.frames[k].value[fap - 1]) / step);
    }
  }
  EXPECT_LE(worst, 0.5 + 1e-9);
  EXPECT_GT(worst, 0.0);  // quantised, not passed through
}

TEST(Hub, RefusesTheViewerBeyondMaxClients) {
  EncoderOptions o = small_face(1);
  o.max_clients = 1;
  Viewer first(ClientMode::kLower), second(ClientMode::kLower);
  MemoryTransport t({&first, &second});
  ASSERT_EQ(serve(o, t), 0);
  EXPECT_TRUE(first.client.finish()) << first.client.error();
  EXPECT_EQ(first.frames.size(), 25u);
  EXPECT_TRUE(second.client.failed());
  ASSERT_TRUE(second.client.server_error().has_value());
  EXPECT_EQ(second.client.server_error()->code, ErrorCode::kTooManyClients);
}

// A link whose code throws ends its own connection, with the reason, and never the others'.
TEST(Hub, ALinkThatThrowsEndsItsOwnConnectionOnly) {
  const EncoderOptions o = small_face(3);
  Viewer reads(ClientMode::kLower), writes(ClientMode::kHigher), fine(ClientMode::kHigher);
  reads.throw_on_read = true;
  writes.throw_at_write = 3;  // SessionInfo + preamble, then two frames
  MemoryTransport t({&reads, &writes, &fine});
  ASSERT_EQ(serve(o, t), 0);  // --clients 3: each ended, the server stopped by itself
  ASSERT_TRUE(fine.client.finish()) << fine.client.error();
  EXPECT_EQ(fine.frames.size(), 25u);
  // The reader failed while the writer ran: the viewer is told why, then the link is closed.
  EXPECT_TRUE(reads.closed);
  ASSERT_TRUE(reads.client.server_error().has_value());
  EXPECT_EQ(reads.client.server_error()->code, ErrorCode::kInternal);
  EXPECT_NE(reads.client.server_error()->text.find("internal error in the reader: read broke"),
            std::string::npos)
      << reads.client.server_error()->text;
  // The writer failed: nothing can be written, the link is closed at once.
  EXPECT_TRUE(writes.closed);
  EXPECT_FALSE(writes.client.finish());
  EXPECT_LT(writes.frames.size(), 25u);
}

// `at_once`: what viewer a's link takes per try_write (b's takes everything): the hub writes a
// shared frame from its own thread when nothing is queued, and queues what the link did not take.
void live_viewers_share_one_timeline(std::size_t at_once) {
  EncoderOptions o = small_face(2);
  o.live = true;
  o.live_wait = 2;  // both from frame 0 (paced at 25 fps: one second)
  Viewer a(ClientMode::kLower), b(ClientMode::kHigher);
  a.takes_at_once = at_once;
  b.takes_at_once = SIZE_MAX;
  MemoryTransport t({&a, &b});
  ASSERT_EQ(serve(o, t), 0);
  // b's 25 frames all went out at once; a's took its prefixes, the rest went through write().
  EXPECT_GT(b.taken_at_once, 25u * 9u);
  EXPECT_EQ(a.taken_at_once, at_once == 0 ? 0u : 25u * at_once);
  ASSERT_TRUE(a.client.finish()) << a.client.error();
  ASSERT_TRUE(b.client.finish()) << b.client.error();
  ASSERT_EQ(a.frames.size(), 25u);
  ASSERT_EQ(b.frames.size(), 25u);
  ASSERT_TRUE(a.client.session_info().has_value());
  EXPECT_EQ(a.client.session_info()->frame_count, 0u);  // a live stream has no length
  for (std::size_t k = 0; k < 25; ++k) {
    EXPECT_EQ(a.frames[k].index, k);
    EXPECT_EQ(b.frames[k].index, k);
    EXPECT_EQ(a.frames[k].intra, k == 0);  // intra period 2 s: only the first in one second
    EXPECT_EQ(b.frames[k].intra, k == 0);
    EXPECT_EQ(a.frames[k].frame.value, b.frames[k].frame.value) << "frame " << k;
  }
}

TEST(Hub, LiveViewersShareOneTimeline) { live_viewers_share_one_timeline(0); }
TEST(Hub, LiveViewersShareOneTimelineWhenALinkTakesPartOfAFrameAtOnce) {
  live_viewers_share_one_timeline(7);
}

TEST(Hub, NeedsATransport) {
  const EncoderOptions o = small_face(1);
  EXPECT_THROW(run_listen(o, Transports{}), Error);
}

}  // namespace
}  // namespace fapstream
