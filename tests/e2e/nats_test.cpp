// encoder --publish / decoder --subscribe through a nats-server of the test's own (nats_util.hpp):
// equality with a direct TCP viewer, late joiners, encoder restart, server kill + restart,
// garbage on the subject, a slow consumer, a three-node cluster. The built-in face at 2,000
// vertices, 25 fps, an intra frame every 10 frames, looping: every test is a few seconds.
#include <csignal>
#include <cstdint>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "e2e/e2e_util.hpp"
#include "e2e/nats_util.hpp"
#include "fapstream/common/fap_file.hpp"
#include "fapstream/protocol/framing.hpp"
#include "fapstream/protocol/messages.hpp"
#include "fapstream/protocol/nats_wire.hpp"

namespace fapstream::e2e {
namespace {

const std::vector<std::string> kLiveFace = {"--vertices", "2000",   "--seconds",      "3",
                                            "--realtime", "--loop", "--intra-period", "0.4"};
const std::string kSubject = "e2e.face";

struct Received {
  std::string json;
  FapSequence faps;
};
Received result(const std::string& dir, const std::string& name) {
  Received r;
  r.json = read_file(dir + "/" + name + ".json");
  r.faps = read_fap_file(dir + "/" + name + ".fap");
  return r;
}
std::vector<std::string> outputs(const std::string& dir, const std::string& name,
                                 std::vector<std::string> extra) {
  return join({"--save-fap", dir + "/" + name + ".fap", "--stats-json", dir + "/" + name + ".json"},
              extra);
}

// Every frame index both runs decoded carries the same FAP values (both contiguous: no gaps).
// Returns how many indices they share.
std::size_t expect_same_frames(const Received& a, const Received& b) {
  EXPECT_EQ(json_number(a.json, "index_gaps"), 0) << a.json;
  EXPECT_EQ(json_number(b.json, "index_gaps"), 0) << b.json;
  const auto a0 = static_cast<std::int64_t>(json_number(a.json, "first_frame_index"));
  const auto b0 = static_cast<std::int64_t>(json_number(b.json, "first_frame_index"));
  const std::int64_t from = std::max(a0, b0);
  const std::int64_t to =
      std::min<std::int64_t>(a0 + static_cast<std::int64_t>(a.faps.frames.size()),
                             b0 + static_cast<std::int64_t>(b.faps.frames.size()));
  std::size_t shared = 0;
  for (std::int64_t k = from; k < to; ++k, ++shared) {
    const FapFrame& x = a.faps.frames[static_cast<std::size_t>(k - a0)];
    const FapFrame& y = b.faps.frames[static_cast<std::size_t>(k - b0)];
    EXPECT_EQ(x.mask, y.mask) << "frame " << k;
    for (int fap = 1; fap <= kNumFaps; ++fap)
      if (x.has(fap) && y.has(fap)) {
        EXPECT_EQ(x.get(fap), y.get(fap)) << "frame " << k << " FAP " << fap;
        if (x.get(fap) != y.get(fap)) return shared;
      }
  }
  return shared;
}

bool shows_first_frame(Child& c, int n = 1) {
  return wait_until([&] { return count_of(c.log(), "first frame") >= n || !c.running(); }, 60) >=
             0 &&
         count_of(c.log(), "first frame") >= n;
}

// The preamble travels in chunks of the server's max_payload less 256 B (here 6 KiB, so the
// ~20 KB protocol 4 preamble of a 2,000-vertex face take 4); the subscriber's frames equal a
// direct TCP viewer's, index by index, and a late subscriber enters at an intra frame with the same
// values.
TEST(Nats, PublishSubscribeEqualsTcpAndLateJoinerEntersAtIntra) {
  const std::string dir = fresh_dir();
  const std::string conf = dir + "/small.conf";
  {
    std::FILE* f = std::fopen(conf.c_str(), "w");
    ASSERT_NE(f, nullptr);
    std::fputs("max_payload: 6144\n", f);
    std::fclose(f);
  }
  NatsServer ns(dir + "/ns", "ns", -1, {"-c", conf});
  ASSERT_TRUE(ns.ok()) << ns.child().log();
  Encoder enc = start_encoder(dir, join(kLiveFace, {"--publish", ns.url(), "--subject", kSubject}),
                              "encoder");
  ASSERT_GT(enc.port, 0) << enc.child->log();
  auto sub =
      start_subscriber(dir, ns.url(), kSubject, outputs(dir, "sub", {"--frames", "60"}), "sub");
  auto tcp = start_decoder(dir, enc.port, outputs(dir, "tcp", {"--frames", "60"}), "tcp");
  ASSERT_TRUE(shows_first_frame(*sub)) << sub->log();
  auto late = start_subscriber(dir, ns.url(), kSubject,
                               outputs(dir, "late", {"--frames", "30", "--lower"}), "late");
  ASSERT_EQ(sub->wait(60), 0) << sub->log();
  ASSERT_EQ(tcp->wait(60), 0) << tcp->log();
  ASSERT_EQ(late->wait(60), 0) << late->log();

  const Received s = result(dir, "sub"), t = result(dir, "tcp"), l = result(dir, "late");
  EXPECT_EQ(json_number(s.json, "frames"), 60);
  EXPECT_EQ(json_number(s.json, "messages_lost"), 0);
  EXPECT_EQ(json_number(s.json, "garbage_messages"), 0);
  EXPECT_EQ(json_number(s.json, "sessions"), 1);
  // The same preamble bytes as over TCP, reassembled from chunks of at most 5,888 B.
  EXPECT_EQ(json_number(s.json, "preamble_bytes"), json_number(t.json, "preamble_bytes"));
  EXPECT_GT(json_number(s.json, "preamble_bytes"), 3 * 5888.0);
  EXPECT_NE(enc.child->log().find("in 4 chunks"), std::string::npos) << enc.child->log();
  EXPECT_EQ(std::fmod(json_number(s.json, "first_frame_index"), 10.0), 0.0);
  EXPECT_GT(expect_same_frames(s, t), 20u);
  // Late, lower mode: no preamble, enters at an intra frame after the first subscriber's.
  EXPECT_EQ(json_number(l.json, "frames"), 30);
  EXPECT_EQ(json_number(l.json, "preamble_bytes"), 0);
  EXPECT_EQ(std::fmod(json_number(l.json, "first_frame_index"), 10.0), 0.0);
  EXPECT_GT(json_number(l.json, "first_frame_index"), json_number(s.json, "first_frame_index"));
  EXPECT_GT(expect_same_frames(s, l), 5u);
}

// The encoder is stopped (SIGTERM: Error(shutting down) on the subject) and started again: the
// subscriber takes the new session without restarting.
TEST(Nats, EncoderRestartIsANewSessionForTheSameSubscriber) {
  const std::string dir = fresh_dir();
  NatsServer ns(dir + "/ns", "ns");
  ASSERT_TRUE(ns.ok()) << ns.child().log();
  auto enc = start_publisher(dir, ns.url(), kSubject, kLiveFace, "encoder1");
  ASSERT_TRUE(enc->running()) << enc->log();
  auto sub =
      start_subscriber(dir, ns.url(), kSubject, outputs(dir, "sub", {"--frames", "50"}), "sub");
  ASSERT_TRUE(shows_first_frame(*sub)) << sub->log();
  enc->signal(SIGTERM);
  ASSERT_EQ(enc->wait(30), 0) << enc->log();
  ASSERT_TRUE(wait_until([&] { return sub->log().find("encoder sent Error") != std::string::npos; },
                         30) >= 0)
      << sub->log();
  auto enc2 = start_publisher(dir, ns.url(), kSubject, kLiveFace, "encoder2");
  ASSERT_TRUE(shows_first_frame(*sub, 2)) << sub->log();
  ASSERT_EQ(sub->wait(60), 0) << sub->log();
  const Received s = result(dir, "sub");
  EXPECT_EQ(json_number(s.json, "sessions"), 2);
  EXPECT_EQ(json_number(s.json, "frames"), 50);
  EXPECT_EQ(json_number(s.json, "garbage_messages"), 0);
  EXPECT_EQ(json_number(s.json, "messages_lost"), 0);
}

// nats-server is killed (SIGKILL) and started again on the same port: both sides reconnect by
// themselves; the frames of the gap are lost (counted), none is garbage, play resumes at an
// intra frame.
TEST(Nats, ServerKillAndRestartIsAGapCountedAsLost) {
  const std::string dir = fresh_dir();
  auto ns = std::make_unique<NatsServer>(dir + "/ns", "ns");
  ASSERT_TRUE(ns->ok()) << ns->child().log();
  const int port = ns->port();
  const std::string url = ns->url();
  auto enc = start_publisher(dir, url, kSubject, kLiveFace);
  ASSERT_TRUE(enc->running()) << enc->log();
  auto sub = start_subscriber(dir, url, kSubject, outputs(dir, "sub", {"--frames", "60"}), "sub");
  ASSERT_TRUE(shows_first_frame(*sub)) << sub->log();
  ns->kill();
  ASSERT_TRUE(
      wait_until([&] { return sub->log().find("disconnected") != std::string::npos; }, 30) >= 0)
      << sub->log();
  ns = std::make_unique<NatsServer>(dir + "/ns", "ns2", port);
  ASSERT_TRUE(ns->ok()) << ns->child().log();
  ASSERT_EQ(sub->wait(60), 0) << sub->log();
  const Received s = result(dir, "sub");
  EXPECT_EQ(json_number(s.json, "frames"), 60);
  EXPECT_GE(json_number(s.json, "nats_reconnects"), 1);
  EXPECT_GT(json_number(s.json, "messages_lost"), 0);
  EXPECT_EQ(json_number(s.json, "garbage_messages"), 0);
  EXPECT_EQ(json_number(s.json, "sessions"), 1);
  EXPECT_NE(enc->log().find("reconnected"), std::string::npos) << enc->log();
  // One index jump (the gap), then play resumed at an intra frame.
  EXPECT_EQ(json_number(s.json, "index_gaps"), 1);
  EXPECT_GT(json_number(s.json, "frames_waiting_intra"), 0);
}

// Anyone allowed on the subject can publish: non-fapstream bytes, a frame with a bad CRC, a
// SessionInfo, and well-formed frames of a session nobody announced. The subscriber counts and
// drops them and its frames still equal a TCP viewer's.
TEST(Nats, GarbageOnTheSubjectIsCountedAndDropped) {
  const std::string dir = fresh_dir();
  NatsServer ns(dir + "/ns", "ns");
  ASSERT_TRUE(ns.ok()) << ns.child().log();
  Encoder enc = start_encoder(dir, join(kLiveFace, {"--publish", ns.url(), "--subject", kSubject}));
  ASSERT_GT(enc.port, 0) << enc.child->log();
  auto sub =
      start_subscriber(dir, ns.url(), kSubject, outputs(dir, "sub", {"--frames", "50"}), "sub");
  auto tcp = start_decoder(dir, enc.port, outputs(dir, "tcp", {"--frames", "50"}), "tcp");
  ASSERT_TRUE(shows_first_frame(*sub)) << sub->log();

  FapFrameMessage fm;
  fm.index = 5;
  fm.intra = false;
  fm.payload = {1, 2, 3};
  const auto frame = frame_message(MsgType::kFapFrame, encode_fap_frame(fm));
  std::vector<std::vector<std::uint8_t>> garbage = {
      {'h', 'e', 'l', 'l', 'o'},
      {},
      std::vector<std::uint8_t>(3000, 0xF5),
      frame,  // no envelope
  };
  auto bad_crc = encode_nats_frame({1, 0, false}, frame);
  bad_crc.back() ^= 0xFF;
  garbage.push_back(bad_crc);
  garbage.push_back(encode_nats_frame({1, 0, false}, frame_message(MsgType::kSessionInfo, {})));
  const std::size_t n_garbage = garbage.size();
  // Valid envelopes of an unknown session (not intra, so no manifest look-up): foreign.
  for (std::uint32_t k = 0; k < 4; ++k)
    garbage.push_back(encode_nats_frame({0xBAD, k, false}, frame));
  ASSERT_TRUE(nats_publish_raw(ns.port(), kSubject, garbage));

  ASSERT_EQ(sub->wait(60), 0) << sub->log();
  ASSERT_EQ(tcp->wait(60), 0) << tcp->log();
  const Received s = result(dir, "sub"), t = result(dir, "tcp");
  EXPECT_EQ(json_number(s.json, "garbage_messages"), static_cast<double>(n_garbage));
  EXPECT_EQ(json_number(s.json, "foreign_messages"), 4);
  EXPECT_EQ(json_number(s.json, "messages_lost"), 0);
  EXPECT_EQ(json_number(s.json, "frames"), 50);
  EXPECT_GT(expect_same_frames(s, t), 20u);
}

// A decoder that cannot keep up (every frame dumped as an OBJ, 500 frames per second, at most
// 4 messages waiting) is told it is a slow consumer, drops what it cannot take and goes on at
// the next intra frame.
TEST(Nats, SlowConsumerIsToldAndCatchesUpAtTheNextIntraFrame) {
  const std::string dir = fresh_dir();
  NatsServer ns(dir + "/ns", "ns");
  ASSERT_TRUE(ns.ok()) << ns.child().log();
  auto enc = start_publisher(dir, ns.url(), kSubject,
                             {"--vertices", "20000", "--seconds", "2", "--fps", "500", "--realtime",
                              "--loop", "--intra-period", "0.02"});
  ASSERT_TRUE(enc->running()) << enc->log();
  auto sub = start_subscriber(
      dir, ns.url(), kSubject,
      outputs(dir, "sub",
              {"--frames", "40", "--max-pending", "4", "--dump", dir + "/obj", "--format", "obj"}),
      "sub");
  ASSERT_EQ(sub->wait(90), 0) << sub->log();
  const Received s = result(dir, "sub");
  EXPECT_EQ(json_number(s.json, "frames"), 40);
  EXPECT_GE(json_number(s.json, "slow_consumer"), 1) << s.json;
  EXPECT_GT(json_number(s.json, "messages_lost"), 0);
  EXPECT_GT(json_number(s.json, "index_gaps"), 0);
  EXPECT_EQ(json_number(s.json, "garbage_messages"), 0);
  EXPECT_NE(sub->log().find("slow consumer"), std::string::npos) << sub->log();
}

// Three nats-servers with routes on loopback: the encoder publishes on node 1, decoders on
// nodes 2 and 3 receive identical FAPs.
// Node i (0-based) of a three-node JetStream cluster on cluster ports `cp`, not waited for.
std::unique_ptr<NatsServer> cluster_node(const std::string& dir, const std::vector<int>& cp,
                                         int i) {
  std::string routes;
  for (int j = 0; j < 3; ++j)
    if (j != i)
      routes += (routes.empty() ? "" : ",") + std::string("nats://127.0.0.1:") +
                std::to_string(cp[static_cast<std::size_t>(j)]);
  return std::make_unique<NatsServer>(
      dir + "/n" + std::to_string(i + 1), "n" + std::to_string(i + 1), -1,
      std::vector<std::string>{
          "--cluster_name", "e2e", "--cluster",
          "nats://127.0.0.1:" + std::to_string(cp[static_cast<std::size_t>(i)]), "--routes",
          routes},
      false);
}

TEST(Nats, ThreeNodeClusterDeliversIdenticalFapsOnEveryNode) {
  const std::string dir = fresh_dir();
  const std::vector<int> cp = free_tcp_ports(3);
  ASSERT_EQ(cp.size(), 3u);
  std::vector<std::unique_ptr<NatsServer>> nodes;
  for (int i = 0; i < 3; ++i) nodes.push_back(cluster_node(dir, cp, i));
  for (auto& n : nodes) ASSERT_TRUE(n->wait_ready(60)) << n->child().log();
  auto enc = start_publisher(dir, nodes[0]->url(), kSubject, kLiveFace);
  ASSERT_TRUE(enc->running()) << enc->log();
  auto a =
      start_subscriber(dir, nodes[1]->url(), kSubject, outputs(dir, "a", {"--frames", "50"}), "a");
  auto b =
      start_subscriber(dir, nodes[2]->url(), kSubject, outputs(dir, "b", {"--frames", "50"}), "b");
  ASSERT_EQ(a->wait(60), 0) << a->log();
  ASSERT_EQ(b->wait(60), 0) << b->log();
  const Received ra = result(dir, "a"), rb = result(dir, "b");
  for (const Received* r : {&ra, &rb}) {
    EXPECT_EQ(json_number(r->json, "frames"), 50);
    EXPECT_EQ(json_number(r->json, "messages_lost"), 0);
    EXPECT_EQ(json_number(r->json, "sessions"), 1);
  }
  EXPECT_EQ(json_number(ra.json, "preamble_bytes"), json_number(rb.json, "preamble_bytes"));
  EXPECT_GT(expect_same_frames(ra, rb), 20u);
}

// An encoder started while its cluster has no quorum yet (one node of three up) waits for
// JetStream instead of failing, and publishes once the other two nodes join.
TEST(Nats, PublisherWaitsForAClusterStillFormingItsQuorum) {
  const std::string dir = fresh_dir();
  const std::vector<int> cp = free_tcp_ports(3);
  ASSERT_EQ(cp.size(), 3u);
  std::vector<std::unique_ptr<NatsServer>> nodes;
  nodes.push_back(cluster_node(dir, cp, 0));
  // Without a quorum the node never reports healthy, but its client port is open.
  ASSERT_TRUE(nodes[0]->wait_listening(30)) << nodes[0]->child().log();
  const std::string url = nodes[0]->url();
  std::vector<std::string> argv = {FAPSTREAM_ENCODER_EXE, "--publish", url, "--subject", kSubject};
  argv.insert(argv.end(), kLiveFace.begin(), kLiveFace.end());
  Child enc(argv, dir + "/enc.log");
  wait_until(
      [&] { return !enc.running() || enc.log().find("JetStream not ready") != std::string::npos; },
      30);
  ASSERT_TRUE(enc.running()) << enc.log();
  ASSERT_NE(enc.log().find("JetStream not ready"), std::string::npos) << enc.log();
  for (int i = 1; i < 3; ++i) nodes.push_back(cluster_node(dir, cp, i));
  for (auto& n : nodes) ASSERT_TRUE(n->wait_ready(60)) << n->child().log();
  wait_until(
      [&] { return !enc.running() || enc.log().find("stored (SessionInfo") != std::string::npos; },
      60);
  ASSERT_TRUE(enc.running()) << enc.log();
  auto a =
      start_subscriber(dir, nodes[2]->url(), kSubject, outputs(dir, "a", {"--frames", "30"}), "a");
  ASSERT_EQ(a->wait(60), 0) << a->log() << enc.log();
  const Received ra = result(dir, "a");
  EXPECT_EQ(json_number(ra.json, "frames"), 30);
  EXPECT_EQ(json_number(ra.json, "messages_lost"), 0);
  EXPECT_EQ(json_number(ra.json, "sessions"), 1);
}

}  // namespace
}  // namespace fapstream::e2e
