// The 68 MPEG-4 Face Animation Parameters as compiled-in data (from shared/mpeg4/fap_table.csv).
//
// Head frame (MPEG-4): right-handed, +x = the face's own left (viewer's right), +y up,
// +z out of the face toward the viewer. FAP numbers are 1-based everywhere in the API;
// arrays indexed by FAP use index (number - 1).
#pragma once
#include <array>
#include <cstdint>
#include <span>
#include <string_view>

#include <glm/vec3.hpp>

namespace fapstream {

inline constexpr int kNumFaps = 68;
inline constexpr int kNumFapGroups = 10;

// The unit a FAP value is counted in. Translation FAPUs are X0/1024 of a neutral-face
// distance (see fapu.hpp); kAU is 1e-5 rad; kNone for the high-level FAPs 1 and 2.
enum class Fapu : std::uint8_t { kNone, kIRISD, kES, kENS, kMNS, kMW, kAU };

// What a positive FAP value does.
enum class FapMotion : std::uint8_t {
  kHighLevel,    // FAP 1 viseme, FAP 2 expression
  kTranslation,  // moves its FDP by value x FAPU along `direction`
  kRotation,     // rotates by value x AU (radians) about `direction` (right-handed)
  kScale,        // pupil dilation (29, 30): growing = positive
  kRoll,         // tongue_roll (47): concave upward = positive
};

struct FapInfo {
  int number;             // 1..68
  std::string_view name;  // ISO name, e.g. "open_jaw"
  int group;              // 1..10
  Fapu fapu;
  FapMotion motion;
  std::array<float, 3> direction;   // unit vector (translation) or rotation axis; 0 otherwise
  bool unidirectional;              // U in the table (3, 14, 41, 42, 47)
  std::string_view direction_word;  // "down", "left", ... as in the ISO table
  std::string_view fdp;             // FDP the FAP moves ("2.1"); "6.3;6.4" for 47; empty if none
  std::string_view related_fdp;     // pupil / 7.1 for the rotation FAPs with no moved FDP
  int quant_step;                   // QP[i] of the predictive coder
  int i_min, i_max;                 // default intra range (quantised table units)
  int p_min, p_max;                 // default inter range
  int twin;                         // left/right counterpart FAP number, 0 if none
};

// All 68 rows, index = number - 1.
std::span<const FapInfo, kNumFaps> fap_table();

// Row for FAP `number` (1..68). Throws std::out_of_range otherwise.
const FapInfo& fap_info(int number);

// Direction (translation) or axis (rotation) as a glm vector; zero for other motions.
glm::vec3 fap_direction(int number);

// First FAP number and size of group 1..10 (groups: 1-2, 3-18, 19-30, 31-38, 39-42,
// 43-47, 48-50, 51-60, 61-64, 65-68). Throws std::out_of_range for a bad group.
int fap_group_first(int group);
int fap_group_size(int group);

// "ES", "IRISD", ... "AU", "none".
std::string_view fapu_name(Fapu u);

}  // namespace fapstream
