// `encoder --synth-out DIR`: writes the built-in face and its scripted performance as files an
// artist's tool would export, for the analysis to be tested against (docs/synth.md).
#pragma once
#include <string>

#include "fapstream/common/builtin_face.hpp"
#include "fapstream/encoder/options.hpp"

namespace fapstream {

// The unit value of FAP `fap`'s morph target in face.glb: the rig's positive maximum
// (builtin_fap_range). Weight = FAP value / unit value.
float builtin_morph_unit(const BuiltinFace& face, int fap);

// The FAPs that get a morph target in face.glb: supported_faps without 48-50 (ascending).
std::vector<int> builtin_morph_faps(const BuiltinFace& face);

// glTF 2.0 binary of the face rig: nodes "world" (fixed world placement) > "head" (TRS
// animation: head rotation 48-50 and translation about FDP 7.1) > "face" (the mesh, offset by
// -pivot, one morph target per FAP of builtin_morph_faps, weight animation). Primitives
// "skin", "left_eye", "right_eye" share the vertex array; COLOR_0 paints iris and pupil.
// The morph targets linearise the rig (see docs/synth.md). Written atomically; throws Error.
void write_builtin_gltf(const std::string& path, const BuiltinFace& face, const FapSequence& seq);

// Writes DIR/neutral.obj (frame 0, world placement), DIR/anim.pc2 (all frames, world
// placement), DIR/face.fdp, DIR/truth.fap (true FAPs + head translation block) and
// DIR/face.glb, using o.vertices, o.seconds, o.seed and o.fps (25 when 0). Prints each file
// and its size unless o.quiet. Returns 0; throws Error.
int run_synth_out(const EncoderOptions& o);

}  // namespace fapstream
