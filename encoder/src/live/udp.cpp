// The Live Link Face UDP input (fapstream_live): a thin adapter that receives datagrams on the
// server's io_context, parses them (livelink_packet.hpp), turns each into a FAP frame
// (LiveFrameAnalyser) and pushes it into the server's live timeline. Everything about
// timelines, refresh frames, fan-out and recording is the server's (serve/server.cpp).
#include <sys/resource.h>

#include <array>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <memory>
#include <optional>
#include <string>

#include <asio.hpp>

#include "fapstream/common/error.hpp"
#include "fapstream/common/fap_file.hpp"
#include "fapstream/common/files.hpp"
#include "fapstream/encoder/extract.hpp"
#include "fapstream/encoder/hub.hpp"
#include "fapstream/encoder/live.hpp"
#include "fapstream/encoder/live_frame.hpp"
#include "fapstream/encoder/livelink_packet.hpp"
#include "fapstream/encoder/serve.hpp"
#include "fapstream/protocol/session.hpp"

namespace fapstream {
namespace {

using asio::ip::udp;

double cpu_seconds() {
  rusage u{};
  getrusage(RUSAGE_SELF, &u);
  return static_cast<double>(u.ru_utime.tv_sec + u.ru_stime.tv_sec) +
         1e-6 * static_cast<double>(u.ru_utime.tv_usec + u.ru_stime.tv_usec);
}

class UdpInput final : public LiveInput {
 public:
  UdpInput(const EncoderOptions& o, const LiveFrameAnalyser& analyser)
      : o_(o), analyser_(analyser), subject_(o.subject) {}

  void start(asio::io_context& io, LiveSink& sink) override {
    sink_ = &sink;
    HostPort hp;
    try {
      hp = parse_listen_address(o_.livelink);
    } catch (const Error& e) {
      throw Error("--livelink: expected [HOST:]PORT, got '" + o_.livelink + "'");
    }
    std::error_code ec;
    const auto address = asio::ip::make_address(hp.host, ec);
    if (ec) throw Error("--livelink: '" + hp.host + "' is not an IP address");
    const udp::endpoint ep(address, hp.port);
    socket_.emplace(io);
    socket_->open(ep.protocol(), ec);
    if (!ec) socket_->bind(ep, ec);
    if (ec) throw Error("--livelink " + o_.livelink + ": " + ec.message());
    // A burst (a scheduling hiccup on our side) should queue in the kernel, not be lost.
    socket_->set_option(asio::socket_base::receive_buffer_size(1 << 20), ec);
    const udp::endpoint bound = socket_->local_endpoint();
    if (!o_.livelink_port_file.empty())
      write_file_atomic(o_.livelink_port_file, std::to_string(bound.port()) + "\n");
    if (!o_.quiet)
      std::fprintf(stderr, "encoder: receiving Live Link Face on udp %s:%u%s%s\n",
                   bound.address().to_string().c_str(), static_cast<unsigned>(bound.port()),
                   subject_.empty() ? " (first subject heard)" : ", subject ", subject_.c_str());
    last_report_ = std::chrono::steady_clock::now();
    asio::co_spawn(io, receive_loop(), asio::detached);
  }

  void stop() override {
    stopped_ = true;
    std::error_code ec;
    if (socket_) socket_->close(ec);
  }

  std::string summary() const override {
    char buf[512];
    const double cpu = frames_ > 0 ? 1e6 * (cpu_seconds() - cpu_at_first_) / frames_ : 0;
    std::snprintf(
        buf, sizeof buf,
        "livelink: %llu packets, %llu frames, %llu no face, %llu other subject, %llu out "
        "of order or repeated, %llu malformed (truncated %llu, oversized %llu, version "
        "%llu, other %llu), %llu resyncs, %llu failed; analysis %.1f us/frame, process cpu %.1f "
        "us/frame",
        ull(packets_), ull(frames_), ull(count(LiveLinkParse::kNoFace)), ull(other_subject_),
        ull(stale_), ull(malformed()), ull(count(LiveLinkParse::kTruncated)),
        ull(count(LiveLinkParse::kOversized)), ull(count(LiveLinkParse::kBadVersion)),
        ull(malformed() - count(LiveLinkParse::kTruncated) - count(LiveLinkParse::kOversized) -
            count(LiveLinkParse::kBadVersion)),
        ull(resyncs_), ull(failed_), frames_ > 0 ? 1e6 * analysis_s_ / frames_ : 0.0, cpu);
    return buf;
  }

