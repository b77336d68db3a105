#include "fapstream/common/obj.hpp"

#include <string>
#include <vector>

#include "fapstream/common/error.hpp"
#include "fapstream/common/files.hpp"
#include "text_util.hpp"

namespace fapstream {
namespace {

// "'token'" + rest. Built with append(): GCC 12 at -O3 reports a false -Wrestrict inside
// std::string for "'" + std::string(token) (issue #13).
std::string quoted(std::string_view token, const char* rest) {
  std::string s = "'";
  s.append(token).append("'").append(rest);
  return s;
}

}  // namespace

Mesh parse_obj(std::string_view text, std::string_view source) {
  Mesh mesh;
  // Triangles are collected per sub-mesh and concatenated at the end, so faces that appear
  // after a later object's vertices still land in their own sub-mesh's triangle range.
  std::vector<std::vector<Triangle>> tris;
  std::string pending_name;  // from the last o/g line not yet followed by vertices
  bool have_pending = false;
  std::vector<std::string_view> tok;
  std::vector<std::uint32_t> corners;
  text::LineReader lines(text);
  std::string_view line;
  while (lines.next(line)) {
    const std::size_t ln = lines.line_no();
    if (const auto hash = line.find('#'); hash != std::string_view::npos)
      line = line.substr(0, hash);
    text::split(line, tok);
    if (tok.empty()) continue;
    const std::string_view kw = tok[0];
    if (kw == "v") {
      if (tok.size() < 4 || tok.size() > 8)
        fail_at(source, ln,
                "'v' needs x y z (optionally w or r g b), found " + std::to_string(tok.size() - 1) +
                    " numbers");
      glm::vec3 p;
      for (std::size_t i = 1; i < tok.size(); ++i) {
        const auto d = text::to_double(tok[i]);
        if (!d) fail_at(source, ln, quoted(tok[i], " is not a finite number"));
        if (i <= 3) p[static_cast<int>(i - 1)] = static_cast<float>(*d);
      }
      if (mesh.positions.size() >= 0xFFFFFFFFu) fail_at(source, ln, "too many vertices");
      if (have_pending || mesh.submeshes.empty()) {
        SubMesh s;
        s.name = have_pending ? pending_name : "mesh";
        s.first_vertex = static_cast<std::uint32_t>(mesh.positions.size());
        mesh.submeshes.push_back(s);
        tris.emplace_back();
        have_pending = false;
      }
      mesh.positions.push_back(p);
      ++mesh.submeshes.back().vertex_count;
    } else if (kw == "f") {
      if (tok.size() < 4) fail_at(source, ln, "a face needs at least 3 corners");
      corners.clear();
      const auto nv = static_cast<std::int64_t>(mesh.positions.size());
      for (std::size_t i = 1; i < tok.size(); ++i) {
        const std::string_view c = tok[i].substr(0, tok[i].find('/'));
        const auto idx = text::to_int<std::int64_t>(c);
        if (!idx) fail_at(source, ln, quoted(tok[i], " is not a vertex reference"));
        // 1-based, or negative = relative to the vertices read so far (-1 = the last one).
        const std::int64_t abs = *idx > 0 ? *idx - 1 : nv + *idx;
        if (*idx == 0 || abs < 0 || abs >= nv)
          fail_at(source, ln,
                  "vertex index " + std::string(c) + " out of range (" + std::to_string(nv) +
                      " vertices so far)");
        corners.push_back(static_cast<std::uint32_t>(abs));
      }
      const int sub = mesh.submesh_of_vertex(corners[0]);
      for (std::uint32_t c : corners)
        if (mesh.submesh_of_vertex(c) != sub)
          fail_at(source, ln,
                  "face uses vertices of sub-meshes '" + mesh.submeshes[sub].name + "' and '" +
                      mesh.submeshes[mesh.submesh_of_vertex(c)].name + "'");
      triangulate_polygon(corners, tris[sub]);
    } else if (kw == "o" || kw == "g") {
      std::string_view rest = line.substr(line.find(kw) + kw.size());
      rest = text::trim(rest);
      pending_name = rest.empty() ? "unnamed" : std::string(rest);
      have_pending = true;
    }
    // vt, vn, usemtl, s, mtllib, l, ...: not needed for animation.
  }
  for (std::size_t s = 0; s < mesh.submeshes.size(); ++s) {
    mesh.submeshes[s].first_triangle = static_cast<std::uint32_t>(mesh.triangles.size());
    mesh.submeshes[s].triangle_count = static_cast<std::uint32_t>(tris[s].size());
    mesh.triangles.insert(mesh.triangles.end(), tris[s].begin(), tris[s].end());
  }
  return mesh;
}

Mesh read_obj(const std::string& path) { return parse_obj(read_text_file(path), path); }

std::string format_obj(const Mesh& mesh, std::span<const glm::vec3> positions) {
  const std::span<const glm::vec3> pos =
      positions.empty() ? std::span<const glm::vec3>(mesh.positions) : positions;
  if (pos.size() != mesh.positions.size())
    throw Error("format_obj: " + std::to_string(pos.size()) + " positions for a mesh of " +
                std::to_string(mesh.positions.size()) + " vertices");
  std::string out = "# fapstream OBJ: vertex order is significant (FDP indices)\n";
  out.reserve(out.size() + pos.size() * 40 + mesh.triangles.size() * 24);
  char buf[128];
  for (const SubMesh& s : mesh.submeshes) {
    out += "o " + (s.name.empty() ? std::string("unnamed") : s.name) + "\n";
    for (std::uint32_t v = s.first_vertex; v < s.first_vertex + s.vertex_count; ++v) {
      std::snprintf(buf, sizeof buf, "v %.9g %.9g %.9g\n", pos[v].x, pos[v].y, pos[v].z);
      out += buf;
    }
    for (std::uint32_t t = s.first_triangle; t < s.first_triangle + s.triangle_count; ++t) {
      const Triangle& tr = mesh.triangles[t];
      std::snprintf(buf, sizeof buf, "f %u %u %u\n", tr[0] + 1, tr[1] + 1, tr[2] + 1);
      out += buf;
    }
  }
  return out;
}

void write_obj(const std::string& path, const Mesh& mesh, std::span<const glm::vec3> positions) {
  write_file_atomic(path, std::string_view(format_obj(mesh, positions)));
}

}  // namespace fapstream
