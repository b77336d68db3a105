// `decoder --subscribe nats://HOST:PORT[,...] --subject NAME [--lower]` (fapstream_client_nats,
// the only decoder code that links libnats): plays a face the encoder publishes on NATS
// (encoder --publish; layout: protocol/nats_wire.hpp, docs/protocol.md §5). Same sinks, same
// --save-fap, same stats JSON as --connect (receiver.hpp), with transport "nats" and these
// counters: messages_lost, garbage_messages, foreign_messages, slow_consumer,
// frames_waiting_intra, sessions, nats_reconnects.
//
//   - fetches the latest manifest (SessionInfo, preamble chunk count and CRC) and, in higher
//     mode, the preamble chunks from JetStream; enters at the next intra frame;
//   - a message on NAME that is not one valid enveloped fapstream message is counted
//     (garbage_messages) and dropped; so is a valid one of another session (foreign_messages)
//     unless the stored manifest says that session is the encoder's new one: then it switches
//     (encoder restart) without restarting;
//   - a gap in the envelope sequence (the NATS server restarted, or we were a slow consumer)
//     is counted in messages_lost; inter frames after it are dropped until the next intra
//     frame (frames_waiting_intra), so every frame decoded equals the encoder's;
//   - more than --max-pending messages received but not yet decoded: we are a slow consumer
//     (said on stderr, counted), the excess is dropped and play resumes at the next intra;
//     the library's own slow-consumer report is handled the same way;
//   - the client reconnects by itself (forever, every 250 ms); no frame of any session for
//     kSubscribeIdleTimeoutSeconds fails the run; --frames N, EndOfStream, SIGINT / SIGTERM end
//     it (exit 0).
// Errors (server unreachable at start, bad options, a new session with another model) throw
// Error naming --subscribe; stats and --save-fap are still written for the frames received.
#pragma once
#include "fapstream/decoder/options.hpp"

namespace fapstream {

inline constexpr double kSubscribeIdleTimeoutSeconds = 30.0;

int run_subscribe(const DecoderOptions& o);

}  // namespace fapstream
