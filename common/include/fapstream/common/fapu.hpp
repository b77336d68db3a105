// FAP units measured on the neutral face (docs/mpeg4.md gives the point pairs).
#pragma once
#include "fapstream/common/fap_table.hpp"
#include "fapstream/common/fdp_map.hpp"

namespace fapstream {

inline constexpr double kAngleUnit = 1e-5;  // AU in radians

// Neutral-face distances X0 in model units; the FAPU of each is X0 / 1024.
struct FapuValues {
  double ES0 = 0, IRISD0 = 0, ENS0 = 0, MNS0 = 0, MW0 = 0;
  // Model units per FAP value step: X0/1024 for translations, kAngleUnit for kAU, 0 for kNone.
  double unit(Fapu u) const;
  double unit_of_fap(int fap) const { return unit(fap_info(fap).fapu); }
};

// Computes the FAPUs from neutral FDP positions in the MPEG-4 head frame:
//   ES0 = 3.5.x - 3.6.x, IRISD0 = 3.1.y - 3.3.y (right eye 3.2/3.4 averaged in when present),
//   ENS0 = mean(3.5.y, 3.6.y) - 9.15.y, MNS0 = 9.15.y - 2.2.y, MW0 = 8.3.x - 8.4.x.
// Throws Error naming every missing point ("FAPU: missing FDPs 3.5, 9.15 (needed for ES0, ENS0)")
// and any distance that is not positive.
FapuValues compute_fapus(const FdpPositions& neutral);

}  // namespace fapstream
