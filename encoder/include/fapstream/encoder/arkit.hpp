// ARKit blendshape names as the heads in the wild spell them: Apple's CamelCase
// ("EyeBlinkLeft", Live Link Face), camelCase ("eyeBlinkLeft", Ready Player Me, VRoid),
// Face Cap's side suffixes ("eyeBlink_L"), prefixed names ("blendShape1.eyeBlinkLeft"), and
// artists' splits of the unsided shapes into halves ("browInnerUp_L" / "browInnerUp_R",
// "cheekPuff_L", ICT-FaceKit). Sides are the performer's, as in ARKit.
#pragma once
#include <string_view>

namespace fapstream {

inline constexpr int kArkitShapeCount = 52;

// The canonical name of ARKit shape `shape` (0..51, ARKit's enum order: "EyeBlinkLeft", ...,
// "TongueOut"); empty for an index out of range.
std::string_view arkit_shape_name(int shape);

// What a morph target name stands for.
struct ArkitMatch {
  int shape = -1;  // index for arkit_shape_name, -1 = not an ARKit shape
  // 0: the whole shape; +1 / -1: the performer's left / right half of an unsided shape
  // ("browInnerUp_L" is BrowInnerUp's left half: a drive gives it BrowInnerUp's weight).
  int half = 0;
  bool operator==(const ArkitMatch&) const = default;
};

// Matches `target_name` case-insensitively, ignoring '_', '-', ' ' and any prefix up to the
// last '.' or ':'. A side suffix (_L, _R, .L, .R, Left, Right, _Left, _Right) after a two-word
// stem is the side; after a one-word stem "Left"/"Right" is a direction ("jawLeft" is JawLeft).
ArkitMatch match_arkit_name(std::string_view target_name);

}  // namespace fapstream
