// play_fap: plays a standard MPEG-4 .fap file on the built-in face (or on a model folder
// written by `encoder --extract`) with fapstream::decoder, and hands every deformed frame to
// its own "renderer", which here only measures how far the face moved.
//
//   play_fap FILE.fap [MODEL_DIR]
//
// Prints one line: frames=N vertices=V max_move_es0=D, where D is the largest distance any
// vertex moved from the neutral face over the clip, in units of the model's ES0 (eye
// separation). Exit status 0, or 1 with the error on stderr.
#include <algorithm>
#include <cstdio>
#include <exception>
#include <span>
#include <string>

#include <glm/geometric.hpp>

#include "fapstream/common/builtin_face.hpp"
#include "fapstream/common/face_model.hpp"
#include "fapstream/common/fap_file.hpp"
#include "fapstream/decoder/deform.hpp"

namespace {

// Stands in for the program's own renderer: it would upload `positions` and `normals` to its
// vertex buffers; here it keeps the largest displacement from the neutral pose.
struct MyRenderer {
  const fapstream::FaceModel& model;
  double max_move = 0;
  void draw(std::span<const glm::vec3> positions, std::span<const glm::vec3> /*normals*/) {
    for (std::size_t v = 0; v < positions.size(); ++v)
      max_move = std::max(max_move, double(glm::distance(positions[v], model.mesh.positions[v])));
  }
};

}  // namespace

int main(int argc, char** argv) {
  if (argc < 2 || argc > 3) {
    std::fprintf(stderr, "usage: play_fap FILE.fap [MODEL_DIR]\n");
    return 1;
  }
  try {
    const fapstream::FapSequence seq = fapstream::read_fap_file(argv[1]);
    const fapstream::FaceModel model =
        argc == 3 ? fapstream::load_model_dir(argv[2]) : fapstream::make_builtin_face().model;
    fapstream::FaceAnimator animator(model);
    MyRenderer renderer{model};
    for (std::size_t i = 0; i < seq.frames.size(); ++i) {
      const bool has_t = seq.head_translation.size() == seq.frames.size();
      animator.update(seq.frames[i], has_t ? &seq.head_translation[i] : nullptr);
      renderer.draw(animator.positions(), animator.normals());
    }
    std::printf("frames=%zu vertices=%zu max_move_es0=%.4f\n", seq.frames.size(),
                model.mesh.vertex_count(), renderer.max_move / model.fapu.ES0);
    return 0;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "play_fap: %s\n", e.what());
    return 1;
  }
}
