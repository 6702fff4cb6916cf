// LAS 1.0-1.4 point clouds, uncompressed, point data formats 0-3 and 6-8, streamed.
//
// Coordinates are X*scale+offset as doubles; intensity (uint16 at byte 12) and classification (low
// 5 bits of byte 15 for formats 0-5, the byte at 16 for 6-10) are kept, RGB (formats 2, 3, 7, 8)
// is reduced to 8 bits: when any component in the first chunk of points exceeds 255 the whole file
// is taken as 16-bit colour and shifted right by 8, otherwise the values are used as they are.
// The CRS comes from LASF_Projection records: OGC WKT (2112, in a VLR or a LAS 1.4 EVLR) or the
// GeoKeyDirectory (34735: ProjectedCSTypeGeoKey 3072, else GeographicTypeGeoKey 2048, as
// "EPSG:N"). Following the LAS 1.4 specification, WKT wins when the global encoding's WKT bit is
// set and GeoKeys win otherwise.
#include <algorithm>
#include <cstring>
#include <limits>

#include "core/error.h"
#include "ingest/sfm/byte_reader.h"
#include "ingest/sfm/readers.h"

namespace geolift::ingest::sfm_internal {

namespace {

constexpr size_t kMinHeaderSize = 227;
constexpr size_t kVlrHeaderSize = 54;
constexpr size_t kEvlrHeaderSize = 60;

// Minimum record length per point data format 0..10.
constexpr int kMinRecordLength[] = {20, 28, 26, 34, 57, 63, 30, 36, 38, 59, 67};

struct LasHeader {
  int version_major = 0;
  int version_minor = 0;
  uint16_t global_encoding = 0;
  uint16_t header_size = 0;
  uint32_t offset_to_points = 0;
  uint32_t num_vlrs = 0;
  int format = 0;
  uint16_t record_length = 0;
  uint64_t num_points = 0;
  double scale[3] = {1, 1, 1};
  double offset[3] = {0, 0, 0};
  uint64_t start_of_waveform = 0;    // 1.3+
  uint64_t start_of_first_evlr = 0;  // 1.4
  uint32_t num_evlrs = 0;            // 1.4
};

// Scale factors and offsets any real cloud has: a scale past kMaxLasScale (1 km a step) or an
// offset past kMaxLasOffset (a million km) would put its points off the Earth, every one of them.
constexpr double kMinLasScale = 1e-12;
constexpr double kMaxLasScale = 1e3;
constexpr double kMaxLasOffset = 1e9;

std::string ReadAt(std::FILE* file, const std::string& name, uint64_t offset, size_t bytes) {
  std::string data(bytes, '\0');
  if (fseeko(file, static_cast<off_t>(offset), SEEK_SET) != 0 ||
      std::fread(data.data(), 1, bytes, file) != bytes) {
    Fail("{}: byte {}: cannot read {} bytes", name, offset, bytes);
  }
  return data;
}

std::string TrimNuls(std::string s) {
  const size_t end = s.find_last_not_of('\0');
  s.resize(end == std::string::npos ? 0 : end + 1);
  return s;
}

// "EPSG:N" from a GeoKeyDirectoryTag record, or nullopt.
std::optional<std::string> EpsgFromGeoKeys(std::string_view payload, const std::string& where) {
  if (payload.size() < 8) Fail("{}: the GeoKeyDirectory record is shorter than its header", where);
  const uint16_t num_keys = LoadLittleEndian<uint16_t>(payload.data() + 6);
  if (payload.size() < 8 + 8 * static_cast<size_t>(num_keys)) {
    Fail("{}: the GeoKeyDirectory record declares {} keys but holds only {} bytes", where, num_keys,
         payload.size());
  }
  std::optional<uint16_t> projected, geographic;
  for (size_t k = 0; k < num_keys; ++k) {
    const char* entry = payload.data() + 8 + 8 * k;
    const uint16_t key_id = LoadLittleEndian<uint16_t>(entry);
    const uint16_t location = LoadLittleEndian<uint16_t>(entry + 2);
    const uint16_t value = LoadLittleEndian<uint16_t>(entry + 6);
    // Location 0: the value is the code itself. 0 and 32767 mean undefined / user-defined.
    if (location != 0 || value == 0 || value >= 32767) continue;
    if (key_id == 3072) projected = value;
    if (key_id == 2048) geographic = value;
  }
  if (projected) return fmt::format("EPSG:{}", *projected);
  if (geographic) return fmt::format("EPSG:{}", *geographic);
  return std::nullopt;
}

class LasPointSource : public PointSource {
 public:
  LasPointSource(const fs::path& path, const LasHeader& header)
      : file_(path), name_(path.string()), header_(header) {
    file_.Seek(header.offset_to_points);
    switch (header.format) {
      case 2:
        rgb_offset_ = 20;
        break;
      case 3:
        rgb_offset_ = 28;
        break;
      case 7:
      case 8:
        rgb_offset_ = 30;
        break;
      default:
        break;
    }
  }

