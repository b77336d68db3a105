#include "fapstream/common/fap_table.hpp"

#include <stdexcept>
#include <string>

namespace fapstream {
namespace {

constexpr FapInfo kTable[kNumFaps] = {
#include "fap_table_data.inc"
};

// First FAP number of each group, with a sentinel (fap-coding.md 1.3).
constexpr int kGroupFirst[kNumFapGroups + 1] = {1, 3, 19, 31, 39, 43, 48, 51, 61, 65, 69};

}  // namespace

std::span<const FapInfo, kNumFaps> fap_table() {
  return std::span<const FapInfo, kNumFaps>(kTable);
}

const FapInfo& fap_info(int number) {
  if (number < 1 || number > kNumFaps)
    throw std::out_of_range("FAP number " + std::to_string(number));
  return kTable[number - 1];
}

glm::vec3 fap_direction(int number) {
  const auto& d = fap_info(number).direction;
  return {d[0], d[1], d[2]};
}

int fap_group_first(int group) {
  if (group < 1 || group > kNumFapGroups)
    throw std::out_of_range("FAP group " + std::to_string(group));
  return kGroupFirst[group - 1];
}

int fap_group_size(int group) {
  fap_group_first(group);  // range check
  return kGroupFirst[group] - kGroupFirst[group - 1];
}

std::string_view fapu_name(Fapu u) {
  switch (u) {
    case Fapu::kIRISD:
      return "IRISD";
    case Fapu::kES:
      return "ES";
    case Fapu::kENS:
      return "ENS";
    case Fapu::kMNS:
      return "MNS";
    case Fapu::kMW:
      return "MW";
    case Fapu::kAU:
      return "AU";
    case Fapu::kNone:
      break;
  }
  return "none";
}

}  // namespace fapstream
