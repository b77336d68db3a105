// ARKit name matching (arkit.hpp). The canonical list is the Live Link packet's (ARKit's enum
// order), so the project keeps one list of the 52 names.
#include "fapstream/encoder/arkit.hpp"

#include <cctype>
#include <string>

#include "fapstream/encoder/livelink_packet.hpp"

namespace fapstream {
namespace {

std::string squash(std::string_view s) {
  std::string out;
  for (char c : s)
    if (std::isalnum(static_cast<unsigned char>(c)))
      out.push_back(static_cast<char>(std::tolower(static_cast<unsigned char>(c))));
  return out;
}

bool ends_with(std::string_view s, std::string_view suffix) {
  return s.size() > suffix.size() && s.substr(s.size() - suffix.size()) == suffix;
}

}  // namespace

std::string_view arkit_shape_name(int shape) {
  if (shape < 0 || shape >= kArkitShapeCount) return {};
  return livelink_packet_value_names()[static_cast<std::size_t>(shape)];
}

ArkitMatch match_arkit_name(std::string_view name) {
  if (const auto cut = name.find_last_of(".:");
      cut != std::string_view::npos && cut + 2 < name.size())
    name = name.substr(cut + 1);
  const std::string key = squash(name);
  if (key.empty()) return {};
  // 1. The whole name (any case, separators dropped): "eyeblinkleft", "jawleft", "tongueout".
  for (int s = 0; s < kArkitShapeCount; ++s)
    if (squash(arkit_shape_name(s)) == key) return {s, 0};
  // 2. A short side suffix: "eyeBlink_L", "mouthSmile.R", "browDown_l".
  std::string lower;
  for (char c : name)
    lower.push_back(static_cast<char>(std::tolower(static_cast<unsigned char>(c))));
  int side = 0;
  std::string stem;
  for (const auto& [suffix, s] :
       {std::pair{"_left", 1}, std::pair{"_right", -1}, std::pair{"_l", 1}, std::pair{"_r", -1},
        std::pair{".l", 1}, std::pair{".r", -1}, std::pair{"-l", 1}, std::pair{"-r", -1},
        std::pair{" l", 1}, std::pair{" r", -1}})
    if (ends_with(lower, suffix)) {
      side = s;
      stem = squash(name.substr(0, name.size() - std::string_view(suffix).size()));
      break;
    }
  if (side == 0) return {};
  const std::string sided = stem + (side > 0 ? "left" : "right");
  for (int s = 0; s < kArkitShapeCount; ++s)
    if (squash(arkit_shape_name(s)) == sided) return {s, 0};
  // 3. Half of an unsided shape: "browInnerUp_L", "cheekPuff_R".
  for (int s = 0; s < kArkitShapeCount; ++s) {
    const std::string canon = squash(arkit_shape_name(s));
    if (canon == stem && !ends_with(canon, "left") && !ends_with(canon, "right")) return {s, side};
  }
  return {};
}

}  // namespace fapstream
