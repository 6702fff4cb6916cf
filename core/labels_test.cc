#include "core/labels.h"

#include <gtest/gtest.h>

#include <set>

namespace geolift {
namespace {

TEST(Labels, CanonicalSetWithThePapersLegend) {
  const auto& labels = CanonicalLabels();
  ASSERT_EQ(labels.size(), 6u);
  const std::vector<std::string> names = {"unknown",  "building", "plants",
                                          "pavement", "water",    "sky"};
  for (size_t i = 0; i < labels.size(); ++i) {
    EXPECT_EQ(labels[i].id, static_cast<int>(i));
    EXPECT_EQ(labels[i].name, names[i]);
  }
  EXPECT_EQ(labels[1].rgb, (std::array<uint8_t, 3>{128, 0, 0}));     // building maroon
  EXPECT_EQ(labels[2].rgb, (std::array<uint8_t, 3>{0, 128, 0}));     // plants green
  EXPECT_EQ(labels[3].rgb, (std::array<uint8_t, 3>{128, 64, 128}));  // pavement purple
  EXPECT_EQ(labels[5].rgb, (std::array<uint8_t, 3>{0, 255, 255}));   // sky cyan
}

TEST(Labels, SynonymsOfTheIssue) {
  for (const char* v : {"lawn", "grass", "park", "vegetation", "tree"})
    EXPECT_EQ(LabelFromSynonyms(v), "plants") << v;
  for (const char* v : {"road", "roadway", "street", "sidewalk", "footway", "path", "parking",
                        "plaza", "firelane"}) {
    EXPECT_EQ(LabelFromSynonyms(v), "pavement") << v;
  }
  EXPECT_EQ(LabelFromSynonyms("pand"), "building");
}

TEST(Labels, DelftBgtLayerNamesAndValues) {
  EXPECT_EQ(LabelFromSynonyms("buildingpart"), "building");
  EXPECT_EQ(LabelFromSynonyms("bgt_pand"), "building") << "file names split on '_'";
  EXPECT_EQ(LabelFromSynonyms("wegdeel"), "pavement");
  EXPECT_EQ(LabelFromSynonyms("trafficarea"), "pavement");
  EXPECT_EQ(LabelFromSynonyms("begroeidterreindeel"), "plants");
  EXPECT_EQ(LabelFromSynonyms("onbegroeidterreindeel"), "pavement");
  EXPECT_EQ(LabelFromSynonyms("waterdeel"), "water");
  EXPECT_EQ(LabelFromSynonyms("rijbaan lokale weg"), "pavement") << "the first word that matches";
  EXPECT_EQ(LabelFromSynonyms("gesloten verharding"), "pavement");
  EXPECT_EQ(LabelFromSynonyms("groenvoorziening"), "plants");
  EXPECT_EQ(LabelFromSynonyms("scheiding"), std::nullopt);
  EXPECT_EQ(LabelFromSynonyms("onverhard"), std::nullopt);
  EXPECT_EQ(LabelFromSynonyms(""), std::nullopt);
}

TEST(Labels, MatchingIgnoresCaseAndSpacing) {
  EXPECT_EQ(NormalizeLabelText("  Parking   Lot \t"), "parking lot");
  EXPECT_EQ(LabelFromSynonyms("  LAWN "), "plants");
  EXPECT_EQ(LabelFromSynonyms("Parking Lot"), "pavement");
  EXPECT_EQ(LabelFromSynonyms("PARKING_LOT"), "pavement");
}

TEST(Labels, ExtraLabelColoursAreDistinct) {
  std::set<std::array<uint8_t, 3>> seen;
  for (const auto& l : CanonicalLabels()) seen.insert(l.rgb);
  for (int id = 16; id < 48; ++id) EXPECT_TRUE(seen.insert(ColourForExtraLabel(id)).second) << id;
  EXPECT_EQ(ColourForExtraLabel(20), ColourForExtraLabel(20));
}

TEST(Labels, ValidNames) {
  EXPECT_TRUE(IsValidLabelName("building"));
  EXPECT_TRUE(IsValidLabelName("bike_lane-2"));
  EXPECT_FALSE(IsValidLabelName(""));
  EXPECT_FALSE(IsValidLabelName("Building"));
  EXPECT_FALSE(IsValidLabelName("2lanes"));
  EXPECT_FALSE(IsValidLabelName("a b"));
  EXPECT_FALSE(IsValidLabelName(std::string(64, 'a')));
}

}  // namespace
}  // namespace geolift
