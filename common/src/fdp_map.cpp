#include "fapstream/common/fdp_map.hpp"

#include <string>

#include "fapstream/common/error.hpp"
#include "fapstream/common/files.hpp"
#include "text_util.hpp"

namespace fapstream {

std::optional<std::uint32_t> FdpMap::vertex(FdpId id) const {
  for (const auto& [p, v] : points)
    if (p == id) return v;
  return std::nullopt;
}

std::optional<std::uint32_t> FdpMap::vertex(std::string_view id) const {
  const auto parsed = FdpId::parse(id);
  if (!parsed) return std::nullopt;
  return vertex(*parsed);
}

void FdpMap::set(FdpId id, std::uint32_t v) {
  for (auto& [p, old] : points)
    if (p == id) {
      old = v;
      return;
    }
  points.emplace_back(id, v);
}

FdpMap parse_fdp_map(std::string_view text, std::string_view source, std::size_t vertex_count) {
  FdpMap map;
  text::LineReader lines(text);
  std::string_view line;
  std::vector<std::string_view> tok;
  std::vector<std::size_t> line_of;  // first line of each point, for duplicate messages
  while (lines.next(line)) {
    const std::size_t n = lines.line_no();
    if (const auto hash = line.find('#'); hash != std::string_view::npos)
      line = line.substr(0, hash);
    text::split(line, tok);
    if (tok.empty()) continue;
    if (tok.size() != 2)
      fail_at(
          source, n,
          "expected '<fdp-id> <vertex-index>', found " + std::to_string(tok.size()) + " fields");
    const auto id = FdpId::parse(tok[0]);
    if (!id)
      fail_at(source, n,
              "'" + std::string(tok[0]) + "' is not one of the 84 MPEG-4 feature points");
    const auto idx = text::to_int<std::uint32_t>(tok[1]);
    if (!idx)
      fail_at(source, n, "'" + std::string(tok[1]) + "' is not a vertex index (0 .. 4294967295)");
    if (vertex_count > 0 && *idx >= vertex_count)
      fail_at(source, n,
              "vertex index " + std::to_string(*idx) + " out of range (mesh has " +
                  std::to_string(vertex_count) + " vertices)");
    for (std::size_t i = 0; i < map.points.size(); ++i)
      if (map.points[i].first == *id)
        fail_at(
            source, n,
            "point " + id->str() + " repeated (first on line " + std::to_string(line_of[i]) + ")");
    map.points.emplace_back(*id, *idx);
    line_of.push_back(n);
  }
  return map;
}

FdpMap read_fdp_map(const std::string& path, std::size_t vertex_count) {
  return parse_fdp_map(read_text_file(path, std::size_t{1} << 24), path, vertex_count);
}

std::string format_fdp_map(const FdpMap& map) {
  std::string out = "# fapstream FDP map: <fdp-id> <0-based vertex index>\n";
  for (const auto& [id, v] : map.points) out += id.str() + " " + std::to_string(v) + "\n";
  return out;
}

void write_fdp_map(const std::string& path, const FdpMap& map) {
  write_file_atomic(path, std::string_view(format_fdp_map(map)));
}

std::optional<glm::vec3> FdpPositions::get(FdpId id) const {
  for (const auto& [p, pos] : points)
    if (p == id) return pos;
  return std::nullopt;
}

std::optional<glm::vec3> FdpPositions::get(std::string_view id) const {
  const auto parsed = FdpId::parse(id);
  if (!parsed) return std::nullopt;
  return get(*parsed);
}

FdpPositions fdp_positions(const FdpMap& map, std::span<const glm::vec3> positions) {
  FdpPositions out;
  out.points.reserve(map.points.size());
  for (const auto& [id, v] : map.points) {
    if (v >= positions.size())
      throw Error("FDP map: point " + id.str() + " is vertex " + std::to_string(v) +
                  " but the mesh has " + std::to_string(positions.size()) + " vertices");
    out.points.emplace_back(id, positions[v]);
  }
  return out;
}

}  // namespace fapstream
