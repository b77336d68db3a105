// The decoder's modes, called by decoder/main.cpp. Each returns the process exit code and
// throws fapstream::Error for bad input.
#pragma once
#include <string_view>

#include "fapstream/decoder/options.hpp"

namespace fapstream {

// Parses "WxH" (each 16..8192) into o.width/o.height. Throws Error naming the flag.
void parse_size(std::string_view text, DecoderOptions& o);

}  // namespace fapstream
