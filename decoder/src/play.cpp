#include "fapstream/decoder/play.hpp"

#include <chrono>
#include <cstdio>

#include "fapstream/common/builtin_face.hpp"
#include "fapstream/common/fap_file.hpp"
#include "fapstream/decoder/deform.hpp"

namespace fapstream {

FaceModel load_decoder_model(const DecoderOptions& o) {
  if (!o.model_dir.empty()) return load_model_dir(o.model_dir);
  return std::move(make_builtin_face(kDecoderBuiltinVertices).model);
}

PlayResult play_sequence(const FaceModel& model, const FapSequence& seq, FrameSink& sink) {
  PlayResult r;
  r.fps = seq.fps > 0 ? seq.fps : 25.0;
  const auto start = std::chrono::steady_clock::now();
  FaceAnimator animator(model);
  FatRangeCounter range(model.fat);
  sink.begin(model, r.fps);
  // The translation channel is used only when it is complete; a partial one is ignored
  // rather than guessed.
  const bool has_translation = seq.head_translation.size() == seq.frames.size();
  for (std::size_t i = 0; i < seq.frames.size(); ++i) {
    range.add(seq.frames[i]);
    animator.update(seq.frames[i], has_translation ? &seq.head_translation[i] : nullptr);
    const FrameStats stats{i, r.fps, 0.0};
    if (!sink.frame(stats, animator.positions(), animator.normals())) {
      r.closed = true;
      break;
    }
    ++r.frames;
  }
  sink.end();
  r.frames_outside_fat_range = range.frames_outside();
  r.fap_most_outside = range.most_often().first;
  r.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  return r;
}

namespace {

int finish(const DecoderOptions& o, const PlayResult& r) {
  if (!o.quiet)
    std::fprintf(stderr, "decoder: played %llu frames at %.2f fps in %.2f s%s\n",
                 static_cast<unsigned long long>(r.frames), r.fps, r.seconds,
                 r.closed ? " (window closed)" : "");
  if (!o.quiet && r.frames_outside_fat_range > 0)
    std::fprintf(stderr,
                 "decoder: %llu of %llu frames have a FAP outside the range the FAT was fitted on "
                 "(most often FAP %d): the model extrapolates there\n",
                 static_cast<unsigned long long>(r.frames_outside_fat_range),
                 static_cast<unsigned long long>(r.frames), r.fap_most_outside);
  return 0;
}

}  // namespace

int run_play(const DecoderOptions& o) {
  FapSequence seq = read_fap_file(o.play);
  const FaceModel model = load_decoder_model(o);
  if (!o.retarget_from.empty()) {
    // Another head's FAPs: its extremes become this model's (docs/retargeting.md).
    const FapRangeMap map(load_model_dir(o.retarget_from).fat, model.fat);
    for (FapFrame& f : seq.frames) map.apply(f);
    // That head's translation is in its own units.
    seq.head_translation.clear();
  }
  auto sink = make_sink(o);
  return finish(o, play_sequence(model, seq, *sink));
}

int run_demo(const DecoderOptions& o) {
  const BuiltinFace face = make_builtin_face(kDecoderBuiltinVertices);
  FapSequence seq = make_builtin_performance(face);
  auto sink = make_sink(o);
  if (!o.model_dir.empty()) {
    // Another model: its own units, so only the FAPs carry over, not the translation.
    seq.head_translation.clear();
    const FaceModel model = load_model_dir(o.model_dir);
    return finish(o, play_sequence(model, seq, *sink));
  }
  return finish(o, play_sequence(face.model, seq, *sink));
}

}  // namespace fapstream
