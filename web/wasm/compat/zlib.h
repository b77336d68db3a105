// The WebAssembly build's stand-in for <zlib.h> (web/wasm/): Debian's emscripten ships no zlib
// (its zlib "port" is downloaded at build time, and this build has no network), and the
// decoder path needs only crc32() from it (the message CRC; the protocol 3 Model and Fat
// payloads use protocol/'s own range coder, no zlib).
#pragma once
#include <cstddef>

typedef unsigned long uLong;
typedef unsigned int uInt;
typedef unsigned char Bytef;
#define Z_NULL 0

// zlib's crc32(): the CRC-32 (polynomial 0xEDB88320, reflected) of buf[0..len) continuing
// `crc`; crc32(0, Z_NULL, 0) == 0.
uLong crc32(uLong crc, const Bytef* buf, uInt len);
