#include "fapstream/common/fapu.hpp"

#include <cmath>
#include <string>
#include <vector>

#include "fapstream/common/error.hpp"

namespace fapstream {

double FapuValues::unit(Fapu u) const {
  switch (u) {
    case Fapu::kIRISD:
      return IRISD0 / 1024.0;
    case Fapu::kES:
      return ES0 / 1024.0;
    case Fapu::kENS:
      return ENS0 / 1024.0;
    case Fapu::kMNS:
      return MNS0 / 1024.0;
    case Fapu::kMW:
      return MW0 / 1024.0;
    case Fapu::kAU:
      return kAngleUnit;
    case Fapu::kNone:
      break;
  }
  return 0.0;
}

FapuValues compute_fapus(const FdpPositions& neutral) {
  // Which points each distance needs; docs/mpeg4.md explains the choice of pairs.
  struct Need {
    const char* fapu;
    std::vector<const char*> points;
  };
  const Need needs[] = {{"ES0", {"3.5", "3.6"}},
                        {"IRISD0", {"3.1", "3.3"}},
                        {"ENS0", {"3.5", "3.6", "9.15"}},
                        {"MNS0", {"9.15", "2.2"}},
                        {"MW0", {"8.3", "8.4"}}};
  std::vector<std::string> missing, affected;
  for (const Need& n : needs) {
    bool any = false;
    for (const char* p : n.points)
      if (!neutral.get(p)) {
        any = true;
        bool listed = false;
        for (const auto& m : missing) listed = listed || m == p;
        if (!listed) missing.emplace_back(p);
      }
    if (any) affected.emplace_back(n.fapu);
  }
  if (!missing.empty()) {
    std::string msg = "FAPU: missing FDPs ";
    for (std::size_t i = 0; i < missing.size(); ++i) msg += (i ? ", " : "") + missing[i];
    msg += " (needed for ";
    for (std::size_t i = 0; i < affected.size(); ++i) msg += (i ? ", " : "") + affected[i];
    throw Error(msg + ")");
  }
  auto p = [&](const char* id) { return *neutral.get(id); };
  FapuValues f;
  f.ES0 = double(p("3.5").x) - p("3.6").x;
  f.IRISD0 = double(p("3.1").y) - p("3.3").y;
  // The right eye, when mapped, halves the effect of one badly placed eyelid point.
  if (neutral.get("3.2") && neutral.get("3.4"))
    f.IRISD0 = 0.5 * (f.IRISD0 + (double(p("3.2").y) - p("3.4").y));
  f.ENS0 = 0.5 * (double(p("3.5").y) + p("3.6").y) - p("9.15").y;
  f.MNS0 = double(p("9.15").y) - p("2.2").y;
  f.MW0 = double(p("8.3").x) - p("8.4").x;
  const std::pair<const char*, double> got[] = {{"ES0 (3.5.x - 3.6.x)", f.ES0},
                                                {"IRISD0 (3.1.y - 3.3.y)", f.IRISD0},
                                                {"ENS0 (mean 3.5/3.6 y - 9.15.y)", f.ENS0},
                                                {"MNS0 (9.15.y - 2.2.y)", f.MNS0},
                                                {"MW0 (8.3.x - 8.4.x)", f.MW0}};
  for (const auto& [name, v] : got)
    if (!(v > 0) || !std::isfinite(v))
      throw Error(std::string("FAPU: ") + name + " = " + std::to_string(v) +
                  " is not positive (is the face in the MPEG-4 head frame: +x face-left, +y up?)");
  return f;
}

}  // namespace fapstream
