// ASCII .fap files (version 2.1), as written by Xface, Greta and the Visage tools.
#pragma once
#include <string>
#include <string_view>

#include "fapstream/common/fap_frame.hpp"

namespace fapstream {

// Parses a .fap file: '#' comments, CRLF or LF, header "<version> <name> <fps> <frames>",
// then per frame a mask line of 68 (or Greta's 69) 0/1 entries and a value line
// "<frame-number> <values of masked FAPs in order>" (FAP 1 takes 4 numbers, FAP 2 six).
// Values may be integers or floats. Versions 2.0 (values / 20, VREng), 2.1 and 2.2 accepted.
// Throws Error("<source>:<line>: <reason>") on anything malformed, including a frame count
// that disagrees with the header or frame numbers that are not 0..n-1 (or relative to the first).
FapSequence parse_fap(std::string_view text, std::string_view source);
FapSequence read_fap_file(const std::string& path);

// Writes version 2.1 with 68 mask entries; values printed as integers when they are
// integral, otherwise as the shortest decimal that reads back as the same float (FAP values
// with fractions: the analysis's, or a transform-coded stream's 1/256 units; for readers that
// expect integers the tools take --fap-integers: whole_units). The head-translation channel is
// written as a '# fapstream-head-translation' comment block after the frames, which other
// readers ignore.
std::string format_fap(const FapSequence& seq);

// `faps` with FAPs 3-68 rounded to whole units (nearest), FAPs 1-2 and the head-translation
// channel as they are: what MPEG-4's integer FAP values (and a reader like Greta's) want.
FapSequence whole_units(const FapSequence& faps);
void write_fap_file(const std::string& path, const FapSequence& seq);  // atomic

}  // namespace fapstream
