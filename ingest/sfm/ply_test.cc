// PLY clouds written by the test in all three encodings, with extra properties, list properties
// and face/edge elements around the vertices.
#include <gtest/gtest.h>

#include <chrono>
#include <limits>

#include "ingest/sfm/reconstruction.h"
#include "ingest/sfm/test_util.h"

namespace geolift::ingest {
namespace {

namespace fs = std::filesystem;
using test::Bytes;
using test::ErrorOf;
using test::ReadAllPoints;
using test::TempDir;
using test::WriteFile;

enum class Encoding { kAscii, kLittle, kBig };

struct PlyOptions {
  Encoding encoding = Encoding::kLittle;
  bool double_xyz = false;
  bool ushort_colour = false;
  bool float_colour = false;
  bool faces_before = false;   // a face element (list property) before the vertices
  bool fixed_before = false;   // a fixed-size element before the vertices
  bool elements_after = true;  // face and edge elements after the vertices
  bool vertex_list = false;    // a list property inside the vertex element
  bool colour = true;
};

// Exactly representable in float, so that every encoding carries the same value.
Eigen::Vector3d VertexXyz(size_t i) {
  return {static_cast<double>(i) * 0.125 - 10.0, static_cast<double>(i % 977) * 0.5,
          -static_cast<double>(i % 1013) * 0.25};
}
std::array<uint8_t, 3> VertexRgb(size_t i) {
  return {static_cast<uint8_t>(i % 256), static_cast<uint8_t>((i * 7) % 256),
          static_cast<uint8_t>(255 - i % 256)};
}

// Writes a value of PLY type `type` in the file's encoding.
void PutValue(Bytes& out, Encoding enc, const std::string& type, double v) {
  if (enc == Encoding::kAscii) {
    out.Append(fmt::format("{} ", v));
    return;
  }
  if (type == "uchar")
    out.Put<uint8_t>(static_cast<uint8_t>(v));
  else if (type == "ushort")
    out.Put<uint16_t>(static_cast<uint16_t>(v));
  else if (type == "int")
    out.Put<int32_t>(static_cast<int32_t>(v));
  else if (type == "float")
    out.Put<float>(static_cast<float>(v));
  else if (type == "double")
    out.Put<double>(v);
  else
    throw std::runtime_error("type " + type);
}

void EndRecord(Bytes& out, Encoding enc) {
  if (enc == Encoding::kAscii) out.Append("\n");
}

std::string MakePly(size_t n, const PlyOptions& o) {
  const Encoding enc = o.encoding;
  const std::string xyz = o.double_xyz ? "double" : "float";
  const std::string col = o.ushort_colour ? "ushort" : o.float_colour ? "float" : "uchar";
  std::string header = "ply\n";
  header += enc == Encoding::kAscii    ? "format ascii 1.0\n"
            : enc == Encoding::kLittle ? "format binary_little_endian 1.0\n"
                                       : "format binary_big_endian 1.0\n";
  header += "comment written by geolift's ply_test\nobj_info nothing\n";
  const size_t faces = 3;
  if (o.fixed_before) header += "element camera 2\nproperty float view_px\nproperty int view_id\n";
  if (o.faces_before) {
    header += fmt::format(
        "element face {}\nproperty list uchar int vertex_indices\n"
        "property uchar flags\n",
        faces);
  }
  header += fmt::format("element vertex {}\n", n);
  header +=
      "property " + xyz + " x\nproperty float nx\nproperty " + xyz + " y\nproperty " + xyz + " z\n";
  if (o.colour) {
    header += "property " + col + " red\nproperty " + col + " green\nproperty " + col +
              " blue\nproperty uchar alpha\n";
  }
  if (o.vertex_list) header += "property list uchar double neighbours\n";
  header += "property double quality\nproperty float ny\n";
  if (o.elements_after) {
    header += fmt::format("element face {}\nproperty list int int vertex_indices\n", faces);
    header += "element edge 1\nproperty int vertex1\nproperty int vertex2\n";
  }
  header += "end_header\n";

  Bytes out(enc == Encoding::kBig);
  out.Append(header);
  if (o.fixed_before) {
    for (int c = 0; c < 2; ++c) {
      PutValue(out, enc, "float", 1.5 * c);
      PutValue(out, enc, "int", c);
      EndRecord(out, enc);
    }
  }
  auto put_faces = [&](const std::string& count_type) {
    for (size_t f = 0; f < faces; ++f) {
      const size_t k = 3 + f;  // 3, 4, 5 indices
      PutValue(out, enc, count_type, static_cast<double>(k));
      for (size_t j = 0; j < k; ++j) PutValue(out, enc, "int", static_cast<double>((f + j) % n));
      if (count_type == "uchar") PutValue(out, enc, "uchar", 7);
      EndRecord(out, enc);
    }
  };
  if (o.faces_before) put_faces("uchar");
  for (size_t i = 0; i < n; ++i) {
    const Eigen::Vector3d p = VertexXyz(i);
    const auto rgb = VertexRgb(i);
    PutValue(out, enc, xyz, p.x());
    PutValue(out, enc, "float", 0.5);
    PutValue(out, enc, xyz, p.y());
    PutValue(out, enc, xyz, p.z());
    if (o.colour) {
      for (uint8_t c : rgb) {
        const double v = o.ushort_colour ? c * 257.0 : o.float_colour ? c / 255.0 : c;
        PutValue(out, enc, col, v);
      }
      PutValue(out, enc, "uchar", 200);
    }
    if (o.vertex_list) {
      const size_t k = i % 4;
      PutValue(out, enc, "uchar", static_cast<double>(k));
      for (size_t j = 0; j < k; ++j) PutValue(out, enc, "double", 1e300);
    }
    PutValue(out, enc, "double", -1.0 / 3.0);
    PutValue(out, enc, "float", 0.25);
    EndRecord(out, enc);
  }
  if (o.elements_after) {
    for (size_t f = 0; f < faces; ++f) {
      PutValue(out, enc, "int", 3);
      for (int j = 0; j < 3; ++j) PutValue(out, enc, "int", j);
      EndRecord(out, enc);
    }
    PutValue(out, enc, "int", 0);
    PutValue(out, enc, "int", 1);
    EndRecord(out, enc);
  }
  return out.str();
}

void ExpectCloud(const std::vector<SfmPoint>& points, size_t n, bool colour) {
  ASSERT_EQ(points.size(), n);
  for (size_t i = 0; i < n; ++i) {
    ASSERT_EQ(points[i].point_id, static_cast<int64_t>(i));
    ASSERT_EQ(points[i].xyz, VertexXyz(i)) << "vertex " << i;
    if (colour) {
      ASSERT_TRUE(points[i].rgb.has_value());
      ASSERT_EQ(*points[i].rgb, VertexRgb(i)) << "vertex " << i;
    } else {
      ASSERT_FALSE(points[i].rgb.has_value());
    }
    ASSERT_FALSE(points[i].classification.has_value());
    ASSERT_FALSE(points[i].intensity.has_value());
  }
}

const char* Name(Encoding e) {
  return e == Encoding::kAscii ? "ascii" : e == Encoding::kLittle ? "little" : "big";
}

TEST(PlyReader, AllEncodingsAndLayouts) {
  int cases = 0;
  for (Encoding enc : {Encoding::kAscii, Encoding::kLittle, Encoding::kBig}) {
    for (int layout = 0; layout < 6; ++layout) {
      PlyOptions o;
      o.encoding = enc;
      o.double_xyz = layout % 2 == 1;
      o.ushort_colour = layout == 2;
      o.float_colour = layout == 3;
      o.faces_before = layout == 1 || layout == 4;
      o.fixed_before = layout == 2 || layout == 4;
      o.vertex_list = layout == 4 || layout == 5;
      o.colour = layout != 5;
      SCOPED_TRACE(fmt::format("{} layout {}", Name(enc), layout));
      TempDir dir;
      const size_t n = 1000;
      WriteFile(dir / "cloud.ply", MakePly(n, o));
      EXPECT_EQ(DetectSfmFormat(dir / "cloud.ply"), SfmFormat::kPly);
      Reconstruction r = ReadReconstruction(dir / "cloud.ply", SfmFormat::kAuto);
      EXPECT_EQ(r.format, "ply");
      EXPECT_EQ(r.source_files, std::vector<fs::path>{dir / "cloud.ply"});
      EXPECT_EQ(r.points->TotalHint(), n);
      EXPECT_TRUE(r.warnings.empty());
      ExpectCloud(ReadAllPoints(*r.points, 37), n, o.colour);
      ++cases;
    }
  }
  EXPECT_EQ(cases, 18);
}

TEST(PlyReader, LargeBinaryCloudCrossesChunks) {
  for (Encoding enc : {Encoding::kLittle, Encoding::kBig}) {
    TempDir dir;
    const size_t n = 300'000;  // ~13 MB: several 4 MB chunks, records straddling their ends
    PlyOptions o;
    o.encoding = enc;
    WriteFile(dir / "big.ply", MakePly(n, o));
    Reconstruction r = ReadReconstruction(dir / "big.ply", SfmFormat::kPly);
    ExpectCloud(ReadAllPoints(*r.points, 65536), n, true);
  }
}

TEST(PlyReader, IntensityAndClassification) {
  TempDir dir;
  WriteFile(dir / "c.ply",
            "ply\r\nformat ascii 1.0\r\nelement vertex 2\r\nproperty float x\r\nproperty float "
            "y\r\nproperty float z\r\nproperty ushort intensity\r\nproperty uchar "
            "classification\r\nend_header\r\n1 2 3 65535 6\r\n\r\n4 5 6 17 2\r\n");
  Reconstruction r = ReadReconstruction(dir / "c.ply", SfmFormat::kAuto);
  const auto points = ReadAllPoints(*r.points);
  ASSERT_EQ(points.size(), 2u);
  EXPECT_EQ(points[1].xyz, Eigen::Vector3d(4, 5, 6));
  EXPECT_EQ(points[0].intensity, 65535);
  EXPECT_EQ(points[1].intensity, 17);
  EXPECT_EQ(points[0].classification, 6);
  EXPECT_EQ(points[1].classification, 2);
}

TEST(PlyErrors, TruncatedFiles) {
  TempDir dir;
  PlyOptions o;
  o.elements_after = false;
  o.encoding = Encoding::kLittle;
  const std::string full = MakePly(50, o);
  const size_t header_size = full.find("end_header\n") + 11;
  const size_t record = 4 * 4 + 4 + 8 + 4;  // x nx y z, rgba, quality, ny
  // Fixed-size records: the header check catches the short file before any point is read.
  WriteFile(dir / "cut.ply", full.substr(0, header_size + 10 * record + 5));
  EXPECT_EQ(ErrorOf([&] { ReadReconstruction(dir / "cut.ply", SfmFormat::kAuto); }),
            fmt::format("{}: the header declares 50 vertices ({} bytes with the elements before "
                        "them), but only {} bytes follow the header: the file is truncated or the "
                        "count is wrong",
                        (dir / "cut.ply").string(), 50 * record, 10 * record + 5));
  // With a list property before the vertices the end is found while streaming.
  o.faces_before = true;
  const std::string with_faces = MakePly(50, o);
  const size_t faces_bytes = (1 + 3 * 4 + 1) + (1 + 4 * 4 + 1) + (1 + 5 * 4 + 1);
  const size_t vertices_at = with_faces.find("end_header\n") + 11 + faces_bytes;
  WriteFile(dir / "cut.ply", with_faces.substr(0, vertices_at + 10 * record + 5));
  EXPECT_EQ(ErrorOf([&] { test::ReadFully(dir / "cut.ply"); }),
            fmt::format("{}: byte {} (vertex 10): the file ends inside the vertex element (50 "
                        "declared)",
                        (dir / "cut.ply").string(), vertices_at + 10 * record));
  // Every cut of every encoding fails with an error.
  for (Encoding enc : {Encoding::kAscii, Encoding::kLittle, Encoding::kBig}) {
    o.encoding = enc;
    const std::string data = MakePly(12, o);
    // A cut inside the last ascii line can leave a shorter but valid number: stop before it.
    const size_t limit =
        enc == Encoding::kAscii ? data.rfind('\n', data.size() - 2) + 1 : data.size();
    for (size_t n = 0; n < limit; ++n) {
      WriteFile(dir / "cut.ply", data.substr(0, n));
      const std::string message =
          ErrorOf([&] { test::ReadFully(dir / "cut.ply", SfmFormat::kPly); });
      EXPECT_NE(message.find("cut.ply"), std::string::npos)
          << Name(enc) << " " << n << ": " << message;
    }
  }
  // An ascii file cut after a whole line.
  o.encoding = Encoding::kAscii;
  o.faces_before = false;
  const std::string ascii = MakePly(5, o);
  WriteFile(dir / "cut.ply", ascii.substr(0, ascii.rfind('\n', ascii.size() - 2) + 1));
  EXPECT_EQ(ErrorOf([&] { test::ReadFully(dir / "cut.ply"); }),
            fmt::format("{}:21: the file ends before vertex 4 (the header declares 5)",
                        (dir / "cut.ply").string()));
}

TEST(PlyErrors, RandomByteChangesNeverCrash) {
  TempDir dir;
  int errors = 0;
  for (Encoding enc : {Encoding::kAscii, Encoding::kLittle, Encoding::kBig}) {
    PlyOptions o;
    o.encoding = enc;
    o.faces_before = true;
    o.vertex_list = true;
    errors += test::FuzzBytes(dir / "f.ply", MakePly(20, o), 400, dir / "f.ply", SfmFormat::kPly);
  }
  EXPECT_GT(errors, 100);
}

TEST(PlyErrors, NanCoordinates) {
  TempDir dir;
  for (Encoding enc : {Encoding::kLittle, Encoding::kBig}) {
    std::string data =
        "ply\nformat " +
        std::string(enc == Encoding::kLittle ? "binary_little_endian" : "binary_big_endian") +
        " 1.0\nelement vertex 3\nproperty double x\nproperty double y\nproperty "
        "double z\nend_header\n";
    Bytes b(enc == Encoding::kBig);
    for (int i = 0; i < 9; ++i) {
      b.Put<double>(i == 7 ? std::numeric_limits<double>::quiet_NaN() : i);
    }
    WriteFile(dir / "nan.ply", data + b.str());
    EXPECT_EQ(ErrorOf([&] { test::ReadFully(dir / "nan.ply"); }),
              fmt::format("{}: vertex 2 has coordinates (6, nan, 8)", (dir / "nan.ply").string()));
  }
  WriteFile(dir / "nan.ply",
            "ply\nformat ascii 1.0\nelement vertex 2\nproperty float x\nproperty float y\n"
            "property float z\nend_header\n1 2 3\n4 inf 6\n");
  EXPECT_EQ(ErrorOf([&] { test::ReadFully(dir / "nan.ply"); }),
            fmt::format("{}:9: vertex 1 has coordinates (4, inf, 6)", (dir / "nan.ply").string()));
}

TEST(PlyErrors, BadHeadersAndGarbage) {
  TempDir dir;
  auto error_for = [&](const std::string& content) {
    WriteFile(dir / "bad.ply", content);
    return ErrorOf([&] { test::ReadFully(dir / "bad.ply", SfmFormat::kPly); });
  };
  const std::string p = (dir / "bad.ply").string();
  EXPECT_EQ(error_for("hello world, this is not a cloud\n"),
            p + ": not a PLY file (it starts with \"hello world, thi...\"; a PLY file starts with "
                "\"ply\" on its own line)");
  WriteFile(dir / "garbage.ply", "\x01\x02garbage");
  EXPECT_NE(ErrorOf([&] {
              DetectSfmFormat(dir / "garbage.ply");
            }).find("not a PLY file (it starts with \"\\x01\\x02garbage\""),
            std::string::npos);
  EXPECT_EQ(error_for("ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float "
                      "y\nend_header\n1 2\n"),
            p + ": the vertex element (header line 3) has no scalar z property");
  EXPECT_EQ(error_for("ply\nformat ascii 1.0\nelement face 1\nproperty list uchar int "
                      "vertex_indices\nend_header\n3 0 1 2\n"),
            p + ": the PLY header declares no vertex element");
  EXPECT_EQ(error_for("ply\nformat ascii 1.0\nelement vertex 1\nproperty float128 x\nend_header\n"),
            p + ":4: unknown property type \"float128\"");
  EXPECT_EQ(error_for("ply\nformat binary_middle_endian 1.0\nend_header\n"),
            p + ":2: unknown PLY format \"binary_middle_endian\"");
  EXPECT_EQ(error_for("ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\n"),
            p + ": the PLY header has no end_header line");
  EXPECT_EQ(error_for("ply\nformat ascii 1.0\nelement vertex many\nend_header\n"),
            p + ":3: expected \"element NAME COUNT\", got \"element vertex many\"");
  EXPECT_EQ(error_for("ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float "
                      "y\nproperty float z\nend_header\n1 2 three\n"),
            p + ":8: vertex 0: cannot parse z from \"three\"");
  EXPECT_EQ(error_for("ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float "
                      "y\nproperty float z\nend_header\n1 2\n"),
            p + ":8: vertex 0: expected 3 properties, got \"1 2\"");
  // Corrupt list lengths: in binary (before the vertices) and in ascii (inside them).
  {
    Bytes b;
    b.Append(
        "ply\nformat binary_little_endian 1.0\nelement face 1\nproperty list uint double "
        "idx\nelement vertex 1\nproperty float x\nproperty float y\nproperty float "
        "z\nend_header\n");
    const size_t data_at = b.size();
    b.Put<uint32_t>(0xffffffff).Zeros(12);
    EXPECT_EQ(error_for(b.str()),
              fmt::format("{}: byte {} (face 0): the file ends inside the face element (1 "
                          "declared)",
                          p, data_at));
  }
  EXPECT_EQ(error_for("ply\nformat ascii 1.0\nelement vertex 1\nproperty list uint float l\n"
                      "property float x\nproperty float y\nproperty float z\nend_header\n"
                      "18446744073709551615 1 2 3\n"),
            p + ":9: vertex 0: expected 4 properties, got \"18446744073709551615 1 2 3\"");
  // A count of 2^40 vertices in a small binary file.
  EXPECT_NE(error_for("ply\nformat binary_little_endian 1.0\nelement vertex 1099511627776\n"
                      "property float x\nproperty float y\nproperty float z\nend_header\n" +
                      std::string(24, '\0'))
                .find("the header declares 1099511627776 vertices"),
            std::string::npos);
}

TEST(PlyReader, ParseSpeed) {
  TempDir dir;
  const size_t n = 5'000'000;
  {
    std::string header = fmt::format(
        "ply\nformat binary_little_endian 1.0\nelement vertex {}\nproperty float x\nproperty "
        "float y\nproperty float z\nproperty uchar red\nproperty uchar green\nproperty uchar "
        "blue\nend_header\n",
        n);
    Bytes b;
    b.Append(header);
    b.str().reserve(header.size() + n * 15);
    for (size_t i = 0; i < n; ++i) {
      b.Put<float>(i * 0.5f).Put<float>(1.0f).Put<float>(-2.0f);
      b.Put<uint8_t>(i & 255).Put<uint8_t>(1).Put<uint8_t>(2);
    }
    WriteFile(dir / "big.ply", b.str());
  }
  for (int round = 0; round < 2; ++round) {
    const auto start = std::chrono::steady_clock::now();
    Reconstruction r = ReadReconstruction(dir / "big.ply", SfmFormat::kPly);
    std::vector<SfmPoint> batch;
    size_t total = 0;
    double checksum = 0;
    while (r.points->Read(batch, 1 << 16) > 0) {
      total += batch.size();
      checksum += batch.back().xyz.x();
      batch.clear();
    }
    const double seconds =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    EXPECT_EQ(total, n);
    std::printf("PLY binary parse: %zu points in %.3f s = %.1f M points/s (checksum %g)\n", total,
                seconds, total / seconds / 1e6, checksum);
  }
}

}  // namespace
}  // namespace geolift::ingest
