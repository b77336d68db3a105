// FAP values per frame and a sequence of them.
#pragma once
#include <array>
#include <bitset>
#include <cstdint>
#include <string>
#include <vector>

#include <glm/vec3.hpp>

#include "fapstream/common/fap_table.hpp"

namespace fapstream {

struct Viseme {                           // FAP 1
  std::uint8_t select1 = 0, select2 = 0;  // 0..14
  std::uint8_t blend = 0;                 // 0..63
  std::uint8_t def = 0;                   // flag
  auto operator<=>(const Viseme&) const = default;
};

struct Expression {                          // FAP 2
  std::uint8_t select1 = 0, intensity1 = 0;  // 0..6, 0..63
  std::uint8_t select2 = 0, intensity2 = 0;
  std::uint8_t init_face = 0, def = 0;  // flags
  auto operator<=>(const Expression&) const = default;
};

// One frame. value[n-1] is FAP n in its own unit (FAPU for translations, AU for rotations);
// it is meaningful only where mask[n-1] is set. value[0] and value[1] are unused: FAPs 1
// and 2 live in `viseme` / `expression`.
struct FapFrame {
  std::bitset<kNumFaps> mask;
  std::array<float, kNumFaps> value{};
  Viseme viseme;
  Expression expression;

  bool has(int fap) const { return mask.test(static_cast<std::size_t>(fap - 1)); }
  float get(int fap) const { return value[static_cast<std::size_t>(fap - 1)]; }
  void set(int fap, float v) {
    mask.set(static_cast<std::size_t>(fap - 1));
    value[static_cast<std::size_t>(fap - 1)] = v;
  }
  void clear(int fap) {
    mask.reset(static_cast<std::size_t>(fap - 1));
    value[static_cast<std::size_t>(fap - 1)] = 0.f;
  }
};

struct FapSequence {
  std::string name = "fapstream";  // one token, no spaces (the .fap header's name)
  double fps = 25.0;
  std::vector<FapFrame> frames;
  // Optional non-standard head-translation channel: empty, or one vector per frame, in
  // model units, added after the head rotation (see docs/fat.md).
  std::vector<glm::vec3> head_translation;
};

}  // namespace fapstream