 private:
  static unsigned long long ull(std::uint64_t v) { return static_cast<unsigned long long>(v); }
  std::uint64_t count(LiveLinkParse r) const { return results_[static_cast<std::size_t>(r)]; }
  std::uint64_t malformed() const {
    std::uint64_t n = 0;
    for (std::size_t i = 0; i < kLiveLinkParseResults; ++i)
      if (i != static_cast<std::size_t>(LiveLinkParse::kOk) &&
          i != static_cast<std::size_t>(LiveLinkParse::kNoFace))
        n += results_[i];
    return n;
  }

  asio::awaitable<void> receive_loop() {
    // One byte more than the largest valid packet, so an oversized datagram is seen as such
    // (the kernel truncates it to the buffer) instead of passing as a full one.
    std::array<std::uint8_t, kLiveLinkMaxPacket + 1> buf;
    udp::endpoint from;
    while (!stopped_) {
      std::error_code ec;
      const std::size_t n = co_await socket_->async_receive_from(
          asio::buffer(buf), from, asio::redirect_error(asio::use_awaitable, ec));
      const std::uint64_t arrival = steady_now_us();
      if (stopped_ || ec == asio::error::operation_aborted) co_return;
      if (ec) continue;  // e.g. an ICMP error reported on the socket: nothing to read
      // One packet that the analysis cannot take must not end the input (asio would drop the
      // exception with this coroutine and the decoders would freeze): count it, say it once.
      try {
        handle(std::span<const std::uint8_t>(buf.data(), n), arrival);
      } catch (const std::exception& e) {
        if (failed_++ == 0 && !o_.quiet)
          std::fprintf(stderr, "encoder: livelink packet from %s:%u dropped: %s\n",
                       from.address().to_string().c_str(), static_cast<unsigned>(from.port()),
                       e.what());
      }
    }
  }

  void handle(std::span<const std::uint8_t> bytes, std::uint64_t arrival) {
    ++packets_;
    LiveLinkPacket p;
    const LiveLinkParse r = parse_livelink_packet(bytes, p);
    ++results_[static_cast<std::size_t>(r)];
    report();
    if (r != LiveLinkParse::kOk && r != LiveLinkParse::kNoFace) return;
    if (subject_.empty()) subject_.assign(p.subject);  // the first phone heard is the one
    if (p.subject != subject_) {
      ++other_subject_;
      return;
    }
    if (r == LiveLinkParse::kNoFace) return;  // face lost: the decoders hold the last frame
    const double sec = p.seconds();
    if (!rate_) {
      rate_ = sink_->offer_rate(p.fps());
      base_ = sec;
      cpu_at_first_ = cpu_seconds();
    }
    auto index_of = [&](double s) { return std::llround((s - base_) * *rate_); };
    long long k = index_of(sec);
    if (have_last_) {
      const bool far_back = last_sec_ - sec > kLiveLinkResyncSeconds;
      const bool far_ahead = sec - last_sec_ > 3600.0;  // a clock change, not a pause
      if (far_back || far_ahead) {
        // A new timeline (the phone restarted, the timecode jumped): continue right after
        // the last frame instead of dropping everything until the old time comes back.
        base_ = sec - static_cast<double>(last_index_ + 1) / *rate_;
        k = last_index_ + 1;
        ++resyncs_;
      } else if (k <= last_index_) {
        ++stale_;
        return;
      }
    }
    if (k < 0) return;  // before the first packet (cannot happen after the checks above)
    const auto t0 = std::chrono::steady_clock::now();
    auto f = std::make_shared<LiveFrame>();
    f->index = static_cast<std::uint64_t>(k);
    f->arrival_us = arrival;
    f->frame = analyser_.frame(sample_from_packet(p), &f->head_translation);
    analysis_s_ += std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    have_last_ = true;
    last_index_ = k;
    last_sec_ = sec;
    ++frames_;
    sink_->push(std::move(f));
  }

