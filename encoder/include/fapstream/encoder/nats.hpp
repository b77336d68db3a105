// serve/nats (fapstream_nats): `encoder --publish nats://HOST:PORT[,...] --subject NAME`, the
// NATS publisher as a hub Transport. It is one viewer of the hub (a Link that sends a higher-mode
// Hello with --token), so the stream's timeline, intra refresh and fan-out stay the hub's; the
// link turns what the hub writes to it into NATS messages (layout: protocol/nats_wire.hpp,
// docs/protocol.md §5):
//   - SessionInfo and the preamble (Model, Fdps, Fat) go to a JetStream stream that keeps the
//     last message per subject (NAME.session, NAME.preamble.K; chunked to the server's
//     max_payload), published synchronously before the first frame, and again after every
//     reconnect;
//   - FapFrame, EndOfStream and Error go to NAME as core NATS messages (no storage), each in a
//     10-byte envelope: session id, sequence number (a subscriber counts gaps as lost), intra
//     flag (where a joiner enters);
//   - while the connection is down (nats-server restarting), frames are not buffered: they are
//     counted as dropped, their sequence numbers stay used, so subscribers count them as lost.
// The library's callbacks run on its threads; they only post to the hub's io_context.
#pragma once
#include <memory>

#include "fapstream/encoder/hub.hpp"
#include "fapstream/encoder/options.hpp"

namespace fapstream {

// The --publish transport (o.publish and o.subject are checked by check_encoder_options).
// open() connects (throws Error("--publish ...") when the server cannot be reached within 5 s
// or has no JetStream) and creates or updates the stream FAPSTREAM_<NAME>; accept() adopts the
// one link. Reconnects forever after a lost connection.
std::unique_ptr<Transport> make_nats_transport(const EncoderOptions& o);

}  // namespace fapstream
