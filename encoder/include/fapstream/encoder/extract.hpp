// `encoder --extract DIR` and the in-memory extraction other modes (serve) build on.
#pragma once
#include <string>

#include "fapstream/encoder/analysis.hpp"
#include "fapstream/encoder/options.hpp"

namespace fapstream {

// Imports the input named by `o` (or the built-in face when o.input is empty), reads the FDP
// map (o.fdp; the built-in face brings its own) and analyses it. Throws Error.
AnalysisResult extract(const EncoderOptions& o);

// Writes DIR/model.obj, face.fdp, face.fat, face.wrl, anim.fap and report.json (each
// atomically) from `result`. `o` gives the method names for the report.
void write_extraction(const std::string& dir, const AnalysisResult& result,
                      const EncoderOptions& o);

// extract() + write_extraction() into o.extract; prints a summary unless o.quiet. Returns 0.
int run_extract(const EncoderOptions& o);

}  // namespace fapstream
