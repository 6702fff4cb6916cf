// LAS: the real Delft (AHN3) and DTCC clouds, and synthetic LAS 1.2-1.4 files written here.
#include <gtest/gtest.h>

#include <chrono>
#include <set>

#include "ingest/sfm/reconstruction.h"
#include "ingest/sfm/test_util.h"
#include "tests/support/shared_data.h"

namespace geolift::ingest {
namespace {

namespace fs = std::filesystem;
using test::Bytes;
using test::ErrorOf;
using test::ReadAllPoints;
using test::TempDir;
using test::WriteFile;

const fs::path kData = geolift::testing::SharedDataDir();

// --- Independent decoding of the real files, straight from the bytes ---------------------------

template <typename T>
T At(const std::string& bytes, size_t offset) {
  T v;
  std::memcpy(&v, bytes.data() + offset, sizeof(T));
  return v;
}

struct RealCase {
  const char* file;
  uint64_t count;
  std::set<int> classes;
  std::optional<std::string> crs;
};

void CheckRealFile(const RealCase& c) {
  const fs::path path = kData / c.file;
  const std::string bytes = test::ReadFile(path);
  ASSERT_GT(bytes.size(), 227u);
  const uint32_t offset_to_points = At<uint32_t>(bytes, 96);
  const uint16_t record_length = At<uint16_t>(bytes, 105);
  const double scale[3] = {At<double>(bytes, 131), At<double>(bytes, 139), At<double>(bytes, 147)};
  const double offset[3] = {At<double>(bytes, 155), At<double>(bytes, 163), At<double>(bytes, 171)};
  const double max[3] = {At<double>(bytes, 179), At<double>(bytes, 195), At<double>(bytes, 211)};
  const double min[3] = {At<double>(bytes, 187), At<double>(bytes, 203), At<double>(bytes, 219)};

  EXPECT_EQ(DetectSfmFormat(path), SfmFormat::kLas);
  Reconstruction r = ReadReconstruction(path, SfmFormat::kAuto);
  EXPECT_EQ(r.format, "las");
  EXPECT_EQ(r.declared_crs, c.crs);
  EXPECT_EQ(r.source_files, std::vector<fs::path>{path});
  EXPECT_TRUE(r.cameras.empty());
  EXPECT_TRUE(r.images.empty());
  ASSERT_TRUE(r.points);
  EXPECT_EQ(r.points->TotalHint(), c.count);
  const std::vector<SfmPoint> points = ReadAllPoints(*r.points, 100000);
  ASSERT_EQ(points.size(), c.count);

  // The first point, decoded here from its bytes.
  const size_t p0 = offset_to_points;
  EXPECT_EQ(points[0].point_id, 0);
  EXPECT_EQ(points[0].xyz.x(), At<int32_t>(bytes, p0) * scale[0] + offset[0]);
  EXPECT_EQ(points[0].xyz.y(), At<int32_t>(bytes, p0 + 4) * scale[1] + offset[1]);
  EXPECT_EQ(points[0].xyz.z(), At<int32_t>(bytes, p0 + 8) * scale[2] + offset[2]);
  EXPECT_EQ(points[0].intensity, At<uint16_t>(bytes, p0 + 12));
  EXPECT_EQ(points[0].classification, At<uint8_t>(bytes, p0 + 15) & 0x1f);
  // And the last one.
  const size_t pn = offset_to_points + (c.count - 1) * record_length;
  EXPECT_EQ(points.back().point_id, static_cast<int64_t>(c.count - 1));
  EXPECT_EQ(points.back().xyz.z(), At<int32_t>(bytes, pn + 8) * scale[2] + offset[2]);

  std::set<int> classes;
  for (size_t i = 0; i < points.size(); ++i) {
    const SfmPoint& p = points[i];
    ASSERT_EQ(p.point_id, static_cast<int64_t>(i));
    ASSERT_TRUE(p.classification.has_value());
    classes.insert(*p.classification);
    for (int a = 0; a < 3; ++a) {
      ASSERT_GE(p.xyz[a], min[a] - 1e-6) << "point " << i << " axis " << a;
      ASSERT_LE(p.xyz[a], max[a] + 1e-6) << "point " << i << " axis " << a;
    }
    ASSERT_FALSE(p.rgb.has_value());  // formats 0 and 1 have no colour
  }
  EXPECT_EQ(classes, c.classes);
}

TEST(LasReader, DelftAhn3Cropped1) {
  CheckRealFile({"delft/ahn3_las/ahn3_cropped_1.las", 640510, {1, 2, 6, 9, 26}, std::nullopt});
}

TEST(LasReader, DelftAhn3Cropped2) {
  CheckRealFile({"delft/ahn3_las/ahn3_cropped_2.las", 208432, {1, 2, 6, 9, 26}, std::nullopt});
}

TEST(LasReader, DtccPointCloudWithGeoKeys) {
  CheckRealFile({"dtcc_minimal/pointcloud.las", 8148, {1, 2}, "EPSG:3857"});
}

TEST(LasReader, RealLazFilesAreRefused) {
  for (const char* file :
       {"delft/ahn3_laz/ahn3_cropped_1.laz", "delft/ahn3_laz/ahn3_cropped_2.laz"}) {
    const fs::path path = kData / file;
    EXPECT_EQ(DetectSfmFormat(path), SfmFormat::kLas);
    const std::string message = ErrorOf([&] { ReadReconstruction(path, SfmFormat::kAuto); });
    EXPECT_NE(
        message.find(path.string() + ": LAZ is not supported; decompress with laszip/pdal first"),
        std::string::npos)
        << message;
  }
}

// --- Synthetic files ---------------------------------------------------------------------------

struct LasPoint {
  int32_t x, y, z;
  uint16_t intensity;
  uint8_t classification;
  uint16_t r = 0, g = 0, b = 0;
};

struct Vlr {
  std::string user_id;
  uint16_t record_id;
  std::string payload;
};

struct LasSpec {
  int minor = 2;
  int format = 0;
  int record_length = 0;  // 0: the format's minimum
  uint16_t global_encoding = 0;
  uint8_t format_flags = 0;  // or'ed into the format byte (0x80: LAZ)
  double scale[3] = {0.01, 0.001, 0.0025};
  double offset[3] = {1000.5, -20, 3};
  std::vector<LasPoint> points;
  std::vector<Vlr> vlrs;
  std::vector<Vlr> evlrs;                  // 1.4 only
  std::optional<uint64_t> declared_count;  // default: points.size()
};

int MinRecordLength(int format) {
  static const int kLengths[] = {20, 28, 26, 34, 57, 63, 30, 36, 38, 59, 67};
  return kLengths[format];
}

std::string EncodeLas(const LasSpec& s) {
  const uint16_t header_size = s.minor >= 4 ? 375 : s.minor == 3 ? 235 : 227;
  const int record_length = s.record_length ? s.record_length : MinRecordLength(s.format);
  size_t vlr_bytes = 0;
  for (const Vlr& v : s.vlrs) vlr_bytes += 54 + v.payload.size();
  const uint32_t offset_to_points = header_size + static_cast<uint32_t>(vlr_bytes);
  const uint64_t count = s.declared_count.value_or(s.points.size());
  const uint64_t evlr_start =
      s.evlrs.empty() ? 0 : offset_to_points + s.points.size() * record_length;

  Bytes h;
  h.Append("LASF").Put<uint16_t>(0).Put<uint16_t>(s.global_encoding).Zeros(16);
  h.Put<uint8_t>(1).Put<uint8_t>(s.minor).Fixed("geolift test", 32).Fixed("las_test", 32);
  h.Put<uint16_t>(100)
      .Put<uint16_t>(2024)
      .Put<uint16_t>(header_size)
      .Put<uint32_t>(offset_to_points);
  h.Put<uint32_t>(s.vlrs.size()).Put<uint8_t>(s.format | s.format_flags);
  h.Put<uint16_t>(record_length);
  h.Put<uint32_t>(s.minor >= 4 && s.format >= 6 ? 0 : count).Zeros(20);
  for (double v : s.scale) h.Put(v);
  for (double v : s.offset) h.Put(v);
  double lo[3] = {1e300, 1e300, 1e300}, hi[3] = {-1e300, -1e300, -1e300};
  for (const LasPoint& p : s.points) {
    const int32_t xyz[3] = {p.x, p.y, p.z};
    for (int a = 0; a < 3; ++a) {
      lo[a] = std::min(lo[a], xyz[a] * s.scale[a] + s.offset[a]);
      hi[a] = std::max(hi[a], xyz[a] * s.scale[a] + s.offset[a]);
    }
  }
  for (int a = 0; a < 3; ++a) h.Put(hi[a]).Put(lo[a]);
  if (s.minor >= 3) h.Put<uint64_t>(0);  // start of waveform data
  if (s.minor >= 4) {
    h.Put<uint64_t>(evlr_start).Put<uint32_t>(s.evlrs.size()).Put<uint64_t>(count).Zeros(15 * 8);
  }
  EXPECT_EQ(h.size(), header_size);
  for (const Vlr& v : s.vlrs) {
    h.Put<uint16_t>(0).Fixed(v.user_id, 16).Put<uint16_t>(v.record_id);
    h.Put<uint16_t>(v.payload.size()).Fixed("test record", 32).Append(v.payload);
  }
  for (const LasPoint& p : s.points) {
    Bytes r;
    r.Put(p.x).Put(p.y).Put(p.z).Put(p.intensity);
    if (s.format < 6) {
      r.Put<uint8_t>(0x11);                                  // return bits
      r.Put<uint8_t>(p.classification | 0xe0);               // flags in the top 3 bits
      r.Put<int8_t>(-5).Put<uint8_t>(7).Put<uint16_t>(321);  // scan angle, user data, source
      if (s.format == 1 || s.format == 3) r.Put<double>(123.25);
      if (s.format == 2 || s.format == 3) r.Put(p.r).Put(p.g).Put(p.b);
    } else {
      r.Put<uint8_t>(0x11).Put<uint8_t>(0xf0).Put<uint8_t>(p.classification);
      r.Put<uint8_t>(7).Put<int16_t>(-500).Put<uint16_t>(321).Put<double>(123.25);
      if (s.format == 7 || s.format == 8) r.Put(p.r).Put(p.g).Put(p.b);
      if (s.format == 8) r.Put<uint16_t>(999);
    }
    EXPECT_LE(r.size(), static_cast<size_t>(record_length));
    r.Zeros(record_length - r.size());  // extra bytes
    h.Append(r.str());
  }
  for (const Vlr& v : s.evlrs) {
    h.Put<uint16_t>(0).Fixed(v.user_id, 16).Put<uint16_t>(v.record_id);
    h.Put<uint64_t>(v.payload.size()).Fixed("test extended record", 32).Append(v.payload);
  }
  return h.str();
}

std::vector<LasPoint> SamplePoints(bool sixteen_bit_colour) {
  std::vector<LasPoint> points;
  for (int i = 0; i < 7; ++i) {
    LasPoint p{i * 1000 - 3000, -i * 77, i * i, static_cast<uint16_t>(i * 9000),
               static_cast<uint8_t>(i == 6 ? 31 : i + 1)};
    if (sixteen_bit_colour) {
      p.r = static_cast<uint16_t>(i * 10000), p.g = 65535,
      p.b = static_cast<uint16_t>(i * 256 + 255);
    } else {
      p.r = static_cast<uint16_t>(i * 30), p.g = 255, p.b = static_cast<uint16_t>(i);
    }
    points.push_back(p);
  }
  return points;
}

void ExpectPoints(const LasSpec& spec, const std::vector<SfmPoint>& points, bool colour,
                  int colour_shift) {
  ASSERT_EQ(points.size(), spec.points.size());
  for (size_t i = 0; i < points.size(); ++i) {
    const LasPoint& e = spec.points[i];
    const SfmPoint& p = points[i];
    EXPECT_EQ(p.point_id, static_cast<int64_t>(i));
    EXPECT_EQ(p.xyz.x(), e.x * spec.scale[0] + spec.offset[0]);
    EXPECT_EQ(p.xyz.y(), e.y * spec.scale[1] + spec.offset[1]);
    EXPECT_EQ(p.xyz.z(), e.z * spec.scale[2] + spec.offset[2]);
    EXPECT_EQ(p.intensity, e.intensity);
    EXPECT_EQ(p.classification, e.classification);
    if (colour) {
      ASSERT_TRUE(p.rgb.has_value());
      EXPECT_EQ((*p.rgb)[0], e.r >> colour_shift) << i;
      EXPECT_EQ((*p.rgb)[1], e.g >> colour_shift) << i;
      EXPECT_EQ((*p.rgb)[2], e.b >> colour_shift) << i;
    } else {
      EXPECT_FALSE(p.rgb.has_value());
    }
  }
}

TEST(LasReader, SyntheticFormatsAndVersions) {
  struct Case {
    int minor, format;
    bool colour;
  };
  for (const Case c :
       {Case{2, 0, false}, Case{2, 1, false}, Case{2, 2, true}, Case{2, 3, true}, Case{3, 3, true},
        Case{4, 6, false}, Case{4, 7, true}, Case{4, 8, true}, Case{4, 1, false}}) {
    for (bool sixteen_bit : {true, false}) {
      SCOPED_TRACE(
          fmt::format("LAS 1.{} format {} 16-bit colour {}", c.minor, c.format, sixteen_bit));
      TempDir dir;
      LasSpec spec;
      spec.minor = c.minor;
      spec.format = c.format;
      spec.points = SamplePoints(sixteen_bit);
      if (c.format >= 6) spec.points[3].classification = 200;  // the full byte
      WriteFile(dir / "cloud.las", EncodeLas(spec));
      Reconstruction r = ReadReconstruction(dir / "cloud.las", SfmFormat::kAuto);
      EXPECT_EQ(r.points->TotalHint(), spec.points.size());
      EXPECT_FALSE(r.declared_crs.has_value());
      EXPECT_TRUE(r.warnings.empty());
      ExpectPoints(spec, ReadAllPoints(*r.points, 3), c.colour, sixteen_bit ? 8 : 0);
    }
  }
}

TEST(LasReader, ExtraBytesPerRecord) {
  TempDir dir;
  LasSpec spec;
  spec.format = 3;
  spec.record_length = 34 + 11;
  spec.points = SamplePoints(true);
  WriteFile(dir / "extra.las", EncodeLas(spec));
  Reconstruction r = ReadReconstruction(dir / "extra.las", SfmFormat::kLas);
  ExpectPoints(spec, ReadAllPoints(*r.points, 2), true, 8);
}

TEST(LasReader, WktRecord) {
  TempDir dir;
  const std::string wkt =
      "PROJCS[\"Amersfoort / RD New\",GEOGCS[\"Amersfoort\"],AUTHORITY[\"EPSG\",\"28992\"]]";
  LasSpec spec;
  spec.minor = 4;
  spec.format = 6;
  spec.global_encoding = 0x10;  // WKT
  spec.points = SamplePoints(false);
  spec.vlrs = {{"SomeOtherUser", 1, "ignored"}, {"LASF_Projection", 2112, wkt + '\0'}};
  WriteFile(dir / "wkt.las", EncodeLas(spec));
  Reconstruction r = ReadReconstruction(dir / "wkt.las", SfmFormat::kAuto);
  EXPECT_EQ(r.declared_crs, wkt);
  ExpectPoints(spec, ReadAllPoints(*r.points), false, 0);

  // The same WKT in an extended VLR after the points.
  spec.vlrs.clear();
  spec.evlrs = {{"LASF_Projection", 2112, wkt}};
  WriteFile(dir / "wkt_evlr.las", EncodeLas(spec));
  r = ReadReconstruction(dir / "wkt_evlr.las", SfmFormat::kAuto);
  EXPECT_EQ(r.declared_crs, wkt);
  EXPECT_TRUE(r.warnings.empty());
  ExpectPoints(spec, ReadAllPoints(*r.points), false, 0);
}

std::string GeoKeys(const std::vector<std::array<uint16_t, 4>>& keys) {
  Bytes b;
  b.Put<uint16_t>(1).Put<uint16_t>(1).Put<uint16_t>(0).Put<uint16_t>(keys.size());
  for (const auto& k : keys) {
    for (uint16_t v : k) b.Put(v);
  }
  return b.str();
}

TEST(LasReader, GeoKeyRecord) {
  struct Case {
    std::vector<std::array<uint16_t, 4>> keys;
    std::optional<std::string> crs;
  };
  for (const Case& c : std::vector<Case>{
           {{{1024, 0, 1, 1}, {3072, 0, 1, 28992}, {4096, 0, 1, 5709}}, "EPSG:28992"},
           {{{1024, 0, 1, 2}, {2048, 0, 1, 4326}}, "EPSG:4326"},
           {{{2048, 0, 1, 4326}, {3072, 0, 1, 32767}}, "EPSG:4326"},  // user-defined projection
           {{{1024, 0, 1, 1}, {3072, 34737, 10, 0}}, std::nullopt},   // not a code
       }) {
    TempDir dir;
    LasSpec spec;
    spec.points = SamplePoints(false);
    spec.vlrs = {{"LASF_Projection", 34735, GeoKeys(c.keys)},
                 {"LASF_Projection", 34737, std::string("RD New|\0", 8)}};
    WriteFile(dir / "geokeys.las", EncodeLas(spec));
    Reconstruction r = ReadReconstruction(dir / "geokeys.las", SfmFormat::kAuto);
    EXPECT_EQ(r.declared_crs, c.crs);
    ExpectPoints(spec, ReadAllPoints(*r.points), false, 0);
  }
  // Both a WKT and GeoKeys without the WKT bit: the GeoKeys win.
  TempDir dir;
  LasSpec spec;
  spec.points = SamplePoints(false);
  spec.vlrs = {{"LASF_Projection", 2112, "GEOGCS[\"WGS 84\"]"},
               {"LASF_Projection", 34735, GeoKeys({{3072, 0, 1, 28992}})}};
  WriteFile(dir / "both.las", EncodeLas(spec));
  EXPECT_EQ(ReadReconstruction(dir / "both.las", SfmFormat::kAuto).declared_crs, "EPSG:28992");
  // A GeoKey directory claiming more keys than it holds.
  spec.vlrs = {{"LASF_Projection", 34735, GeoKeys({{3072, 0, 1, 28992}}).substr(0, 10)}};
  WriteFile(dir / "short.las", EncodeLas(spec));
  EXPECT_NE(ErrorOf([&] {
              ReadReconstruction(dir / "short.las", SfmFormat::kAuto);
            }).find("the GeoKeyDirectory record declares 1 keys but holds only 10 bytes"),
            std::string::npos);
}

TEST(LasErrors, LazFlagRefused) {
  for (uint8_t flag : {uint8_t{0x80}, uint8_t{0x40}}) {
    TempDir dir;
    LasSpec spec;
    spec.format = 3;
    spec.format_flags = flag;
    spec.points = SamplePoints(true);
    WriteFile(dir / "cloud.laz", EncodeLas(spec));
    EXPECT_EQ(ErrorOf([&] { ReadReconstruction(dir / "cloud.laz", SfmFormat::kAuto); }),
              fmt::format("{}: LAZ is not supported; decompress with laszip/pdal first (the point "
                          "data format byte is {:#04x}: it is compressed)",
                          (dir / "cloud.laz").string(), 3 | flag));
  }
}

TEST(LasErrors, TruncatedFile) {
  TempDir dir;
  LasSpec spec;
  spec.format = 1;
  spec.points = SamplePoints(false);
  spec.vlrs = {{"LASF_Projection", 34735, GeoKeys({{3072, 0, 1, 28992}})}};
  const std::string full = EncodeLas(spec);
  const size_t points_at = full.size() - 7 * 28;
  // Inside point 5.
  const size_t cut = points_at + 5 * 28 + 10;
  WriteFile(dir / "cut.las", full.substr(0, cut));
  EXPECT_EQ(ErrorOf([&] { ReadReconstruction(dir / "cut.las", SfmFormat::kAuto); }),
            fmt::format("{}: byte {} (point 5): the file is truncated: the header declares 7 "
                        "points of 28 bytes from byte {}, but the file ends inside point 5",
                        (dir / "cut.las").string(), cut, points_at));
  // Every cut fails with an error, none crashes.
  for (size_t n = 0; n < full.size(); ++n) {
    WriteFile(dir / "cut.las", full.substr(0, n));
    const std::string message = ErrorOf([&] { test::ReadFully(dir / "cut.las", SfmFormat::kLas); });
    EXPECT_NE(message.find("cut.las"), std::string::npos) << n << ": " << message;
  }
}

TEST(LasErrors, RandomByteChangesNeverCrash) {
  TempDir dir;
  LasSpec spec;
  spec.minor = 4;
  spec.format = 7;
  spec.points = SamplePoints(true);
  spec.vlrs = {{"LASF_Projection", 34735, GeoKeys({{3072, 0, 1, 28992}})}};
  spec.evlrs = {{"LASF_Projection", 2112, "GEOGCS[\"WGS 84\"]"}};
  const std::string data = EncodeLas(spec);
  // Changes in the header's first 400 bytes, where they matter most, and anywhere.
  const fs::path f = dir / "f.las";
  const int errors = test::FuzzBytes(f, data, 1000, f, SfmFormat::kLas, 480) +
                     test::FuzzBytes(f, data, 1000, f, SfmFormat::kLas);
  EXPECT_GT(errors, 50);
}

TEST(LasErrors, PointCountDisagreesWithFileSize) {
  TempDir dir;
  LasSpec spec;
  spec.points = SamplePoints(false);
  spec.declared_count = 5;  // 7 records in the file
  WriteFile(dir / "count.las", EncodeLas(spec));
  EXPECT_EQ(ErrorOf([&] { ReadReconstruction(dir / "count.las", SfmFormat::kAuto); }),
            fmt::format("{}: the header declares 5 points, but the file holds 7 point records: "
                        "the point count is wrong",
                        (dir / "count.las").string()));
  spec.declared_count = uint64_t{1} << 40;
  spec.minor = 4;
  spec.format = 6;
  WriteFile(dir / "huge.las", EncodeLas(spec));
  EXPECT_NE(ErrorOf([&] {
              ReadReconstruction(dir / "huge.las", SfmFormat::kAuto);
            }).find("the file is truncated: the header declares 1099511627776 points"),
            std::string::npos);
}

TEST(LasErrors, WrongMagic) {
  TempDir dir;
  LasSpec spec;
  spec.points = SamplePoints(false);
  std::string bytes = EncodeLas(spec);
  bytes[3] = 'X';
  WriteFile(dir / "bad.las", bytes);
  const std::string expected = fmt::format(
      "{}: not a LAS file (it starts with \"LASX\\x00\\x00\\x00\\x00\\x00\\x00\\x00\\x00\\x00"
      "\\x00\\x00\\x00...\"; a LAS file starts with \"LASF\")",
      (dir / "bad.las").string());
  EXPECT_EQ(ErrorOf([&] { DetectSfmFormat(dir / "bad.las"); }), expected);
  EXPECT_EQ(ErrorOf([&] { ReadReconstruction(dir / "bad.las", SfmFormat::kLas); }), expected);
  WriteFile(dir / "text.las", "x,y,z\n1,2,3\n");
  EXPECT_EQ(
      ErrorOf([&] { ReadReconstruction(dir / "text.las", SfmFormat::kAuto); }),
      fmt::format("{}: not a LAS file (it starts with \"x,y,z\\n1,2,3\\n\"; a LAS file starts "
                  "with \"LASF\")",
                  (dir / "text.las").string()));
  WriteFile(dir / "empty.las", "");
  EXPECT_NE(ErrorOf([&] {
              ReadReconstruction(dir / "empty.las", SfmFormat::kAuto);
            }).find("not a LAS file (it is empty"),
            std::string::npos);
}

TEST(LasErrors, UnsupportedHeaders) {
  TempDir dir;
  auto error_for = [&](const LasSpec& spec, auto patch) {
    std::string bytes = EncodeLas(spec);
    patch(bytes);
    WriteFile(dir / "x.las", bytes);
    return ErrorOf([&] { ReadReconstruction(dir / "x.las", SfmFormat::kAuto); });
  };
  LasSpec spec;
  spec.points = SamplePoints(false);
  EXPECT_NE(error_for(spec, [](std::string& b) { b[104] = 4; })
                .find("point data format 4 (with waveform packets) is not supported"),
            std::string::npos);
  EXPECT_NE(error_for(spec, [](std::string& b) { b[24] = 2; }).find("unsupported LAS version 2.2"),
            std::string::npos);
  EXPECT_NE(error_for(spec, [](std::string& b) { b[105] = 10; })
                .find("point record length 10 is shorter than format 0 needs (20)"),
            std::string::npos);
  EXPECT_NE(error_for(spec, [](std::string& b) { std::memset(&b[131], 0, 8); })
                .find("the X scale factor is 0"),
            std::string::npos);
  spec.vlrs = {{"LASF_Projection", 2112, "WKT"}};
  EXPECT_NE(error_for(spec, [](std::string& b) { b[100] = 2; })
                .find("the header declares 2 variable length records, but VLR 1 runs into the "
                      "point data"),
            std::string::npos);
}

TEST(LasReader, ParseSpeed) {
  TempDir dir;
  LasSpec spec;
  spec.format = 3;
  const size_t n = 5'000'000;
  spec.points.reserve(n);
  for (size_t i = 0; i < n; ++i) {
    spec.points.push_back({static_cast<int32_t>(i), static_cast<int32_t>(i * 3),
                           static_cast<int32_t>(i % 1000), static_cast<uint16_t>(i),
                           static_cast<uint8_t>(i % 20), 1000, 2000, 3000});
  }
  WriteFile(dir / "big.las", EncodeLas(spec));
  spec.points.clear();
  spec.points.shrink_to_fit();
  for (int round = 0; round < 2; ++round) {
    const auto start = std::chrono::steady_clock::now();
    Reconstruction r = ReadReconstruction(dir / "big.las", SfmFormat::kLas);
    std::vector<SfmPoint> batch;
    size_t total = 0;
    double checksum = 0;
    while (r.points->Read(batch, 1 << 16) > 0) {
      total += batch.size();
      checksum += batch.back().xyz.z();
      batch.clear();
    }
    const double seconds =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    EXPECT_EQ(total, n);
    std::printf("LAS format 3 parse: %zu points in %.3f s = %.1f M points/s (checksum %g)\n", total,
                seconds, total / seconds / 1e6, checksum);
  }
}

}  // namespace
}  // namespace geolift::ingest
