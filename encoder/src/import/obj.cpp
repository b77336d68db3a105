// OBJ + point cache, OBJ sequences, the built-in face, and the importer dispatch.
#include <algorithm>
#include <cctype>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <string>
#include <string_view>
#include <vector>

#include "fapstream/common/error.hpp"
#include "fapstream/common/files.hpp"
#include "fapstream/common/obj.hpp"
#include "fapstream/common/pc2.hpp"
#include "fapstream/common/progress.hpp"
#include "fapstream/encoder/import.hpp"

namespace fapstream {
namespace {

bool ends_with_ci(std::string_view s, std::string_view suffix) {
  if (s.size() < suffix.size()) return false;
  for (std::size_t i = 0; i < suffix.size(); ++i)
    if (std::tolower(static_cast<unsigned char>(s[s.size() - suffix.size() + i])) != suffix[i])
      return false;
  return true;
}

bool wildcard_match(std::string_view pat, std::string_view s) {
  std::size_t p = 0, i = 0, star = std::string_view::npos, mark = 0;
  while (i < s.size()) {
    if (p < pat.size() && (pat[p] == '?' || pat[p] == s[i])) {
      ++p;
      ++i;
    } else if (p < pat.size() && pat[p] == '*') {
      star = p++;
      mark = i;
    } else if (star != std::string_view::npos) {
      p = star + 1;
      i = ++mark;
    } else
      return false;
  }
  while (p < pat.size() && pat[p] == '*') ++p;
  return p == pat.size();
}

// Natural order: digit runs compare by value, so frame_2 < frame_10.
bool natural_less(const std::string& a, const std::string& b) {
  std::size_t i = 0, j = 0;
  while (i < a.size() && j < b.size()) {
    if (std::isdigit(static_cast<unsigned char>(a[i])) &&
        std::isdigit(static_cast<unsigned char>(b[j]))) {
      std::size_t i2 = i, j2 = j;
      while (i2 < a.size() && std::isdigit(static_cast<unsigned char>(a[i2]))) ++i2;
      while (j2 < b.size() && std::isdigit(static_cast<unsigned char>(b[j2]))) ++j2;
      std::string_view da(a.data() + i, i2 - i), db(b.data() + j, j2 - j);
      while (da.size() > 1 && da[0] == '0') da.remove_prefix(1);
      while (db.size() > 1 && db[0] == '0') db.remove_prefix(1);
      if (da.size() != db.size()) return da.size() < db.size();
      if (da != db) return da < db;
      i = i2;
      j = j2;
    } else {
      if (a[i] != b[j]) return a[i] < b[j];
      ++i;
      ++j;
    }
  }
  return a.size() - i < b.size() - j;
}

// The structural statements of an OBJ (v count, f/o/g lines) with their line numbers, to
// name the first line where two files' topologies part.
struct Structure {
  std::vector<std::pair<std::string, std::size_t>> items;  // (normalised statement, line)
};
Structure obj_structure(std::string_view text) {
  Structure s;
  std::size_t line = 0, pos = 0, vcount = 0;
  while (pos <= text.size()) {
    std::size_t end = text.find('\n', pos);
    if (end == std::string_view::npos) end = text.size();
    std::string_view l = text.substr(pos, end - pos);
    ++line;
    pos = end + 1;
    while (!l.empty() && std::isspace(static_cast<unsigned char>(l.front()))) l.remove_prefix(1);
    while (!l.empty() && std::isspace(static_cast<unsigned char>(l.back()))) l.remove_suffix(1);
    if (l.size() >= 2 && l[0] == 'v' && std::isspace(static_cast<unsigned char>(l[1]))) {
      s.items.emplace_back("v " + std::to_string(vcount++), line);
    } else if (l.size() >= 2 && (l[0] == 'f' || l[0] == 'o' || l[0] == 'g') &&
               std::isspace(static_cast<unsigned char>(l[1]))) {
      std::string norm;  // f corners reduced to their vertex index, whitespace collapsed
      bool in_space = false, skip = false;
      for (char c : l) {
        if (std::isspace(static_cast<unsigned char>(c))) {
          in_space = true;
          skip = false;
          continue;
        }
        if (in_space) {
          norm += ' ';
          in_space = false;
        }
        if (l[0] == 'f' && c == '/') skip = true;
        if (!skip) norm += c;
      }
      s.items.emplace_back(norm, line);
    }
    if (end == text.size()) break;
  }
  return s;
}

}  // namespace

AnimatedMesh import_obj_cache(const std::string& obj_path, const std::string& cache_path,
                              double fps) {
  AnimatedMesh out;
  out.mesh = read_obj(obj_path);
  PointCache cache;
  double own_fps = 0;
  if (ends_with_ci(cache_path, ".mdd")) {
    const std::vector<std::uint8_t> bytes = read_binary_file(cache_path);
    cache = parse_mdd(bytes, cache_path);
    // MDD stores time stamps (seconds) after the counts: use their rate when regular.
    const std::uint32_t n = cache.samples();
    if (n >= 2 && bytes.size() >= 8 + 4 * std::size_t{n}) {
      auto time = [&](std::size_t i) {
        const std::uint8_t* p = bytes.data() + 8 + 4 * i;
        const std::uint32_t u = (std::uint32_t{p[0]} << 24) | (std::uint32_t{p[1]} << 16) |
                                (std::uint32_t{p[2]} << 8) | p[3];
        float f;
        static_assert(sizeof f == 4);
        std::memcpy(&f, &u, 4);
        return static_cast<double>(f);
      };
      // Blender writes the rest pose first, often with a time equal to the next one's: skip it.
      const double step = (time(n - 1) - time(1)) / static_cast<double>(n > 2 ? n - 2 : 1);
      if (step > 0 && std::isfinite(step) && 1 / step <= 1000) own_fps = 1 / step;
    }
  } else {
    cache = read_pc2(cache_path);
  }
  if (cache.points != out.mesh.vertex_count())
    throw Error(cache_path + ": the cache has " + std::to_string(cache.points) + " points but " +
                obj_path + " has " + std::to_string(out.mesh.vertex_count()) + " vertices");
  if (cache.samples() == 0) throw Error(cache_path + ": the cache has no samples");
  out.frames = std::move(cache.positions);
  out.fps = fps > 0 ? fps : (own_fps > 0 ? own_fps : 30.0);
  return out;
}

AnimatedMesh import_obj_sequence(const std::string& pattern, double fps) {
  namespace fs = std::filesystem;
  const fs::path pat(pattern);
  const std::string name_pat = pat.filename().string();
  const fs::path dir = pat.has_parent_path() ? pat.parent_path() : fs::path(".");
  if (dir.string().find_first_of("*?") != std::string::npos)
    throw Error(pattern + ": wildcards are only allowed in the file name");
  std::vector<std::string> files;
  std::error_code ec;
  for (fs::directory_iterator it(dir, ec), end; !ec && it != end; it.increment(ec)) {
    const std::string n = it->path().filename().string();
    if (wildcard_match(name_pat, n) && it->is_regular_file()) files.push_back(n);
  }
  if (ec) throw Error(pattern + ": cannot list " + dir.string() + ": " + ec.message());
  if (files.empty()) throw Error(pattern + ": no file matches");
  std::sort(files.begin(), files.end(), natural_less);

  AnimatedMesh out;
  out.fps = fps > 0 ? fps : 30.0;
  const std::string first = (dir / files[0]).string();
  const std::string first_text = read_text_file(first);
  out.mesh = parse_obj(first_text, first);
  const Structure ref = obj_structure(first_text);
  const std::size_t nv = out.mesh.vertex_count();
  if (nv == 0) throw Error(first + ": no vertices");
  if (files.size() > ((std::size_t{1} << 33) / 12) / nv) throw Error(pattern + ": too many frames");
  out.frames.resize(files.size() * nv);
  Progress progress("reading OBJ sequence", files.size());
  for (std::size_t f = 0; f < files.size(); ++f) {
    const std::string file = (dir / files[f]).string();
    const std::string text = f == 0 ? first_text : read_text_file(file);
    Mesh m = f == 0 ? out.mesh : parse_obj(text, file);
    if (f > 0 && (m.vertex_count() != nv || m.triangles != out.mesh.triangles ||
                  m.submeshes.size() != out.mesh.submeshes.size())) {
      const Structure s = obj_structure(text);
      const std::size_t n = std::min(s.items.size(), ref.items.size());
      for (std::size_t i = 0; i < n; ++i)
        if (s.items[i].first != ref.items[i].first)
          fail_at(file, s.items[i].second,
                  "topology differs from " + first + " (line " +
                      std::to_string(ref.items[i].second) + ")");
      if (s.items.size() > n) fail_at(file, s.items[n].second, "extra statement, not in " + first);
      throw Error(file + ": ends early: topology differs from " + first + " (line " +
                  std::to_string(n < ref.items.size() ? ref.items[n].second : 0) + ")");
    }
    std::copy(m.positions.begin(), m.positions.end(),
              out.frames.begin() + static_cast<std::ptrdiff_t>(f * nv));
    progress.update(f + 1);
  }
  return out;
}

AnimatedMesh import_animated(const std::string& input, const std::string& cache, double fps,
                             const std::vector<std::string>& meshes) {
  if (ends_with_ci(input, ".gltf") || ends_with_ci(input, ".glb"))
    return import_gltf(input, fps, meshes);
  if (!meshes.empty()) throw Error("--meshes applies to glTF inputs only");
  if (input.find_first_of("*?") != std::string::npos) return import_obj_sequence(input, fps);
  if (ends_with_ci(input, ".obj")) {
    if (cache.empty()) {
      // A single OBJ is a one-frame animation: enough for a neutral model, no FAT.
      AnimatedMesh out;
      out.mesh = read_obj(input);
      out.frames = out.mesh.positions;
      out.fps = fps > 0 ? fps : 30.0;
      return out;
    }
    return import_obj_cache(input, cache, fps);
  }
  throw Error(input +
              ": unknown input type (expected .gltf, .glb, .obj or a 'frame_*.obj' pattern)");
}

AnimatedMesh builtin_animated(const BuiltinFace& face, const FapSequence& performance) {
  AnimatedMesh out;
  out.mesh = face.model.mesh;
  to_world(face, out.mesh.positions);
  const std::size_t nv = out.mesh.vertex_count();
  out.fps = performance.fps;
  out.frames.resize(performance.frames.size() * nv);
  for (std::size_t f = 0; f < performance.frames.size(); ++f) {
    std::span<glm::vec3> dst = out.frame(f);
    const glm::vec3* tr =
        f < performance.head_translation.size() ? &performance.head_translation[f] : nullptr;
    pose_builtin_face(face, performance.frames[f], tr, dst);
    to_world(face, dst);
  }
  return out;
}

}  // namespace fapstream
