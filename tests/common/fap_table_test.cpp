// The compiled FAP / FDP tables against the CSVs in data/mpeg4/, field by field.
#include <gtest/gtest.h>

#include <map>
#include <sstream>

#include "common/test_util.hpp"
#include "fapstream/common/error.hpp"
#include "fapstream/common/fap_table.hpp"
#include "fapstream/common/fdp.hpp"

namespace fapstream {
namespace {

using testing_util::read_csv;

std::map<std::string, std::size_t> header_index(const std::vector<std::string>& h) {
  std::map<std::string, std::size_t> m;
  for (std::size_t i = 0; i < h.size(); ++i) m[h[i]] = i;
  return m;
}

int int_or_zero(const std::string& s) { return s.empty() ? 0 : std::stoi(s); }

std::vector<std::string> words(const std::string& s, char sep = ' ') {
  std::vector<std::string> out;
  std::stringstream ss(s);
  std::string w;
  while (std::getline(ss, w, sep))
    if (!w.empty()) out.push_back(w);
  return out;
}

TEST(CsvReader, HandlesQuotedFields) {
  const auto rows = read_csv("a,\"b,c\",\"d \"\"q\"\"\"\r\n1,,\"x\ny\"\n");
  ASSERT_EQ(rows.size(), 2u);
  EXPECT_EQ(rows[0], (std::vector<std::string>{"a", "b,c", "d \"q\""}));
  EXPECT_EQ(rows[1], (std::vector<std::string>{"1", "", "x\ny"}));
}

TEST(FapTable, MatchesSharedCsvFieldByField) {
  if (!testing_util::data_file_exists("mpeg4/fap_table.csv"))
    FAIL() << "missing data: " << testing_util::data_dir() << "/mpeg4/fap_table.csv";
  const auto rows =
      read_csv(testing_util::slurp(testing_util::data_dir() + "/mpeg4/fap_table.csv"));
  ASSERT_EQ(rows.size(), 69u);
  const auto col = header_index(rows[0]);
  for (const char* c : {"fap", "name", "group", "fapu", "direction", "axis_sign", "uni_or_bi",
                        "fdp", "related_fdp", "quant_step", "i_min", "i_max", "p_min", "p_max"})
    ASSERT_TRUE(col.count(c)) << c;
  for (std::size_t r = 1; r < rows.size(); ++r) {
    const auto& row = rows[r];
    auto f = [&](const char* c) { return row.at(col.at(c)); };
    const int n = std::stoi(f("fap"));
    SCOPED_TRACE("FAP " + std::to_string(n));
    ASSERT_EQ(n, static_cast<int>(r));
    const FapInfo& info = fap_info(n);
    EXPECT_EQ(info.number, n);
    EXPECT_EQ(info.name, f("name"));
    EXPECT_EQ(info.group, std::stoi(f("group")));
    EXPECT_EQ(std::string(fapu_name(info.fapu)), f("fapu") == "na" ? "none" : f("fapu"));
    EXPECT_EQ(info.direction_word, f("direction"));
    EXPECT_EQ(info.unidirectional, f("uni_or_bi") == "U");
    if (f("uni_or_bi") != "na") {
      EXPECT_TRUE(f("uni_or_bi") == "U" || f("uni_or_bi") == "B");
    }
    EXPECT_EQ(info.fdp, f("fdp"));
    EXPECT_EQ(info.related_fdp, f("related_fdp"));
    EXPECT_EQ(info.quant_step, std::stoi(f("quant_step")));
    EXPECT_EQ(info.i_min, int_or_zero(f("i_min")));
    EXPECT_EQ(info.i_max, int_or_zero(f("i_max")));
    EXPECT_EQ(info.p_min, int_or_zero(f("p_min")));
    EXPECT_EQ(info.p_max, int_or_zero(f("p_max")));
    // Motion and direction from the axis_sign column: "+x" / "-y" translations,
    // "rotation: +angle about +y ..." rotations, "scale+", "roll (U-shape)", "na".
    const std::string axis = f("axis_sign");
    glm::vec3 want(0.f);
    auto unit_of = [](const std::string& s) {
      glm::vec3 v(0.f);
      v[s[1] - 'x'] = s[0] == '-' ? -1.f : 1.f;
      return v;
    };
    if (axis == "na") {
      EXPECT_EQ(info.motion, FapMotion::kHighLevel);
    } else if (axis.rfind("rotation:", 0) == 0) {
      EXPECT_EQ(info.motion, FapMotion::kRotation);
      const auto at = axis.find("about ");
      ASSERT_NE(at, std::string::npos);
      want = unit_of(axis.substr(at + 6, 2));
    } else if (axis == "scale+") {
      EXPECT_EQ(info.motion, FapMotion::kScale);
    } else if (axis.rfind("roll", 0) == 0) {
      EXPECT_EQ(info.motion, FapMotion::kRoll);
    } else {
      ASSERT_EQ(axis.size(), 2u) << axis;
      EXPECT_EQ(info.motion, FapMotion::kTranslation);
      want = unit_of(axis);
    }
    EXPECT_EQ(fap_direction(n), want);
  }
}

// Expected twin from the name alone: swap the l/r token ("l"<->"r", "lm"<->"rm").
int twin_by_name(std::string_view name) {
  auto toks = words(std::string(name), '_');
  bool swapped = false;
  for (auto& t : toks) {
    static const std::map<std::string, std::string> kSwap = {
        {"l", "r"}, {"r", "l"}, {"lm", "rm"}, {"rm", "lm"}};
    if (const auto it = kSwap.find(t); it != kSwap.end()) {
      t = it->second;
      swapped = true;
    }
  }
  if (!swapped) return 0;
  std::string joined;
  for (std::size_t i = 0; i < toks.size(); ++i) joined += (i ? "_" : "") + toks[i];
  for (const FapInfo& f : fap_table())
    if (f.name == joined) return f.number;
  return -1;
}

TEST(FapTable, TwinsAreSymmetric) {
  int pairs = 0;
  for (const FapInfo& f : fap_table()) {
    SCOPED_TRACE(std::string(f.name));
    EXPECT_EQ(f.twin, twin_by_name(f.name));
    if (f.twin == 0) continue;
    const FapInfo& t = fap_info(f.twin);
    ++pairs;
    EXPECT_EQ(t.twin, f.number);
    EXPECT_EQ(t.group, f.group);
    EXPECT_EQ(t.fapu, f.fapu);
    EXPECT_EQ(t.motion, f.motion);
    EXPECT_EQ(t.unidirectional, f.unidirectional);
    EXPECT_EQ(t.quant_step, f.quant_step);
    EXPECT_EQ(t.i_min, f.i_min);
    EXPECT_EQ(t.i_max, f.i_max);
    EXPECT_EQ(t.p_min, f.p_min);
    EXPECT_EQ(t.p_max, f.p_max);
    if (f.motion == FapMotion::kTranslation) {
      // Mirror through the x = 0 plane: x flips, y and z stay.
      EXPECT_EQ(t.direction[0], -f.direction[0]);
      EXPECT_EQ(t.direction[1], f.direction[1]);
      EXPECT_EQ(t.direction[2], f.direction[2]);
    } else if (f.motion == FapMotion::kRotation) {
      EXPECT_EQ(t.direction, f.direction);  // both eyes turn the same way for the same sign
    }
    // The moved points are on opposite sides of the face.
    if (!f.fdp.empty()) {
      const auto a = FdpId::parse(f.fdp), b = FdpId::parse(t.fdp);
      ASSERT_TRUE(a && b);
      const char sa = fdp_table()[static_cast<std::size_t>(fdp_slot(*a))].side;
      const char sb = fdp_table()[static_cast<std::size_t>(fdp_slot(*b))].side;
      EXPECT_TRUE((sa == 'L' && sb == 'R') || (sa == 'R' && sb == 'L')) << sa << sb;
    }
  }
  EXPECT_EQ(pairs, 46);  // 23 left/right pairs (each counted from both sides)
}

TEST(FapTable, GroupsAndRanges) {
  const int first[] = {1, 3, 19, 31, 39, 43, 48, 51, 61, 65};
  const int size[] = {2, 16, 12, 8, 4, 5, 3, 10, 4, 4};
  for (int g = 1; g <= kNumFapGroups; ++g) {
    EXPECT_EQ(fap_group_first(g), first[g - 1]);
    EXPECT_EQ(fap_group_size(g), size[g - 1]);
    for (int n = first[g - 1]; n < first[g - 1] + size[g - 1]; ++n) EXPECT_EQ(fap_info(n).group, g);
  }
  EXPECT_THROW(fap_info(0), std::out_of_range);
  EXPECT_THROW(fap_info(69), std::out_of_range);
  EXPECT_THROW(fap_group_first(11), std::out_of_range);
}

TEST(FdpTable, MatchesSharedCsv) {
  if (!testing_util::data_file_exists("mpeg4/fdp_points.csv"))
    FAIL() << "missing data: " << testing_util::data_dir() << "/mpeg4/fdp_points.csv";
  const auto rows =
      read_csv(testing_util::slurp(testing_util::data_dir() + "/mpeg4/fdp_points.csv"));
  ASSERT_EQ(rows.size(), 85u);
  const auto col = header_index(rows[0]);
  for (std::size_t r = 1; r < rows.size(); ++r) {
    const auto& row = rows[r];
    auto f = [&](const char* c) { return row.at(col.at(c)); };
    SCOPED_TRACE(f("id"));
    const FdpInfo& info = fdp_table()[r - 1];
    EXPECT_EQ(info.id.str(), f("id"));
    EXPECT_EQ(info.id.group, std::stoi(f("group")));
    EXPECT_EQ(info.description, f("description"));
    const std::string side = f("side");
    EXPECT_EQ(info.side, side == "center" ? 'C' : side[0]);
    const auto parsed = FdpId::parse(f("id"));
    ASSERT_TRUE(parsed);
    EXPECT_EQ(fdp_slot(*parsed), static_cast<int>(r - 1));
    // Cross-check the two tables: every FAP that moves this point names it.
    for (const auto& w : words(f("moved_by_faps"))) {
      const auto pts = words(std::string(fap_info(std::stoi(w)).fdp), ';');
      EXPECT_NE(std::find(pts.begin(), pts.end(), f("id")), pts.end()) << "FAP " << w;
    }
    for (const auto& w : words(f("related_faps")))
      EXPECT_EQ(fap_info(std::stoi(w)).related_fdp, f("id")) << "FAP " << w;
  }
  EXPECT_TRUE(FdpId::parse("2.14"));
  EXPECT_FALSE(FdpId::parse("2.15"));
  EXPECT_FALSE(FdpId::parse("12.1"));
  EXPECT_FALSE(FdpId::parse("2."));
  EXPECT_FALSE(FdpId::parse("x"));
}

}  // namespace
}  // namespace fapstream