  std::optional<uint64_t> TotalHint() const override { return header_.num_points; }

  size_t Read(std::vector<SfmPoint>& out, size_t max_points) override {
    const size_t n =
        static_cast<size_t>(std::min<uint64_t>(max_points, header_.num_points - next_));
    if (n == 0) return 0;
    out.reserve(out.size() + n);
    const size_t length = header_.record_length;
    size_t done = 0;
    while (done < n) {
      const size_t available = file_.Fill(length);
      if (available < length) {
        Fail("{}: byte {} (point {}): the file ends inside the point records ({} declared)", name_,
             file_.offset(), next_, header_.num_points);
      }
      const size_t k = std::min(available / length, n - done);
      if (!colour_shift_) DecideColourShift(available / length);
      if (header_.format >= 6) {
        Decode<true>(file_.data(), k, out);
      } else {
        Decode<false>(file_.data(), k, out);
      }
      file_.Consume(k * length);
      next_ += k;
      done += k;
    }
    return n;
  }

 private:
  // 16-bit colour (>> 8) when any component of the points in the first chunk exceeds 255.
  void DecideColourShift(size_t records_in_buffer) {
    colour_shift_ = 0;
    if (!rgb_offset_) return;
    const size_t k = std::min<uint64_t>(records_in_buffer, header_.num_points - next_);
    const char* data = file_.data();
    for (size_t i = 0; i < k; ++i) {
      const char* rgb = data + i * header_.record_length + *rgb_offset_;
      if (LoadLittleEndian<uint16_t>(rgb) > 255 || LoadLittleEndian<uint16_t>(rgb + 2) > 255 ||
          LoadLittleEndian<uint16_t>(rgb + 4) > 255) {
        colour_shift_ = 8;
        return;
      }
    }
  }

  template <bool kExtendedFormat>
  void Decode(const char* data, size_t k, std::vector<SfmPoint>& out) {
    const size_t length = header_.record_length;
    const double sx = header_.scale[0], sy = header_.scale[1], sz = header_.scale[2];
    const double ox = header_.offset[0], oy = header_.offset[1], oz = header_.offset[2];
    const bool has_rgb = rgb_offset_.has_value();
    const size_t rgb_offset = rgb_offset_.value_or(0);
    const int shift = *colour_shift_;
    int64_t id = static_cast<int64_t>(next_);
    for (size_t i = 0; i < k; ++i, ++id) {
      const char* p = data + i * length;
      SfmPoint& point = out.emplace_back();
      point.point_id = id;
      point.xyz = {LoadLittleEndian<int32_t>(p) * sx + ox,
                   LoadLittleEndian<int32_t>(p + 4) * sy + oy,
                   LoadLittleEndian<int32_t>(p + 8) * sz + oz};
      point.intensity = LoadLittleEndian<uint16_t>(p + 12);
      if constexpr (kExtendedFormat) {
        point.classification = static_cast<uint8_t>(p[16]);
      } else {
        point.classification = static_cast<uint8_t>(p[15] & 0x1f);
      }
      if (has_rgb) {
        const char* rgb = p + rgb_offset;
        point.rgb = std::array<uint8_t, 3>{
            static_cast<uint8_t>(std::min<int>(LoadLittleEndian<uint16_t>(rgb) >> shift, 255)),
            static_cast<uint8_t>(std::min<int>(LoadLittleEndian<uint16_t>(rgb + 2) >> shift, 255)),
            static_cast<uint8_t>(std::min<int>(LoadLittleEndian<uint16_t>(rgb + 4) >> shift, 255))};
      }
    }
  }

