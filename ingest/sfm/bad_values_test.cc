// Values the readers used to accept or change silently, and numbers that escaped as internal
// errors (issue 13, items 7 and 10): each is now an error naming the file and the place.
#include <gtest/gtest.h>
#include <sys/stat.h>

#include <cstring>

#include "ingest/sfm/reconstruction.h"
#include "ingest/sfm/test_util.h"
#include "tests/support/shared_data.h"

namespace geolift::ingest {
namespace {

using test::ErrorOf;
using test::ReadFully;
using test::TempDir;
using test::WriteFile;

namespace fs = std::filesystem;

const fs::path kData = geolift::testing::SharedDataDir();

std::string AsciiPly(int declared, const std::vector<std::string>& rows) {
  std::string out = "ply\nformat ascii 1.0\nelement vertex " + std::to_string(declared) +
                    "\nproperty float x\nproperty float y\nproperty float z\n"
                    "property uchar red\nproperty uchar green\nproperty uchar blue\nend_header\n";
  for (const std::string& r : rows) out += r + "\n";
  return out;
}

TEST(BadValues, PlyColourOutsideItsTypeIsAnErrorNotClamped) {
  TempDir dir;
  WriteFile(dir / "c.ply", AsciiPly(2, {"0 0 0 10 20 30", "1 1 1 999 0 0"}));
  const std::string why = ErrorOf([&] { ReadFully(dir / "c.ply"); });
  EXPECT_NE(why.find("c.ply:"), std::string::npos) << why;
  EXPECT_NE(why.find("vertex 1: red = 999 is outside the colour range 0 to 255"), std::string::npos)
      << why;
  WriteFile(dir / "ok.ply", AsciiPly(2, {"0 0 0 10 20 30", "1 1 1 255 0 0"}));
  EXPECT_NO_THROW(ReadFully(dir / "ok.ply"));
}

TEST(BadValues, AsciiPlyWithMoreVerticesThanDeclaredIsRefused) {
  TempDir dir;
  WriteFile(dir / "more.ply", AsciiPly(2, {"0 0 0 1 2 3", "1 1 1 1 2 3", "2 2 2 1 2 3"}));
  const std::string why = ErrorOf([&] { ReadFully(dir / "more.ply"); });
  EXPECT_NE(why.find("more data after the 2 vertices the header declares"), std::string::npos)
      << why;
  EXPECT_NE(why.find("more.ply:"), std::string::npos) << why;
}

TEST(BadValues, BinaryPlyWithMoreVerticesThanDeclaredIsRefused) {
  TempDir dir;
  std::string ply =
      "ply\nformat binary_little_endian 1.0\nelement vertex 1\nproperty float x\nproperty float "
      "y\nproperty float z\nend_header\n";
  const float xyz[6] = {1, 2, 3, 4, 5, 6};
  ply.append(reinterpret_cast<const char*>(xyz), sizeof(xyz));  // two vertices, one declared
  WriteFile(dir / "more.ply", ply);
  const std::string why = ErrorOf([&] { ReadFully(dir / "more.ply"); });
  EXPECT_NE(why.find("12 more bytes after the 1 vertices"), std::string::npos) << why;
}

// The real Berlin reconstruction with its reference moved off the Earth, or a number past double.
TEST(BadValues, OpenSfmReferenceOffTheEarthAndOverflowingNumbers) {
  ASSERT_TRUE(fs::exists(kData / "berlin_opensfm/reconstruction_example.json"));
  const std::string original = test::ReadFile(kData / "berlin_opensfm/reconstruction_example.json");
  TempDir dir;
  auto with = [&](const std::string& from, const std::string& to) {
    std::string text = original;
    const size_t at = text.find(from);
    EXPECT_NE(at, std::string::npos) << from;
    text.replace(at, from.size(), to);
    WriteFile(dir / "reconstruction.json", text);
    return ErrorOf([&] { ReadFully(dir / "reconstruction.json"); });
  };
  std::string why = with("\"latitude\": 52.51896296296295", "\"latitude\": 200");
  EXPECT_NE(why.find("reference_lla.latitude: 200 is not a latitude"), std::string::npos) << why;
  EXPECT_NE(why.find("reconstruction.json"), std::string::npos) << why;
  why = with("\"longitude\": 13.400376851851851", "\"longitude\": -181");
  EXPECT_NE(why.find("not a longitude"), std::string::npos) << why;
  why = with("\"altitude\": 0.0", "\"altitude\": 1e9");
  EXPECT_NE(why.find("not an altitude"), std::string::npos) << why;
  // nlohmann::json throws out_of_range, not parse_error, for this: it used to be exit 3.
  why = with("\"altitude\": 0.0", "\"altitude\": 1e999");
  EXPECT_NE(why.find("reconstruction.json: not usable JSON"), std::string::npos) << why;
  EXPECT_NE(why.find("1e999"), std::string::npos) << why;
}

// The real DTCC cloud with its X scale factor (header byte 131) set to 1e300.
TEST(BadValues, LasScaleFactorOffTheEarthIsRefused) {
  ASSERT_TRUE(fs::exists(kData / "dtcc_minimal/pointcloud.las"));
  std::string bytes = test::ReadFile(kData / "dtcc_minimal/pointcloud.las");
  TempDir dir;
  const double huge = 1e300;
  std::memcpy(bytes.data() + 131, &huge, sizeof(huge));
  WriteFile(dir / "scaled.las", bytes);
  const std::string why = ErrorOf([&] { ReadFully(dir / "scaled.las"); });
  EXPECT_NE(why.find("scaled.las: byte 131: the X scale factor is 1e+300"), std::string::npos)
      << why;
  const double offset = -1e12;
  bytes = test::ReadFile(kData / "dtcc_minimal/pointcloud.las");
  std::memcpy(bytes.data() + 163, &offset, sizeof(offset));  // the Y offset
  WriteFile(dir / "offset.las", bytes);
  EXPECT_NE(ErrorOf([&] { ReadFully(dir / "offset.las"); }).find("byte 163: the Y offset"),
            std::string::npos);
}

TEST(BadValues, AFifoIsRefusedNotWaitedOn) {
  TempDir dir;
  ASSERT_EQ(mkfifo((dir / "cloud.ply").c_str(), 0600), 0);
  const std::string why = ErrorOf([&] { ReadFully(dir / "cloud.ply"); });
  EXPECT_NE(why.find("FIFO"), std::string::npos) << why;
}

}  // namespace
}  // namespace geolift::ingest
