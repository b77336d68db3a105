// The encoder's modes, called by encoder/main.cpp. Each returns the process exit code and
// throws fapstream::Error for bad input (main prints it and exits 1).
#pragma once
#include "fapstream/encoder/options.hpp"

namespace fapstream {

// Checks combinations CLI11 cannot (e.g. --cache without an OBJ --input). Throws Error.
void check_encoder_options(const EncoderOptions& o);

// --extract DIR: analyse the input (or the built-in face) and write the model folder,
// anim.fap and report.json (encoder/extract.hpp). Returns 0; throws Error.
int run_extract(const EncoderOptions& o);

}  // namespace fapstream