  ChunkedFile file_;
  std::string name_;
  LasHeader header_;
  std::optional<size_t> rgb_offset_;  // formats with RGB
  std::optional<int> colour_shift_;
  uint64_t next_ = 0;
};

LasHeader ParseHeader(std::string_view bytes, uint64_t file_size, const std::string& name,
                      std::vector<std::string>& warnings) {
  if (bytes.size() < kMinHeaderSize) {
    Fail("{}: the file ends inside the LAS header ({} bytes; a header has at least {})", name,
         bytes.size(), kMinHeaderSize);
  }
  LasHeader h;
  h.global_encoding = LoadLittleEndian<uint16_t>(bytes.data() + 6);
  h.version_major = static_cast<uint8_t>(bytes[24]);
  h.version_minor = static_cast<uint8_t>(bytes[25]);
  if (h.version_major != 1 || h.version_minor > 4) {
    Fail("{}: byte 24: unsupported LAS version {}.{} (1.0 to 1.4 are read)", name, h.version_major,
         h.version_minor);
  }
  h.header_size = LoadLittleEndian<uint16_t>(bytes.data() + 94);
  const size_t needed_header = h.version_minor >= 4 ? 375 : h.version_minor == 3 ? 235 : 227;
  if (h.header_size < needed_header) {
    Fail("{}: byte 94: header size {} is smaller than LAS 1.{} requires ({})", name, h.header_size,
         h.version_minor, needed_header);
  }
  if (h.header_size > file_size || bytes.size() < needed_header) {
    Fail("{}: the file ends inside the LAS header ({} bytes, header size {})", name, file_size,
         h.header_size);
  }
  h.offset_to_points = LoadLittleEndian<uint32_t>(bytes.data() + 96);
  h.num_vlrs = LoadLittleEndian<uint32_t>(bytes.data() + 100);
  const uint8_t format_byte = static_cast<uint8_t>(bytes[104]);
  if (format_byte & 0xc0) {
    Fail(
        "{}: LAZ is not supported; decompress with laszip/pdal first (the point data format byte "
        "is {:#04x}: it is compressed)",
        name, format_byte);
  }
  h.format = format_byte & 0x3f;
  if (h.format == 4 || h.format == 5 || h.format == 9 || h.format == 10) {
    Fail(
        "{}: byte 104: point data format {} (with waveform packets) is not supported; formats "
        "0-3 and 6-8 are read",
        name, h.format);
  }
  if (h.format > 10) {
    Fail("{}: byte 104: unknown point data format {}", name, h.format);
  }
  h.record_length = LoadLittleEndian<uint16_t>(bytes.data() + 105);
  if (h.record_length < kMinRecordLength[h.format]) {
    Fail("{}: byte 105: point record length {} is shorter than format {} needs ({})", name,
         h.record_length, h.format, kMinRecordLength[h.format]);
  }
  h.num_points = LoadLittleEndian<uint32_t>(bytes.data() + 107);
  if (h.version_minor >= 4) {
    const uint64_t count64 = LoadLittleEndian<uint64_t>(bytes.data() + 247);
    if (count64 != 0) {
      if (h.num_points != 0 && h.num_points != count64) {
        warnings.push_back(
            fmt::format("{}: the legacy point count {} differs from the LAS 1.4 "
                        "count {}; using the latter",
                        name, h.num_points, count64));
      }
      h.num_points = count64;
    }
  }
  const char* axes = "XYZ";
  for (int a = 0; a < 3; ++a) {
    h.scale[a] = LoadLittleEndian<double>(bytes.data() + 131 + 8 * a);
    h.offset[a] = LoadLittleEndian<double>(bytes.data() + 155 + 8 * a);
    if (!(std::abs(h.scale[a]) >= kMinLasScale && std::abs(h.scale[a]) <= kMaxLasScale)) {
      Fail(
          "{}: byte {}: the {} scale factor is {} (a usable one is {} to {}, typically 0.01 or "
          "0.001)",
          name, 131 + 8 * a, axes[a], Num(h.scale[a]), kMinLasScale, kMaxLasScale);
    }
    if (!(std::abs(h.offset[a]) <= kMaxLasOffset)) {
      Fail("{}: byte {}: the {} offset is {} (a usable one is within +-{})", name, 155 + 8 * a,
           axes[a], Num(h.offset[a]), kMaxLasOffset);
    }
  }
  if (h.version_minor >= 3) h.start_of_waveform = LoadLittleEndian<uint64_t>(bytes.data() + 227);
  if (h.version_minor >= 4) {
    h.start_of_first_evlr = LoadLittleEndian<uint64_t>(bytes.data() + 235);
    h.num_evlrs = LoadLittleEndian<uint32_t>(bytes.data() + 243);
  }
  if (h.offset_to_points < h.header_size || h.offset_to_points > file_size) {
    Fail(
        "{}: byte 96: the point data offset {} lies outside the file (header size {}, file size "
        "{})",
        name, h.offset_to_points, h.header_size, file_size);
  }
  return h;
}

// Checks the point count against the file size: a short file fails naming the point where it
// ends; a longer one fails when the extra bytes hold whole records that no EVLR or waveform
// block explains.
void CheckPointCount(const LasHeader& h, uint64_t file_size, const std::string& name,
                     std::vector<std::string>& warnings) {
  const uint64_t room = file_size - h.offset_to_points;
  const uint64_t length = h.record_length;
  if (h.num_points > room / length) {
    const uint64_t whole = room / length;
    Fail(
        "{}: byte {} (point {}): the file is truncated: the header declares {} points of {} "
        "bytes from byte {}, but the file ends {} point {}",
        name, file_size, whole, h.num_points, length, h.offset_to_points,
        room % length == 0 ? "before" : "inside", whole);
  }
  const uint64_t points_end = h.offset_to_points + h.num_points * length;
  uint64_t data_end = file_size;  // where whatever follows the points begins
  if (h.version_minor >= 4 && h.num_evlrs > 0 && h.start_of_first_evlr != 0) {
    data_end = std::min(data_end, h.start_of_first_evlr);
  }
  // Waveform packets in the file itself (global encoding bit 1).
  if (h.version_minor >= 3 && (h.global_encoding & 0x2) && h.start_of_waveform != 0) {
    data_end = std::min(data_end, h.start_of_waveform);
  }
  if (data_end < points_end) {
    Fail(
        "{}: the header declares {} points ending at byte {}, but extended records or waveform "
        "data start at byte {}",
        name, h.num_points, points_end, data_end);
  }
  const uint64_t extra = data_end - points_end;
  if (extra >= length) {
    Fail(
        "{}: the header declares {} points, but the file holds {} point records: the point "
        "count is wrong",
        name, h.num_points, h.num_points + extra / length);
  }
  if (extra > 0) {
    warnings.push_back(
        fmt::format("{}: {} bytes after the last point record are ignored", name, extra));
  }
}

// Reads the VLRs (and LAS 1.4 EVLRs) for the CRS.
std::optional<std::string> ReadCrs(std::FILE* file, const LasHeader& h, uint64_t file_size,
                                   const std::string& name) {
  std::optional<std::string> wkt, epsg;
  uint64_t pos = h.header_size;
  for (uint32_t i = 0; i < h.num_vlrs; ++i) {
    if (pos + kVlrHeaderSize > h.offset_to_points) {
      Fail(
          "{}: byte {} (VLR {}): the header declares {} variable length records, but VLR {} runs "
          "into the point data at byte {}",
          name, pos, i, h.num_vlrs, i, h.offset_to_points);
    }
    const std::string vlr = ReadAt(file, name, pos, kVlrHeaderSize);
    const std::string user_id = TrimNuls(vlr.substr(2, 16));
    const uint16_t record_id = LoadLittleEndian<uint16_t>(vlr.data() + 18);
    const uint16_t length = LoadLittleEndian<uint16_t>(vlr.data() + 20);
    const uint64_t payload_at = pos + kVlrHeaderSize;
    if (payload_at + length > h.offset_to_points) {
      Fail("{}: byte {} (VLR {}): its {} bytes run into the point data at byte {}", name, pos, i,
           length, h.offset_to_points);
    }
    if (user_id == "LASF_Projection" && (record_id == 2112 || record_id == 34735)) {
      const std::string payload = ReadAt(file, name, payload_at, length);
      const std::string where = fmt::format("{}: byte {} (VLR {})", name, pos, i);
      if (record_id == 2112) {
        wkt = TrimNuls(payload);
      } else {
        epsg = EpsgFromGeoKeys(payload, where);
      }
    }
    pos = payload_at + length;
  }
  if (h.version_minor >= 4 && h.num_evlrs > 0) {
    pos = h.start_of_first_evlr;
    for (uint32_t i = 0; i < h.num_evlrs; ++i) {
      if (pos > file_size || file_size - pos < kEvlrHeaderSize) {
        Fail(
            "{}: byte {} (EVLR {}): the file ends inside the extended variable length records "
            "({} declared)",
            name, pos, i, h.num_evlrs);
      }
      const std::string evlr = ReadAt(file, name, pos, kEvlrHeaderSize);
      const std::string user_id = TrimNuls(evlr.substr(2, 16));
      const uint16_t record_id = LoadLittleEndian<uint16_t>(evlr.data() + 18);
      const uint64_t length = LoadLittleEndian<uint64_t>(evlr.data() + 20);
      const uint64_t payload_at = pos + kEvlrHeaderSize;
      if (length > file_size - payload_at) {
        Fail("{}: byte {} (EVLR {}): its {} bytes run past the end of the file", name, pos, i,
             length);
      }
      if (user_id == "LASF_Projection" && record_id == 2112 && length <= (16u << 20)) {
        wkt = TrimNuls(ReadAt(file, name, payload_at, length));
      } else if (user_id == "LASF_Projection" && record_id == 34735 && length <= 65535) {
        epsg = EpsgFromGeoKeys(ReadAt(file, name, payload_at, length),
                               fmt::format("{}: byte {} (EVLR {})", name, pos, i));
      }
      pos = payload_at + length;
    }
  }
  if (wkt && wkt->empty()) wkt.reset();
  const bool wkt_bit = (h.global_encoding & 0x10) != 0;
  if (wkt && (wkt_bit || !epsg)) return wkt;
  return epsg;
}

}  // namespace

Reconstruction ReadLas(const fs::path& las_file) {
  const std::string name = las_file.string();
  std::error_code ec;
  const uint64_t file_size = fs::file_size(las_file, ec);
  if (ec) Fail("{}: cannot read its size: {}", name, ec.message());
  UniqueFile file = OpenFile(las_file);
  std::string head(std::min<uint64_t>(file_size, 375), '\0');
  if (std::fread(head.data(), 1, head.size(), file.get()) != head.size()) {
    Fail("{}: cannot read the header", name);
  }
  if (head.rfind("LASF", 0) != 0) {
    Fail("{}: not a LAS file ({}; a LAS file starts with \"LASF\")", name, DescribeStart(head));
  }
  Reconstruction out;
  out.format = "las";
  const LasHeader header = ParseHeader(head, file_size, name, out.warnings);
  CheckPointCount(header, file_size, name, out.warnings);
  out.declared_crs = ReadCrs(file.get(), header, file_size, name);
  out.points = std::make_unique<LasPointSource>(las_file, header);
  out.source_files = {las_file};
  return out;
}

}  // namespace geolift::ingest::sfm_internal
