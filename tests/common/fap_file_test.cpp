#include <gtest/gtest.h>

#include <filesystem>
#include <random>
#include <sstream>

#include "common/test_util.hpp"
#include "fapstream/common/error.hpp"
#include "fapstream/common/fap_file.hpp"

namespace fapstream {
namespace {

using testing_util::expect_error;

std::string mask_line(std::initializer_list<int> on, int entries = 68) {
  std::string s;
  for (int i = 1; i <= entries; ++i) {
    bool set = false;
    for (int f : on) set = set || f == i;
    s += (i > 1 ? " " : "") + std::string(set ? "1" : "0");
  }
  return s;
}

TEST(FapFile, ParsesTheDocumentedExample) {
  const std::string text = "# demo\n2.1 demo_clip 25 3\n" + mask_line({3}) + "\n0 120\n" +
                           mask_line({3, 4}) + "\n1 240 -60\n" + mask_line({1, 3, 48}) +
                           "\n2 1 10 40 0 60 5000\n";
  const FapSequence s = parse_fap(text, "demo.fap");
  EXPECT_EQ(s.name, "demo_clip");
  EXPECT_DOUBLE_EQ(s.fps, 25.0);
  ASSERT_EQ(s.frames.size(), 3u);
  EXPECT_EQ(s.frames[0].mask.count(), 1u);
  EXPECT_EQ(s.frames[0].get(3), 120.f);
  EXPECT_EQ(s.frames[1].get(4), -60.f);
  EXPECT_TRUE(s.frames[2].has(1));
  EXPECT_EQ(s.frames[2].viseme, (Viseme{1, 10, 40, 0}));
  EXPECT_EQ(s.frames[2].get(3), 60.f);
  EXPECT_EQ(s.frames[2].get(48), 5000.f);
  EXPECT_TRUE(s.head_translation.empty());
}

TEST(FapFile, CrlfGreta69FloatsExpressionAndRelativeFrameNumbers) {
  const std::string text = "2.1 greta 30 2\r\n" + mask_line({2, 5}, 69) +
                           "\r\n100 1 40 0 0 1 0 -12.5\r\n" + mask_line({5}, 69) +
                           "\r\n101 7.25\r\n";
  const FapSequence s = parse_fap(text, "g.fap");
  ASSERT_EQ(s.frames.size(), 2u);
  EXPECT_EQ(s.frames[0].expression, (Expression{1, 40, 0, 0, 1, 0}));
  EXPECT_EQ(s.frames[0].get(5), -12.5f);
  EXPECT_EQ(s.frames[1].get(5), 7.25f);
  EXPECT_EQ(s.frames[1].mask.count(), 1u);
}

TEST(FapFile, Version20DividesBy20) {
  const FapSequence s = parse_fap("2.0 old 25 1\n" + mask_line({3}) + "\n0 400\n", "v.fap");
  EXPECT_EQ(s.frames[0].get(3), 20.f);
}

TEST(FapFile, RoundTripKeepsEverything) {
  FapSequence s;
  s.name = "round trip";  // the space becomes '_'
  s.fps = 29.97;
  for (int i = 0; i < 4; ++i) {
    FapFrame f;
    f.set(3, 100.f * i);
    f.set(19, -3.5f + i);
    f.set(48, 12345.f);
    if (i == 2) {
      f.mask.set(0);
      f.viseme = {5, 9, 63, 1};
      f.mask.set(1);
      f.expression = {6, 63, 2, 10, 0, 1};
    }
    s.frames.push_back(f);
    s.head_translation.push_back({0.1f * i, -2.f, 1e-3f});
  }
  const std::string text = format_fap(s);
  EXPECT_EQ(text.substr(0, text.find('\n', 30)), "# written by fapstream\n2.1 round_trip 29.97 4");
  const FapSequence b = parse_fap(text, "rt.fap");
  EXPECT_EQ(b.name, "round_trip");
  EXPECT_DOUBLE_EQ(b.fps, 29.97);
  ASSERT_EQ(b.frames.size(), 4u);
  for (int i = 0; i < 4; ++i) {
    EXPECT_EQ(b.frames[i].mask, s.frames[i].mask);
    EXPECT_EQ(b.frames[i].value, s.frames[i].value);
    EXPECT_EQ(b.frames[i].viseme, s.frames[i].viseme);
    EXPECT_EQ(b.frames[i].expression, s.frames[i].expression);
  }
  EXPECT_EQ(b.head_translation, s.head_translation);
  // Integral values print without a decimal point.
  EXPECT_NE(text.find("\n1 100 -2.5 12345\n"), std::string::npos) << text;
}

// Fractional values (the analysis's, a transform-coded stream's 1/256 units) read back as the
// same float, printed with the fewest decimals that do; whole_units rounds FAPs 3-68 only.
TEST(FapFile, FractionsReadBackExactlyAndWholeUnitsRounds) {
  FapSequence s;
  const float vals[] = {1234.00390625f, -0.00390625f, 0.1f, -7.3f, 1e-7f, 32767.99609375f};
  for (float v : vals) {
    FapFrame f;
    f.set(3, v);
    f.set(48, -v);
    f.mask.set(0);
    f.viseme = {5, 9, 63, 1};
    s.frames.push_back(f);
  }
  const std::string text = format_fap(s);
  EXPECT_NE(text.find(" 1234.0039 "), std::string::npos) << text;  // the float nearest to it
  EXPECT_NE(text.find(" 0.1 "), std::string::npos) << text;
  const FapSequence b = parse_fap(text, "frac.fap");
  ASSERT_EQ(b.frames.size(), s.frames.size());
  for (std::size_t i = 0; i < s.frames.size(); ++i) {
    EXPECT_EQ(b.frames[i].get(3), s.frames[i].get(3)) << i;
    EXPECT_EQ(b.frames[i].get(48), s.frames[i].get(48)) << i;
  }
  const FapSequence w = whole_units(s);
  EXPECT_EQ(w.frames[0].get(3), 1234.f);
  EXPECT_EQ(w.frames[3].get(3), -7.f);
  EXPECT_EQ(w.frames[3].get(48), 7.f);
  EXPECT_EQ(w.frames[5].get(3), 32768.f);
  EXPECT_EQ(w.frames[0].viseme, s.frames[0].viseme);
  EXPECT_EQ(w.frames[0].mask, s.frames[0].mask);
  EXPECT_EQ(format_fap(w).find('.', format_fap(w).find("\n0 ")), std::string::npos);
}

TEST(FapFile, MalformedInputsNameTheLine) {
  const std::string m3 = mask_line({3});
  expect_error([] { parse_fap("", "e.fap"); }, "e.fap: empty .fap file");
  expect_error([] { parse_fap("# c\n2.1 x 25\n", "e.fap"); }, "e.fap:2: header must be");
  expect_error([] { parse_fap("3.0 x 25 1\n", "e.fap"); },
               "e.fap:1: unsupported .fap version '3.0'");
  expect_error([] { parse_fap("2.1 x -1 1\n", "e.fap"); }, "e.fap:1: frame rate '-1'");
  expect_error([] { parse_fap("2.1 x 25 many\n", "e.fap"); }, "e.fap:1: frame count 'many'");
  expect_error([&] { parse_fap("2.1 x 25 1\n0 0 1\n0 5\n", "e.fap"); },
               "e.fap:2: mask line has 3 entries");
  expect_error([&] { parse_fap("2.1 x 25 1\n" + mask_line({3}, 67) + "\n0 5\n", "e.fap"); },
               "e.fap:2: mask line has 67");
  expect_error(
      [&] {
        parse_fap("2.1 x 25 1\n" + mask_line({3, 4}) + "\n0 5\n", "e.fap");
      },
      "e.fap:3: values line has 2 numbers, the mask needs 3");
  expect_error([&] { parse_fap("2.1 x 25 1\n" + mask_line({1}) + "\n0 1 2 3\n", "e.fap"); },
               "e.fap:3: values line has 4 numbers, the mask needs 5");
  expect_error([&] { parse_fap("2.1 x 25 1\n" + m3 + "\n\n0 abc\n", "e.fap"); },
               "e.fap:4: value 'abc' of FAP 3 is not a number");
  expect_error([&] { parse_fap("2.1 x 25 2\n" + m3 + "\n0 1\n" + m3 + "\n2 1\n", "e.fap"); },
               "e.fap:5: frame number 2, expected 1");
  expect_error([&] { parse_fap("2.1 x 25 3\n" + m3 + "\n0 1\n" + m3 + "\n1 1\n", "e.fap"); },
               "e.fap:1: header declares 3 frames, the file has 2");
  expect_error([&] { parse_fap("2.1 x 25 1\n" + m3 + "\n0 1\n" + m3 + "\n1 1\n", "e.fap"); },
               "e.fap:4: more frames than the 1 the header declares");
  expect_error([&] { parse_fap("2.1 x 25 1\n" + m3 + "\n", "e.fap"); },
               "e.fap:2: mask line without a values line");
  expect_error(
      [&] { parse_fap("2.1 x 25 1\n" + mask_line({}).replace(0, 1, "2") + "\n0\n", "e.fap"); },
      "e.fap:2: mask entry 1 is '2'");
  expect_error([&] { parse_fap("2.1 x 25 1\n" + mask_line({1}) + "\n0 40 1 0 0\n", "e.fap"); },
               "e.fap:3: viseme_select1 '40' is not an integer in 0..31");
}

// Counts the '1's of the first mask line straight from the raw text (independent of the
// parser): the second non-comment line.
std::size_t first_mask_count(const std::string& raw) {
  std::istringstream in(raw);
  std::string line;
  int seen = 0;
  while (std::getline(in, line)) {
    if (line.empty() || line[0] == '#' || line == "\r") continue;
    if (++seen == 2) {
      std::size_t ones = 0, tokens = 0;
      std::istringstream t(line);
      std::string w;
      while (t >> w) {
        ++tokens;
        if (tokens <= 68 && w == "1") ++ones;
      }
      return ones;
    }
  }
  return 0;
}

TEST(FapFile, EveryXfaceClipParses) {
  const std::string dir = testing_util::data_dir() + "/xface/Faps";
  if (!std::filesystem::exists(dir)) FAIL() << "missing data: " << dir;
  int clips = 0;
  for (const auto& entry : std::filesystem::directory_iterator(dir)) {
    if (entry.path().extension() != ".fap") continue;
    SCOPED_TRACE(entry.path().string());
    ++clips;
    const std::string raw = testing_util::slurp(entry.path().string());
    // Header frame count and the real number of frames (non-blank lines after the header / 2).
    std::istringstream in(raw);
    std::string line, v, name;
    std::getline(in, line);
    std::istringstream h(line);
    double fps = 0;
    std::size_t declared = 0;
    h >> v >> name >> fps >> declared;
    std::size_t body_lines = 0;
    while (std::getline(in, line))
      if (line.find_first_not_of(" \r\t") != std::string::npos) ++body_lines;
    ASSERT_EQ(body_lines % 2, 0u);
    const FapSequence s = parse_fap(raw, entry.path().string());
    EXPECT_EQ(s.frames.size(), declared);
    EXPECT_EQ(s.frames.size(), body_lines / 2);
    EXPECT_DOUBLE_EQ(s.fps, 25.0);
    EXPECT_EQ(s.frames[0].mask.count(), first_mask_count(raw));
    EXPECT_FALSE(s.frames[0].has(1));  // Xface clips carry no visemes
  }
  EXPECT_EQ(clips, 8);
}

TEST(FapFile, XfaceAngerFirstFrameValues) {
  const std::string path = testing_util::data_dir() + "/xface/Faps/anger.fap";
  if (!std::filesystem::exists(path)) FAIL() << "missing data: " << path;
  const FapSequence s = read_fap_file(path);
  ASSERT_EQ(s.frames.size(), 108u);
  // Second frame: "1 0 8 10 1 1 8 8 ..." over mask FAPs 3..20, 23..26, ...
  EXPECT_EQ(s.frames[1].get(3), 0.f);
  EXPECT_EQ(s.frames[1].get(4), 8.f);
  EXPECT_EQ(s.frames[1].get(5), 10.f);
  EXPECT_EQ(s.frames[1].get(6), 1.f);
  EXPECT_EQ(s.frames[1].get(19), -2.f);
  EXPECT_TRUE(s.frames[1].has(23));
  EXPECT_FALSE(s.frames[1].has(21));
}

}  // namespace
}  // namespace fapstream

namespace fapstream {
namespace {

TEST(FapFile, RandomByteEditsGiveErrorsOrValidSequences) {
  FapSequence s;
  for (int i = 0; i < 5; ++i) {
    FapFrame f;
    f.set(3, 10.f * i);
    f.set(31, -4.5f);
    f.mask.set(0);
    f.viseme = {1, 2, 3, 0};
    s.frames.push_back(f);
  }
  const std::string good = format_fap(s);
  const char alphabet[] = "0123456789 .-#\n\r\tx1e";
  std::mt19937 rng(7);
  int errors = 0;
  for (int i = 0; i < 3000; ++i) {
    std::string t = good;
    t[rng() % t.size()] = alphabet[rng() % (sizeof alphabet - 1)];
    try {
      const FapSequence b = parse_fap(t, "m");
      EXPECT_LE(b.frames.size(), 5u);
    } catch (const Error& e) {
      ++errors;
      EXPECT_EQ(std::string(e.what()).rfind("m:", 0), 0u) << e.what();
    }
  }
  EXPECT_GT(errors, 300);
}

}  // namespace
}  // namespace fapstream
