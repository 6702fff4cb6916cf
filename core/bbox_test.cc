#include "core/bbox.h"

#include <gtest/gtest.h>

namespace geolift {
namespace {

TEST(Bbox, FourFiniteNumbersWithMinBelowMax) {
  const BboxParse ok = ParseBbox("85000,447400.5,85100,4.475e5");
  ASSERT_TRUE(ok.box.has_value()) << ok.error;
  EXPECT_EQ((*ok.box)[1], 447400.5);
  EXPECT_EQ((*ok.box)[3], 447500);
  EXPECT_TRUE(ParseBbox("-1,-2,-0.5,3").box.has_value());
  const std::pair<const char*, const char*> bad[] = {
      {"", "is not a finite number"},
      {"1,2,3", "3 number(s)"},
      {"1,2,3,4,5", "more than four"},
      {"1,2,3,", "'' is not a finite number"},
      {"1,nan,3,4", "'nan' is not a finite"},
      {"1,2,inf,4", "'inf' is not a finite"},
      {"1,2,1e999,4", "'1e999' is not"},
      {"1, 2,3,4", "' 2' is not"},
      {"3,2,1,4", "MINX < MAXX"},
      {"1,2,3,2", "MINY < MAXY"},
      {"1,2,3,4x", "'4x' is not"},
  };
  for (const auto& [text, why] : bad) {
    const BboxParse p = ParseBbox(text);
    EXPECT_FALSE(p.box.has_value()) << text;
    EXPECT_NE(p.error.find(why), std::string::npos) << text << ": " << p.error;
  }
}

}  // namespace
}  // namespace geolift
