// Format names and detection (by directory layout, file name and content).
#include <gtest/gtest.h>

#include "ingest/sfm/reconstruction.h"
#include "ingest/sfm/test_util.h"

namespace geolift::ingest {
namespace {

namespace fs = std::filesystem;
using test::ErrorOf;
using test::TempDir;
using test::WriteFile;

TEST(SfmFormat, NamesRoundTrip) {
  const std::vector<std::pair<SfmFormat, std::string>> formats = {
      {SfmFormat::kAuto, "auto"},       {SfmFormat::kColmap, "colmap"},
      {SfmFormat::kOpenMvg, "openmvg"}, {SfmFormat::kOpenSfm, "opensfm"},
      {SfmFormat::kBundler, "bundler"}, {SfmFormat::kPly, "ply"},
      {SfmFormat::kLas, "las"}};
  for (const auto& [format, name] : formats) {
    EXPECT_EQ(ParseSfmFormat(name), format);
    EXPECT_EQ(SfmFormatName(format), name);
  }
  EXPECT_EQ(ParseSfmFormat("COLMAP"), SfmFormat::kColmap);
  EXPECT_THROW(ParseSfmFormat("nvm"), UsageError);
  try {
    ParseSfmFormat("nvm");
  } catch (const UsageError& e) {
    EXPECT_STREQ(e.what(),
                 "unknown reconstruction format \"nvm\" (expected auto, colmap, "
                 "openmvg, opensfm, bundler, ply or las)");
  }
}

TEST(SfmFormat, DetectsByContentAndLayout) {
  TempDir dir;
  WriteFile(dir / "cloud.bin", "ply\nformat ascii 1.0\nelement vertex 0\nend_header\n");
  EXPECT_EQ(DetectSfmFormat(dir / "cloud.bin"), SfmFormat::kPly);
  WriteFile(dir / "scan.dat", std::string("LASF") + std::string(300, '\0'));
  EXPECT_EQ(DetectSfmFormat(dir / "scan.dat"), SfmFormat::kLas);
  WriteFile(dir / "model", "# Bundle file v0.3\n0 0\n");
  EXPECT_EQ(DetectSfmFormat(dir / "model"), SfmFormat::kBundler);
  WriteFile(dir / "opensfm.txt", "  [{\"cameras\": {}, \"shots\": {}}]");
  EXPECT_EQ(DetectSfmFormat(dir / "opensfm.txt"), SfmFormat::kOpenSfm);
  WriteFile(dir / "mvg.json", "{\"sfm_data_version\": \"0.3\", \"views\": [], \"intrinsics\": []}");
  EXPECT_EQ(DetectSfmFormat(dir / "mvg.json"), SfmFormat::kOpenMvg);
  // Keys deeper down do not count.
  WriteFile(dir / "other.json", "{\"a\": {\"views\": 1, \"intrinsics\": 2}, \"shots\": 3}");
  EXPECT_NE(ErrorOf([&] {
              DetectSfmFormat(dir / "other.json");
            }).find("a JSON file that is neither an OpenMVG sfm_data.json"),
            std::string::npos);
  WriteFile(dir / "broken.json", "[{\"sho");
  EXPECT_NE(ErrorOf([&] { DetectSfmFormat(dir / "broken.json"); }).find("neither"),
            std::string::npos);
  WriteFile(dir / "notes.txt", "just some notes");
  EXPECT_EQ(ErrorOf([&] { DetectSfmFormat(dir / "notes.txt"); }),
            (dir / "notes.txt").string() +
                ": not a recognised reconstruction or point cloud (it starts with \"just some "
                "notes\"); expected a COLMAP model directory, sfm_data.json, reconstruction.json, "
                "bundle.out, .ply or .las");
  WriteFile(dir / "bundle.out", "NVM_V3\n");
  EXPECT_NE(ErrorOf([&] { DetectSfmFormat(dir / "bundle.out"); }).find("not a Bundler file"),
            std::string::npos);
  WriteFile(dir / "sub" / "cameras.txt", "");
  EXPECT_NE(ErrorOf([&] {
              DetectSfmFormat(dir / "sub" / "cameras.txt");
            }).find("one file of a COLMAP model; give its directory"),
            std::string::npos);
  EXPECT_EQ(ErrorOf([&] { DetectSfmFormat(dir / "missing"); }),
            (dir / "missing").string() + ": no such file or directory");
  EXPECT_EQ(ErrorOf([&] { ReadReconstruction(dir / "missing", SfmFormat::kPly); }),
            (dir / "missing").string() + ": no such file or directory");
  fs::create_directories(dir / "empty");
  EXPECT_NE(
      ErrorOf([&] { DetectSfmFormat(dir / "empty"); }).find("a directory without a COLMAP model"),
      std::string::npos);
  // An explicit format checks the content too.
  EXPECT_NE(ErrorOf([&] {
              ReadReconstruction(dir / "cloud.bin", SfmFormat::kLas);
            }).find("not a LAS file (it starts with \"ply\\nformat ascii...\""),
            std::string::npos);
  EXPECT_NE(ErrorOf([&] {
              ReadReconstruction(dir / "scan.dat", SfmFormat::kPly);
            }).find("not a PLY file"),
            std::string::npos);
  EXPECT_NE(ErrorOf([&] {
              ReadReconstruction(dir.path(), SfmFormat::kLas);
            }).find("a directory, but las reads a file"),
            std::string::npos);
}

}  // namespace
}  // namespace geolift::ingest
