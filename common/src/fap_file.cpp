#include "fapstream/common/fap_file.hpp"

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <string>
#include <vector>

#include "fapstream/common/error.hpp"
#include "fapstream/common/files.hpp"
#include "text_util.hpp"

namespace fapstream {
namespace {

constexpr std::string_view kHeadTag = "fapstream-head-translation";

// A non-comment, non-blank line with its number.
struct Line {
  std::string_view text;
  std::size_t no;
};

std::uint8_t small_int(std::string_view tok, int max, const char* what, std::string_view source,
                       std::size_t ln) {
  const auto d = text::to_double(tok);
  if (!d || *d != std::floor(*d) || *d < 0 || *d > max)
    fail_at(source, ln,
            std::string(what) + " '" + std::string(tok) + "' is not an integer in 0.." +
                std::to_string(max));
  return static_cast<std::uint8_t>(*d);
}

// Whole values as integers (MPEG-4's FAP values); a fraction (transform-coded FAPs, the
// analysis's own values) as the shortest decimal that reads back as the same float, so a
// .fap written by the decoder holds exactly what it played.
std::string fmt_value(float v) {
  char buf[64];
  if (v == std::nearbyint(v) && std::abs(v) < 1e9f) {
    std::snprintf(buf, sizeof buf, "%.0f", double(v));
    if (std::string_view(buf) == "-0") return "0";
    return buf;
  }
  // The fewest decimals that read back exactly (std::to_chars for float is missing from
  // Emscripten's libc++, which builds this file for the browser page).
  for (int d = 1; d <= 12; ++d) {
    std::snprintf(buf, sizeof buf, "%.*f", d, double(v));
    if (std::strtof(buf, nullptr) == v) return buf;
  }
  std::snprintf(buf, sizeof buf, "%.9g", double(v));
  return buf;
}

}  // namespace

FapSequence parse_fap(std::string_view text, std::string_view source) {
  std::vector<Line> lines;
  std::vector<std::pair<std::string_view, std::size_t>> head_lines;  // our comment channel
  {
    text::LineReader r(text);
    std::string_view l;
    while (r.next(l)) {
      const std::string_view t = text::trim(l);
      if (t.empty()) continue;
      if (t.front() == '#') {
        std::string_view c = text::trim(t.substr(1));
        if (c.substr(0, kHeadTag.size()) == kHeadTag)
          head_lines.emplace_back(c.substr(kHeadTag.size()), r.line_no());
        continue;
      }
      lines.push_back({t, r.line_no()});
    }
  }
  if (lines.empty()) fail_at(source, 0, "empty .fap file (no header line)");
  std::vector<std::string_view> tok;
  text::split(lines[0].text, tok);
  const std::size_t hl = lines[0].no;
  if (tok.size() != 4)
    fail_at(source, hl,
            "header must be '<version> <name> <fps> <frames>', found " +
                std::to_string(tok.size()) + " fields");
  const auto version = text::to_double(tok[0]);
  if (!version ||
      (*version != 2.0 && std::abs(*version - 2.1) > 1e-9 && std::abs(*version - 2.2) > 1e-9))
    fail_at(source, hl,
            "unsupported .fap version '" + std::string(tok[0]) + "' (2.0, 2.1, 2.2 accepted)");
  const bool v20 = *version == 2.0;
  FapSequence seq;
  seq.name = std::string(tok[1]);
  const auto fps = text::to_double(tok[2]);
  if (!fps || *fps <= 0)
    fail_at(source, hl, "frame rate '" + std::string(tok[2]) + "' is not a positive number");
  seq.fps = *fps;
  const auto declared = text::to_int<std::uint64_t>(tok[3]);
  if (!declared)
    fail_at(source, hl, "frame count '" + std::string(tok[3]) + "' is not a non-negative integer");
  // Never trust the header for the allocation: at most one frame per two lines exists.
  seq.frames.reserve(std::min<std::uint64_t>(*declared, lines.size() / 2));

  std::int64_t first_number = 0;
  for (std::size_t li = 1; li < lines.size(); li += 2) {
    const Line& ml = lines[li];
    const std::size_t index = seq.frames.size();
    if (index >= *declared)
      fail_at(source, ml.no,
              "more frames than the " + std::to_string(*declared) + " the header declares");
    text::split(ml.text, tok);
    if (tok.size() != kNumFaps && tok.size() != kNumFaps + 1)  // Greta writes one extra entry
      fail_at(source, ml.no,
              "mask line has " + std::to_string(tok.size()) + " entries, expected 68 (or 69)");
    FapFrame f;
    for (std::size_t i = 0; i < tok.size(); ++i) {
      if (tok[i] != "0" && tok[i] != "1")
        fail_at(source, ml.no,
                "mask entry " + std::to_string(i + 1) + " is '" + std::string(tok[i]) +
                    "', not 0 or 1");
      if (i < kNumFaps && tok[i] == "1") f.mask.set(i);
    }
    if (li + 1 >= lines.size()) fail_at(source, ml.no, "mask line without a values line");
    const Line& vl = lines[li + 1];
    text::split(vl.text, tok);
    std::size_t expected = 1;
    for (int fap = 1; fap <= kNumFaps; ++fap)
      if (f.has(fap)) expected += fap == 1 ? 4 : fap == 2 ? 6 : 1;
    if (tok.size() != expected)
      fail_at(source, vl.no,
              "values line has " + std::to_string(tok.size()) + " numbers, the mask needs " +
                  std::to_string(expected) + " (frame number + values)");
    const auto number = text::to_int<std::int64_t>(tok[0]);
    if (!number)
      fail_at(source, vl.no, "frame number '" + std::string(tok[0]) + "' is not an integer");
    if (index == 0) first_number = *number;
    if (*number - first_number != static_cast<std::int64_t>(index))
      fail_at(source, vl.no,
              "frame number " + std::to_string(*number) + ", expected " +
                  std::to_string(first_number + static_cast<std::int64_t>(index)));
    std::size_t t = 1;
    for (int fap = 1; fap <= kNumFaps; ++fap) {
      if (!f.has(fap)) continue;
      if (fap == 1) {
        f.viseme.select1 = small_int(tok[t++], 31, "viseme_select1", source, vl.no);
        f.viseme.select2 = small_int(tok[t++], 31, "viseme_select2", source, vl.no);
        f.viseme.blend = small_int(tok[t++], 63, "viseme_blend", source, vl.no);
        f.viseme.def = small_int(tok[t++], 1, "viseme_def", source, vl.no);
      } else if (fap == 2) {
        f.expression.select1 = small_int(tok[t++], 6, "expression_select1", source, vl.no);
        f.expression.intensity1 = small_int(tok[t++], 63, "expression_intensity1", source, vl.no);
        f.expression.select2 = small_int(tok[t++], 6, "expression_select2", source, vl.no);
        f.expression.intensity2 = small_int(tok[t++], 63, "expression_intensity2", source, vl.no);
        f.expression.init_face = small_int(tok[t++], 1, "init_face", source, vl.no);
        f.expression.def = small_int(tok[t++], 1, "expression_def", source, vl.no);
      } else {
        const auto v = text::to_double(tok[t]);
        if (!v || std::abs(*v) > 1e9)
          fail_at(source, vl.no,
                  "value '" + std::string(tok[t]) + "' of FAP " + std::to_string(fap) +
                      " is not a number");
        ++t;
        // Version 2.0 files (VREng) store 20 x the FAP value.
        f.value[static_cast<std::size_t>(fap - 1)] = static_cast<float>(v20 ? *v / 20.0 : *v);
      }
    }
    seq.frames.push_back(f);
  }
  if (seq.frames.size() != *declared)
    fail_at(source, hl,
            "header declares " + std::to_string(*declared) + " frames, the file has " +
                std::to_string(seq.frames.size()));

  if (!head_lines.empty()) {
    if (head_lines.size() != seq.frames.size())
      fail_at(source, head_lines.back().second,
              "head-translation block has " + std::to_string(head_lines.size()) + " lines for " +
                  std::to_string(seq.frames.size()) + " frames");
    seq.head_translation.resize(seq.frames.size());
    for (std::size_t i = 0; i < head_lines.size(); ++i) {
      text::split(head_lines[i].first, tok);
      const auto fr = tok.size() == 4 ? text::to_int<std::uint64_t>(tok[0]) : std::nullopt;
      if (!fr || *fr != i)
        fail_at(source, head_lines[i].second,
                "head-translation line must be '<frame " + std::to_string(i) + "> x y z'");
      for (int k = 0; k < 3; ++k) {
        const auto d = text::to_double(tok[static_cast<std::size_t>(k) + 1]);
        if (!d)
          fail_at(source, head_lines[i].second,
                  "head translation '" + std::string(tok[static_cast<std::size_t>(k) + 1]) +
                      "' is not a number");
        seq.head_translation[i][k] = static_cast<float>(*d);
      }
    }
  }
  return seq;
}

FapSequence read_fap_file(const std::string& path) { return parse_fap(read_text_file(path), path); }

// Appends " value". Two appends rather than `out += " " + value`: GCC 12 at -O3 inlines that
// operator+ into a false -Wrestrict report inside std::string (issue #13).
static void append_value(std::string& out, const std::string& value) {
  out += ' ';
  out += value;
}

FapSequence whole_units(const FapSequence& faps) {
  FapSequence out = faps;
  for (FapFrame& f : out.frames)
    for (int fap = 3; fap <= kNumFaps; ++fap)
      if (f.has(fap)) f.set(fap, std::nearbyint(f.get(fap)));
  return out;
}

std::string format_fap(const FapSequence& seq) {
  std::string name = seq.name.empty() ? std::string("fapstream") : seq.name;
  for (char& c : name)
    if (text::is_space(c) || c == '\n' || c == '#') c = '_';
  std::string out = "# written by fapstream\n2.1 " + name + " " + text::fmt_float(seq.fps) + " " +
                    std::to_string(seq.frames.size()) + "\n";
  for (std::size_t i = 0; i < seq.frames.size(); ++i) {
    const FapFrame& f = seq.frames[i];
    for (int fap = 1; fap <= kNumFaps; ++fap) {
      out += f.has(fap) ? '1' : '0';
      out += fap == kNumFaps ? '\n' : ' ';
    }
    out += std::to_string(i);
    for (int fap = 1; fap <= kNumFaps; ++fap) {
      if (!f.has(fap)) continue;
      if (fap == 1) {
        for (int v : {f.viseme.select1, f.viseme.select2, f.viseme.blend, f.viseme.def})
          append_value(out, std::to_string(v));
      } else if (fap == 2) {
        for (int v : {f.expression.select1, f.expression.intensity1, f.expression.select2,
                      f.expression.intensity2, f.expression.init_face, f.expression.def})
          append_value(out, std::to_string(v));
      } else {
        append_value(out, fmt_value(f.get(fap)));
      }
    }
    out += '\n';
  }
  if (!seq.head_translation.empty()) {
    if (seq.head_translation.size() != seq.frames.size())
      throw Error("format_fap: " + std::to_string(seq.head_translation.size()) +
                  " head translations for " + std::to_string(seq.frames.size()) + " frames");
    for (std::size_t i = 0; i < seq.head_translation.size(); ++i) {
      const glm::vec3& t = seq.head_translation[i];
      out += "# " + std::string(kHeadTag) + " " + std::to_string(i) + " " + text::fmt_float(t.x) +
             " " + text::fmt_float(t.y) + " " + text::fmt_float(t.z) + "\n";
    }
  }
  return out;
}

void write_fap_file(const std::string& path, const FapSequence& seq) {
  write_file_atomic(path, std::string_view(format_fap(seq)));
}

}  // namespace fapstream
