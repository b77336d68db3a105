#include <charconv>
#include <string>

#include "fapstream/common/error.hpp"
#include "fapstream/decoder/app.hpp"

namespace fapstream {

void parse_size(std::string_view text, DecoderOptions& o) {
  const auto x = text.find('x');
  int w = 0, h = 0;
  bool ok = x != std::string_view::npos;
  if (ok) {
    auto r1 = std::from_chars(text.data(), text.data() + x, w);
    auto r2 = std::from_chars(text.data() + x + 1, text.data() + text.size(), h);
    ok = r1.ec == std::errc{} && r1.ptr == text.data() + x && r2.ec == std::errc{} &&
         r2.ptr == text.data() + text.size();
  }
  if (!ok || w < 16 || h < 16 || w > 8192 || h > 8192)
    throw Error("--size '" + std::string(text) + "': expected WxH with each side in 16..8192");
  o.width = w;
  o.height = h;
}

}  // namespace fapstream
