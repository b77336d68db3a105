// Where the encoder tests find the Face Cap head (Face Cap by Bannaflak, Niels Jansson), its FDP
// map and the Live Link Face captures (Alexandre Donciu-Julin, MIT): data/ in the repository.
#pragma once
#include <filesystem>
#include <string>

#include <gtest/gtest.h>

#include "temp_dirs.hpp"

namespace fapstream::test_data {

inline const std::string kData = FAPSTREAM_DATA_DIR;
inline const std::string kGlb = kData + "/threejs-facecap/facecap_decoded.glb";
inline const std::string kCsvDir = kData + "/livelinkface-csv/";
inline const std::string kFdp = std::string(FAPSTREAM_SOURCE_DIR) + "/examples/facecap/facecap.fdp";

// An empty folder ::testing::TempDir()/fapstream_<room>_<name> (emptied when it exists),
// removed when the test that made it passes.
inline std::string fresh_temp_dir(const std::string& room, const std::string& name) {
  const std::string d = ::testing::TempDir() + "/fapstream_" + room + "_" + name;
  std::filesystem::remove_all(d);
  std::filesystem::create_directories(d);
  test_temp::remove_when_passed(d);
  return d;
}

}  // namespace fapstream::test_data

// Fails the test (data missing is a broken checkout, not a reason to skip).
#define REQUIRE_FACECAP()                                      \
  if (!std::filesystem::exists(fapstream::test_data::kGlb) ||  \
      !std::filesystem::exists(fapstream::test_data::kCsvDir)) \
  FAIL() << "Face Cap / Live Link data missing under " << fapstream::test_data::kData
