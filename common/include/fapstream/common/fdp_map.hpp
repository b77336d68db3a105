// Which model vertex is each Face Definition Point (our FDP map file format, docs/formats.md).
#pragma once
#include <cstdint>
#include <optional>
#include <span>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include <glm/vec3.hpp>

#include "fapstream/common/fdp.hpp"

namespace fapstream {

struct FdpMap {
  // (point, 0-based index into the model's merged vertex array), in file order, unique ids.
  std::vector<std::pair<FdpId, std::uint32_t>> points;

  std::optional<std::uint32_t> vertex(FdpId id) const;
  std::optional<std::uint32_t> vertex(std::string_view id) const;  // "2.1"
  void set(FdpId id, std::uint32_t vertex);                        // insert or replace
};

// Text format: UTF-8, '#' starts a comment, blank lines ignored, one "<fdp-id> <vertex-index>"
// per line. Throws Error("<source>:<line>: <reason>") on a malformed line, an unknown point,
// a duplicate point, or (when vertex_count > 0) an index >= vertex_count.
FdpMap parse_fdp_map(std::string_view text, std::string_view source, std::size_t vertex_count = 0);
FdpMap read_fdp_map(const std::string& path, std::size_t vertex_count = 0);
std::string format_fdp_map(const FdpMap& map);
void write_fdp_map(const std::string& path, const FdpMap& map);  // atomic (temp + rename)

// Position of every mapped FDP, looked up in `positions`.
struct FdpPositions {
  std::vector<std::pair<FdpId, glm::vec3>> points;
  std::optional<glm::vec3> get(FdpId id) const;
  std::optional<glm::vec3> get(std::string_view id) const;
};
FdpPositions fdp_positions(const FdpMap& map, std::span<const glm::vec3> positions);

}  // namespace fapstream
