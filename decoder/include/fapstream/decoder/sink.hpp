// Where decoded frames go: a window, PNG files or OBJ/PLY files. Every producer of frames
// (--play of a .fap file, the network client) drives a FrameSink the same way:
//
//   auto sink = make_sink(options);            // window or dump, by the options
//   sink->begin(model, fps);                   // once, before the first frame
//   FaceAnimator anim(model);                  // deform.hpp: FAPs -> positions + normals
//   for each received FapFrame f:
//     anim.update(f, head_translation_or_null);
//     if (!sink->frame(stats, anim.positions(), anim.normals())) break;  // user closed window
//   sink->end();                               // once; flushes, closes the window
#pragma once
#include <cstdint>
#include <memory>
#include <span>

#include <glm/vec3.hpp>

#include "fapstream/common/face_model.hpp"
#include "fapstream/decoder/options.hpp"

namespace fapstream {

// What the producer knows about the frame it hands over (shown in the window title).
struct FrameStats {
  std::uint64_t frame = 0;  // frame number in the stream (or file), 0-based
  double fps = 0;           // stream frame rate, frames per second
  double kbit_per_s = 0;    // received payload rate, kilobits (1000 bits) per second; 0 for files
};

class FrameSink {
 public:
  virtual ~FrameSink() = default;

  // Called once before any frame. `model` must outlive the sink's use of it (until end());
  // the sink reads its mesh topology, sub-meshes and neutral positions (camera framing).
  // `fps` > 0 is the stream's frame rate. Throws Error when the output cannot be set up
  // (no display, dump folder not creatable, OpenGL context unavailable).
  virtual void begin(const FaceModel& model, double fps) = 0;

  // One frame: `positions` and `normals` have model.mesh.vertex_count() elements each, in the
  // model's vertex order (model units, MPEG-4 head frame; normals unit length). The spans are
  // only read during the call. Returns false when the user closed the window (stop producing);
  // dump sinks always return true. Throws Error when a file cannot be written.
  //
  // Pacing: the window sink blocks so that frames are shown at the `fps` given to begin()
  // (a late frame is shown at once, never queued), and keeps blocking while the user has
  // paused with the space bar (events and redraws continue meanwhile). Dump sinks never wait.
  virtual bool frame(const FrameStats& stats, std::span<const glm::vec3> positions,
                     std::span<const glm::vec3> normals) = 0;

  // Called once after the last frame (also after frame() returned false). Idempotent.
  virtual void end() = 0;

  // Number of frames accepted by frame() so far (the dump file counter).
  virtual std::uint64_t frames_done() const = 0;
};

// The sink the options ask for:
//   - o.dump not empty: writes DIR/frame_000000.<ext>, ... with o.format "png" (offscreen
//     OpenGL at o.width x o.height), "obj" or "ply" (no OpenGL needed);
//   - otherwise a window of o.width x o.height (when o.window is set, or when $DISPLAY or
//     $WAYLAND_DISPLAY is set).
// Throws Error for an unknown format, or when no dump is asked and there is no display.
// Defined in the fapstream_render library (decoder/src/render/), which the decoder
// executable links; the window and PNG dump are created lazily, in begin().
std::unique_ptr<FrameSink> make_sink(const DecoderOptions& o);

}  // namespace fapstream
