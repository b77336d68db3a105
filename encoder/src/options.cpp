#include <string>

#include "fapstream/common/error.hpp"
#include "fapstream/encoder/app.hpp"
#include "fapstream/protocol/nats_wire.hpp"

namespace fapstream {

void check_encoder_options(const EncoderOptions& o) {
  auto ends_with = [](const std::string& s, const char* suffix) {
    const std::string t(suffix);
    return s.size() >= t.size() && s.compare(s.size() - t.size(), t.size(), t) == 0;
  };
  if (!o.cache.empty() && !ends_with(o.input, ".obj"))
    throw Error("--cache needs an OBJ --input (got '" + o.input + "')");
  if (!o.weights.empty() && !(ends_with(o.input, ".glb") || ends_with(o.input, ".gltf")))
    throw Error("--weights needs a glTF --input (got '" + o.input + "')");
  if ((o.fat_source == "shapes" || o.fat_source == "both") &&
      !(ends_with(o.input, ".glb") || ends_with(o.input, ".gltf")))
    throw Error("--fat-source " + o.fat_source + " needs a glTF --input with morph targets (got '" +
                o.input + "')");
  if (!o.input.empty() && !o.fap_file.empty())
    throw Error("--input and --fap are alternatives: give one");
  // --input without --fdp places the FDPs itself (--fdp auto, fdp_auto.hpp); --livelink
  // --model DIR: the FDPs come with the model (DIR/face.fdp).
  if (!o.input.empty() && o.fdp.empty() && !o.livelink.empty() && o.model_dir.empty())
    throw Error("--livelink --input needs --fdp (a map, or auto) or --model DIR");
  if (o.vertices < 2000 || o.vertices > 400000)
    throw Error("--vertices " + std::to_string(o.vertices) + " is outside 2000..400000");
  if (!(o.seconds > 0) || o.seconds > 3600) throw Error("--seconds must be in (0, 3600]");
  if (o.fps < 0 || o.fps > 1000) throw Error("--fps must be in (0, 1000]");
  if (o.intra_period_s <= 0) throw Error("--intra-period must be positive");
  if (o.max_clients < 1) throw Error("--max-clients must be at least 1");
  if (o.send_buffer != 0 && (o.send_buffer < 4096 || o.send_buffer > (64 << 20)))
    throw Error("--send-buffer must be 0 (kernel default) or 4096..67108864 bytes");
  if (o.live_wait < 1 || o.live_wait > o.max_clients)
    throw Error("--live-wait must be 1..--max-clients (" + std::to_string(o.max_clients) +
                "), got " + std::to_string(o.live_wait));
  if (o.live_wait > 1 && !o.live) throw Error("--live-wait needs --live");
  if (!o.record.empty() && !o.live && o.livelink.empty())
    throw Error("--record needs --live or --livelink (it writes the broadcast timeline)");
  if (o.livelink.empty() && !o.livelink_port_file.empty())
    throw Error("--livelink-port-file needs --livelink");
  if (o.livelink.empty() && o.publish.empty() && !o.subject.empty())
    throw Error("--subject needs --livelink (the phone) or --publish (the NATS subject)");
  if (!o.publish.empty()) {
    parse_nats_urls(o.publish, "--publish");
    // With --livelink too, NAME is both the phone's Live Link subject and the NATS subject
    // (docs/deployment.md): one name per face end to end.
    if (o.subject.empty())
      throw Error("--publish needs --subject NAME: the NATS subject the face is published on");
    check_nats_subject(o.subject, "--subject");
  }
}

}  // namespace fapstream