  // Long runs show progress: one line of counters every 10 s while packets come.
  void report() {
    if (o_.quiet) return;
    const auto now = std::chrono::steady_clock::now();
    if (now - last_report_ < std::chrono::seconds(10)) return;
    last_report_ = now;
    std::fprintf(stderr, "encoder: %s\n", summary().c_str());
  }

  const EncoderOptions& o_;
  const LiveFrameAnalyser& analyser_;
  LiveSink* sink_ = nullptr;
  std::optional<udp::socket> socket_;
  std::string subject_;
  bool stopped_ = false;
  std::optional<double> rate_;
  double base_ = 0, last_sec_ = 0;
  bool have_last_ = false;
  long long last_index_ = -1;
  std::array<std::uint64_t, kLiveLinkParseResults> results_{};
  std::uint64_t packets_ = 0, frames_ = 0, other_subject_ = 0, stale_ = 0, resyncs_ = 0,
                failed_ = 0;
  double analysis_s_ = 0, cpu_at_first_ = 0;
  std::chrono::steady_clock::time_point last_report_;
};

}  // namespace

int run_livelink(const EncoderOptions& o, Transports transports) {
  if (transports.empty())
    throw Error("--livelink needs --listen [HOST:]PORT (or --http / --publish) for the decoders");
  if (o.realtime)
    throw Error("--realtime has no meaning with --livelink (the phone sets the pace)");
  if (o.loop) throw Error("--loop has no meaning with --livelink");
  if (!o.fap_file.empty()) throw Error("--fap cannot be combined with --livelink");
  if (o.input.empty())
    throw Error(
        "--livelink needs the head it animates: --input HEAD.glb with --fdp MAP or "
        "--model DIR");
  if (o.subject.size() > kLiveLinkMaxName)
    throw Error("--subject is longer than " + std::to_string(kLiveLinkMaxName) + " bytes");
  try {
    parse_listen_address(o.livelink);
  } catch (const Error&) {
    throw Error("--livelink: expected [HOST:]PORT, got '" + o.livelink + "'");
  }
  ServeSource src;
  if (!o.model_dir.empty()) {
    src.model = load_model_dir(o.model_dir);
    const std::string anim = o.model_dir + "/anim.fap";
    if (std::filesystem::exists(anim)) src.faps = read_fap_file(anim);
    src.faps.head_translation.clear();
  } else {
    if (o.fdp.empty()) throw Error("--livelink --input HEAD.glb needs --fdp MAP (or --model DIR)");
    // The model as --extract builds it: for a head with named morph targets the FAT comes from
    // its own shapes (with a --weights capture as well: --fat-source auto = both), so it holds
    // for whatever the phone sends; the clip's FAPs only train the codec.
    AnalysisResult r = extract(o);
    src.model = std::move(r.model);
    src.faps = std::move(r.faps);
  }
  // Each packet's FAPs fitted through the model's FAT as a file's are (--fap-fit mesh).
  FapRefineOptions fit;
  fit.prior = AnalysisOptions{}.fap_fit_prior;
  const LiveFrameAnalyser analyser(o.input, src.model, o.meshes,
                                   o.fap_fit == "fdp" ? nullptr : &fit);
  src.pushed = true;
  src.mask = analyser.mask();
  src.widen = [&analyser](CodecParams& p) { analyser.widen_ranges(p); };
  EncoderOptions live = o;
  live.live = true;
  UdpInput input(live, analyser);
  return run_listen(live, std::move(src), &input, std::move(transports));
}

}  // namespace fapstream
