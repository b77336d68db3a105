// What --listen streams, and its address parsing (no Asio needed here).
#include <charconv>
#include <string>

#include "fapstream/common/builtin_face.hpp"
#include "fapstream/common/error.hpp"
#include "fapstream/common/fap_file.hpp"
#include "fapstream/encoder/extract.hpp"
#include "fapstream/encoder/serve.hpp"

namespace fapstream {

ServeSource load_serve_source(const EncoderOptions& o) {
  ServeSource src;
  if (!o.input.empty()) {
    // Analyse the input once, then stream the extracted model and FAPs.
    AnalysisResult r = extract(o);
    src.model = std::move(r.model);
    src.faps = std::move(r.faps);
  } else if (!o.fap_file.empty()) {
    src.faps = read_fap_file(o.fap_file);
    if (o.fps > 0) src.faps.fps = o.fps;
    src.model = o.model_dir.empty() ? make_builtin_face(o.vertices, o.seed).model
                                    : load_model_dir(o.model_dir);
  } else {
    BuiltinFace face = make_builtin_face(o.vertices, o.seed);
    const double fps = o.fps > 0 ? o.fps : o.synth_fps;
    src.faps = make_builtin_performance(face, o.seconds, fps, o.seed);
    src.model = std::move(face.model);
  }
  if (src.faps.frames.empty()) throw Error("--listen: the animation has no frames");
  if (!(src.faps.fps > 0)) throw Error("--listen: the animation has no valid frame rate");
  if (!src.faps.head_translation.empty() &&
      src.faps.head_translation.size() != src.faps.frames.size())
    src.faps.head_translation.clear();  // a partial channel cannot be streamed frame by frame
  return src;
}

HostPort parse_listen_address(std::string_view text) {
  HostPort hp{"127.0.0.1", 0};
  std::string_view port_text = text;
  if (!text.empty() && text.front() == '[') {  // [v6]:port
    const auto close = text.find(']');
    if (close == std::string_view::npos || close + 1 >= text.size() || text[close + 1] != ':')
      throw Error("--listen: expected [HOST]:PORT, got '" + std::string(text) + "'");
    hp.host = std::string(text.substr(1, close - 1));
    port_text = text.substr(close + 2);
  } else if (const auto colon = text.rfind(':'); colon != std::string_view::npos) {
    if (colon > 0) hp.host = std::string(text.substr(0, colon));
    port_text = text.substr(colon + 1);
  }
  unsigned value = 0;
  const auto* end = port_text.data() + port_text.size();
  const auto [ptr, ec] = std::from_chars(port_text.data(), end, value);
  if (port_text.empty() || ec != std::errc() || ptr != end || value > 65535)
    throw Error("--listen: bad port '" + std::string(port_text) + "' (expected 0..65535)");
  hp.port = static_cast<std::uint16_t>(value);
  return hp;
}

}  // namespace fapstream
