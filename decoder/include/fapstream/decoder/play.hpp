// `decoder --play FILE.fap` and the demo mode (`decoder --window` / `--dump` alone).
#pragma once
#include <cstdint>

#include "fapstream/common/face_model.hpp"
#include "fapstream/common/fap_frame.hpp"
#include "fapstream/decoder/options.hpp"
#include "fapstream/decoder/sink.hpp"

namespace fapstream {

// Vertex count of the built-in face the decoder uses when no --model is given.
inline constexpr std::uint32_t kDecoderBuiltinVertices = 20000;

// The model to animate: load_model_dir(o.model_dir) when given, else the built-in face
// (make_builtin_face(kDecoderBuiltinVertices)). Throws Error from the loaders.
FaceModel load_decoder_model(const DecoderOptions& o);

struct PlayResult {
  std::uint64_t frames = 0;  // frames handed to the sink
  double fps = 0;
  double seconds = 0;   // wall-clock time of the playback
  bool closed = false;  // the user closed the window before the end
  // Frames with a FAP outside its FAT table's fitted range (FatRangeCounter), and the FAP
  // outside most often (0 = none).
  std::uint64_t frames_outside_fat_range = 0;
  int fap_most_outside = 0;
};

// Plays `seq` on `model` through `sink` (begin, one frame() per FAP frame with the
// missing-FAP rules applied, end). seq.head_translation is used when it has one vector
// per frame.
PlayResult play_sequence(const FaceModel& model, const FapSequence& seq, FrameSink& sink);

// --play: read_fap_file(o.play), load_decoder_model(o), with o.retarget_from each frame mapped
// by FapRangeMap(that folder's FAT, the model's FAT), make_sink(o), play_sequence, then
// "played N frames at F fps in S s" on stderr unless o.quiet. Returns 0.
int run_play(const DecoderOptions& o);

// --window / --dump without --play or --connect: the built-in face's scripted performance
// (make_builtin_performance, 10 s at 25 fps) on the built-in face (or --model, FAPs only).
int run_demo(const DecoderOptions& o);

}  // namespace fapstream
