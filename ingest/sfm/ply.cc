// PLY point clouds (ascii, binary_little_endian, binary_big_endian), streamed.
//
// The vertex element gives the points: x, y, z (any scalar type), optional colour red/green/blue
// (or diffuse_red/...; uchar as is, ushort scaled by >> 8, float/double in 0..1 scaled by 255; a
// component outside its type's range is an error, not clamped), optional intensity (integer types,
// clamped to 16 bits) and classification (integer types, clamped to 8 bits). Every other property
// and element (normals, faces, edges, ...) is skipped, list properties included. Point ids are the
// vertex indices 0..N-1. When the vertices are the last element, data after the declared count is
// an error (it would be lost).
#include <algorithm>
#include <cstring>
#include <limits>

#include "core/error.h"
#include "ingest/sfm/byte_reader.h"
#include "ingest/sfm/readers.h"

namespace geolift::ingest::sfm_internal {

namespace {

enum class PlyType { kInt8, kUint8, kInt16, kUint16, kInt32, kUint32, kFloat32, kFloat64 };

size_t TypeSize(PlyType type) {
  switch (type) {
    case PlyType::kInt8:
    case PlyType::kUint8:
      return 1;
    case PlyType::kInt16:
    case PlyType::kUint16:
      return 2;
    case PlyType::kInt32:
    case PlyType::kUint32:
    case PlyType::kFloat32:
      return 4;
    case PlyType::kFloat64:
      return 8;
  }
  return 0;
}

bool IsInteger(PlyType type) { return type != PlyType::kFloat32 && type != PlyType::kFloat64; }

std::optional<PlyType> ParseType(std::string_view name) {
  struct Entry {
    const char* name;
    PlyType type;
  };
  static constexpr Entry kTypes[] = {
      {"char", PlyType::kInt8},       {"int8", PlyType::kInt8},       {"uchar", PlyType::kUint8},
      {"uint8", PlyType::kUint8},     {"short", PlyType::kInt16},     {"int16", PlyType::kInt16},
      {"ushort", PlyType::kUint16},   {"uint16", PlyType::kUint16},   {"int", PlyType::kInt32},
      {"int32", PlyType::kInt32},     {"uint", PlyType::kUint32},     {"uint32", PlyType::kUint32},
      {"float", PlyType::kFloat32},   {"float32", PlyType::kFloat32}, {"double", PlyType::kFloat64},
      {"float64", PlyType::kFloat64},
  };
  for (const Entry& e : kTypes) {
    if (name == e.name) return e.type;
  }
  return std::nullopt;
}

template <bool kBigEndian, typename T>
inline T Load(const char* p) {
  if constexpr (kBigEndian) {
    return LoadBigEndian<T>(p);
  } else {
    return LoadLittleEndian<T>(p);
  }
}

template <bool kBigEndian>
inline double LoadAsDouble(const char* p, PlyType type) {
  switch (type) {
    case PlyType::kInt8:
      return static_cast<int8_t>(*p);
    case PlyType::kUint8:
      return static_cast<uint8_t>(*p);
    case PlyType::kInt16:
      return Load<kBigEndian, int16_t>(p);
    case PlyType::kUint16:
      return Load<kBigEndian, uint16_t>(p);
    case PlyType::kInt32:
      return Load<kBigEndian, int32_t>(p);
    case PlyType::kUint32:
      return Load<kBigEndian, uint32_t>(p);
    case PlyType::kFloat32:
      return Load<kBigEndian, float>(p);
    case PlyType::kFloat64:
      return Load<kBigEndian, double>(p);
  }
  return 0;
}

// The largest colour component of `type`: 255 for 8 and 32 bit integers, 65535 for 16 bit ones,
// 1 for floating point.
inline double MaxColour(PlyType type) {
  switch (type) {
    case PlyType::kInt16:
    case PlyType::kUint16:
      return 65535.0;
    case PlyType::kFloat32:
    case PlyType::kFloat64:
      return 1.0;
    default:
      return 255.0;
  }
}

// A colour component of `type` as 8 bits; nullopt when it is outside 0..MaxColour(type) (it used
// to be clamped: 999 became 255, silently).
inline std::optional<uint8_t> ColourByte(double value, PlyType type) {
  if (!(value >= 0 && value <= MaxColour(type))) return std::nullopt;
  switch (type) {
    case PlyType::kInt16:
    case PlyType::kUint16:
      return static_cast<uint8_t>(static_cast<int>(value) >> 8);
    case PlyType::kFloat32:
    case PlyType::kFloat64:
      return static_cast<uint8_t>(std::lround(value * 255.0));
    default:
      return static_cast<uint8_t>(value);
  }
}

struct PlyProperty {
  std::string name;
  PlyType type = PlyType::kFloat32;  // the item type for lists
  bool is_list = false;
  PlyType count_type = PlyType::kUint8;
};

struct PlyElement {
  std::string name;
  uint64_t count = 0;
  std::vector<PlyProperty> properties;
  int64_t header_line = 0;
  // The record size when no property is a list.
  std::optional<size_t> FixedSize() const {
    size_t size = 0;
    for (const PlyProperty& p : properties) {
      if (p.is_list) return std::nullopt;
      size += TypeSize(p.type);
    }
    return size;
  }
};

enum class PlyEncoding { kAscii, kBinaryLittleEndian, kBinaryBigEndian };

struct PlyHeader {
  PlyEncoding encoding = PlyEncoding::kAscii;
  std::vector<PlyElement> elements;
  size_t vertex_element = 0;
  uint64_t data_offset = 0;  // the byte after end_header's newline
  int64_t header_lines = 0;
};

// Indices into the vertex element's properties of the fields we use.
struct VertexFields {
  int x = 0, y = 0, z = 0;
  std::optional<std::array<int, 3>> colour;  // red, green, blue
  std::optional<int> intensity, classification;
};

PlyHeader ParseHeader(ChunkedFile& file) {
  const std::string name = file.path().string();
  constexpr size_t kMaxHeader = 16 << 20;
  // Find "end_header": make the buffer larger until it holds the whole header.
  size_t want = 64 << 10;
  size_t header_end = std::string_view::npos;
  for (;;) {
    const size_t got = file.Fill(std::min<uint64_t>(want, file.size()));
    const std::string_view text(file.data(), got);
    size_t search_from = 0;
    while (true) {
      const size_t at = text.find("end_header", search_from);
      if (at == std::string_view::npos) break;
      if (at == 0 || text[at - 1] == '\n') {
        const size_t nl = text.find('\n', at);
        if (nl != std::string_view::npos) header_end = nl + 1;
        break;
      }
      search_from = at + 1;
    }
    if (header_end != std::string_view::npos) break;
    if (got >= file.size() || got >= kMaxHeader) {
      Fail("{}: the PLY header has no end_header line{}", name,
           got >= kMaxHeader ? " in its first 16 MB" : "");
    }
    want = got * 2;
  }

  PlyHeader header;
  TextLines lines(std::string_view(file.data(), header_end));
  std::string_view line;
  std::vector<std::string_view> tokens;
  bool have_format = false;
  bool ended = false;
  while (!ended && lines.Next(line)) {
    const std::string where = fmt::format("{}:{}", name, lines.line_number());
    line = Trim(line);
    if (lines.line_number() == 1) {
      if (line != "ply") Fail("{}: not a PLY file (the first line is not \"ply\")", where);
      continue;
    }
    SplitWhitespace(line, tokens);
    if (tokens.empty()) continue;
    const std::string_view keyword = tokens[0];
    if (keyword == "comment" || keyword == "obj_info") continue;
    if (keyword == "format") {
      if (tokens.size() != 3) Fail("{}: expected \"format ENCODING 1.0\", got \"{}\"", where, line);
      if (tokens[1] == "ascii") {
        header.encoding = PlyEncoding::kAscii;
      } else if (tokens[1] == "binary_little_endian") {
        header.encoding = PlyEncoding::kBinaryLittleEndian;
      } else if (tokens[1] == "binary_big_endian") {
        header.encoding = PlyEncoding::kBinaryBigEndian;
      } else {
        Fail("{}: unknown PLY format \"{}\"", where, tokens[1]);
      }
      if (tokens[2] != "1.0") Fail("{}: unsupported PLY version \"{}\"", where, tokens[2]);
      have_format = true;
    } else if (keyword == "element") {
      PlyElement element;
      if (tokens.size() != 3 || !ParseNumber(tokens[2], element.count)) {
        Fail("{}: expected \"element NAME COUNT\", got \"{}\"", where, line);
      }
      element.name = std::string(tokens[1]);
      element.header_line = lines.line_number();
      header.elements.push_back(std::move(element));
    } else if (keyword == "property") {
      if (header.elements.empty()) Fail("{}: a property before any element", where);
      PlyProperty property;
      if (tokens.size() == 5 && tokens[1] == "list") {
        const auto count_type = ParseType(tokens[2]);
        const auto item_type = ParseType(tokens[3]);
        if (!count_type || !item_type) Fail("{}: unknown type in \"{}\"", where, line);
        if (!IsInteger(*count_type)) Fail("{}: a list count must have an integer type", where);
        property.is_list = true;
        property.count_type = *count_type;
        property.type = *item_type;
        property.name = std::string(tokens[4]);
      } else if (tokens.size() == 3) {
        const auto type = ParseType(tokens[1]);
        if (!type) Fail("{}: unknown property type \"{}\"", where, tokens[1]);
        property.type = *type;
        property.name = std::string(tokens[2]);
      } else {
        Fail(
            "{}: expected \"property TYPE NAME\" or \"property list COUNT_TYPE TYPE NAME\", got "
            "\"{}\"",
            where, line);
      }
      header.elements.back().properties.push_back(std::move(property));
    } else if (keyword == "end_header") {
      ended = true;
    } else {
      Fail("{}: unknown PLY header line \"{}\"", where, line);
    }
  }
  if (!have_format) Fail("{}: the PLY header has no format line", name);
  header.header_lines = lines.line_number();
  header.data_offset = header_end;
  file.Consume(header_end);
  return header;
}

VertexFields FindVertexFields(const PlyElement& vertex, const std::string& name,
                              std::vector<std::string>& warnings) {
  // The first scalar property with one of `names`.
  auto find = [&](std::initializer_list<const char*> names) -> std::optional<int> {
    for (const char* wanted : names) {
      for (size_t i = 0; i < vertex.properties.size(); ++i) {
        if (vertex.properties[i].name == wanted && !vertex.properties[i].is_list) {
          return static_cast<int>(i);
        }
      }
    }
    return std::nullopt;
  };
  VertexFields fields;
  for (const auto& [index, axis] :
       {std::pair{&fields.x, "x"}, {&fields.y, "y"}, {&fields.z, "z"}}) {
    const std::optional<int> found = find({axis});
    if (!found) {
      Fail("{}: the vertex element (header line {}) has no scalar {} property", name,
           vertex.header_line, axis);
    }
    *index = *found;
  }
  const auto red = find({"red", "diffuse_red", "r"});
  const auto green = find({"green", "diffuse_green", "g"});
  const auto blue = find({"blue", "diffuse_blue", "b"});
  if (red && green && blue) {
    fields.colour = std::array<int, 3>{*red, *green, *blue};
  } else if (red || green || blue) {
    warnings.push_back(
        fmt::format("{}: the vertices have only some of red, green and blue; "
                    "reading them without colour",
                    name));
  }
  auto integer = [&](std::optional<int> index) {
    return index && IsInteger(vertex.properties[*index].type) ? index : std::nullopt;
  };
  fields.intensity = integer(find({"intensity", "scalar_intensity", "scalar_Intensity"}));
  fields.classification = integer(find({"classification", "scalar_classification", "class"}));
  return fields;
}

class PlyPointSource : public PointSource {
 public:
  PlyPointSource(std::unique_ptr<ChunkedFile> file, PlyHeader header, VertexFields fields)
      : file_(std::move(file)),
        name_(file_->path().string()),
        header_(std::move(header)),
        vertex_(header_.elements[header_.vertex_element]),
        fields_(fields),
        line_number_(header_.header_lines) {
    if (auto size = vertex_.FixedSize()) {
      fixed_size_ = *size;  // x, y and z: at least 3 bytes
      size_t offset = 0;
      offsets_.reserve(vertex_.properties.size());
      for (const PlyProperty& p : vertex_.properties) {
        offsets_.push_back(offset);
        offset += TypeSize(p.type);
      }
    }
  }

  std::optional<uint64_t> TotalHint() const override { return vertex_.count; }

  size_t Read(std::vector<SfmPoint>& out, size_t max_points) override {
    if (!at_vertices_) {
      SkipElementsBeforeVertices();
      at_vertices_ = true;
    }
    const size_t n = static_cast<size_t>(std::min<uint64_t>(max_points, vertex_.count - next_));
    if (n == 0) {
      CheckNothingAfterVertices();
      return 0;
    }
    out.reserve(out.size() + n);
    switch (header_.encoding) {
      case PlyEncoding::kAscii:
        ReadAscii(out, n);
        break;
      case PlyEncoding::kBinaryLittleEndian:
        ReadBinary<false>(out, n);
        break;
      case PlyEncoding::kBinaryBigEndian:
        ReadBinary<true>(out, n);
        break;
    }
    return n;
  }

 private:
  [[noreturn]] void FailTruncated(const PlyElement& element, uint64_t index) const {
    if (header_.encoding == PlyEncoding::kAscii) {
      Fail("{}:{}: the file ends before {} {} (the header declares {})", name_, line_number_ + 1,
           element.name, index, element.count);
    }
    Fail("{}: byte {} ({} {}): the file ends inside the {} element ({} declared)", name_,
         file_->offset(), element.name, index, element.name, element.count);
  }

  // --- Binary ---

  // The size of the record at data() (lists included), making sure it is all in the buffer.
  template <bool kBigEndian>
  size_t VariableRecordSize(const PlyElement& element, uint64_t index,
                            std::vector<size_t>* offsets) {
    size_t size = 0;
    if (offsets) offsets->clear();
    for (const PlyProperty& p : element.properties) {
      if (offsets) offsets->push_back(size);
      if (!p.is_list) {
        size += TypeSize(p.type);
        continue;
      }
      const size_t count_size = TypeSize(p.count_type);
      if (file_->Fill(size + count_size) < size + count_size) FailTruncated(element, index);
      const double count = LoadAsDouble<kBigEndian>(file_->data() + size, p.count_type);
      if (count < 0) {
        Fail("{}: byte {} ({} {}): list property {} has a negative length {}", name_,
             file_->offset() + size, element.name, index, p.name, count);
      }
      // Checked against the bytes left before anything is buffered: a corrupt count must not
      // make us allocate gigabytes.
      const uint64_t left = file_->size() - file_->offset();
      if (count > static_cast<double>(left)) FailTruncated(element, index);
      size += count_size + static_cast<size_t>(count) * TypeSize(p.type);
      if (size > left) FailTruncated(element, index);
    }
    if (file_->Fill(size) < size) FailTruncated(element, index);
    return size;
  }

  template <bool kBigEndian>
  void SkipBinaryElement(const PlyElement& element) {
    if (auto size = element.FixedSize()) {
      const uint64_t bytes = element.count * *size;
      if (element.count != 0 && bytes / element.count != *size) {
        Fail("{}: element {} is too large", name_, element.name);
      }
      if (bytes > file_->size() - std::min(file_->offset(), file_->size())) {
        Fail("{}: byte {}: the file ends inside the {} element ({} records of {} bytes declared)",
             name_, file_->size(), element.name, element.count, *size);
      }
      file_->Seek(file_->offset() + bytes);
      return;
    }
    for (uint64_t i = 0; i < element.count; ++i) {
      file_->Consume(VariableRecordSize<kBigEndian>(element, i, nullptr));
    }
  }

  template <bool kBigEndian>
  inline void DecodeVertex(const char* record, const size_t* offsets, uint64_t index,
                           std::vector<SfmPoint>& out) {
    const auto& props = vertex_.properties;
    SfmPoint& point = out.emplace_back();
    point.point_id = static_cast<int64_t>(index);
    point.xyz.x() = LoadAsDouble<kBigEndian>(record + offsets[fields_.x], props[fields_.x].type);
    point.xyz.y() = LoadAsDouble<kBigEndian>(record + offsets[fields_.y], props[fields_.y].type);
    point.xyz.z() = LoadAsDouble<kBigEndian>(record + offsets[fields_.z], props[fields_.z].type);
    if (!std::isfinite(point.xyz.x()) || !std::isfinite(point.xyz.y()) ||
        !std::isfinite(point.xyz.z())) {
      FailNotFinite(index, point.xyz);
    }
    if (fields_.colour) {
      std::array<uint8_t, 3> rgb;
      for (int c = 0; c < 3; ++c) {
        const int channel = (*fields_.colour)[c];
        const PlyType type = props[channel].type;
        rgb[c] = CheckedColour(LoadAsDouble<kBigEndian>(record + offsets[channel], type), channel,
                               index);
      }
      point.rgb = rgb;
    }
    if (fields_.intensity) {
      const double v = LoadAsDouble<kBigEndian>(record + offsets[*fields_.intensity],
                                                props[*fields_.intensity].type);
      point.intensity = static_cast<uint16_t>(std::clamp(v, 0.0, 65535.0));
    }
    if (fields_.classification) {
      const double v = LoadAsDouble<kBigEndian>(record + offsets[*fields_.classification],
                                                props[*fields_.classification].type);
      point.classification = static_cast<uint8_t>(std::clamp(v, 0.0, 255.0));
    }
  }

  template <bool kBigEndian>
  void ReadBinary(std::vector<SfmPoint>& out, size_t n) {
    if (fixed_size_) {
      const size_t record_size = *fixed_size_;
      size_t done = 0;
      while (done < n) {
        const size_t available = file_->Fill(record_size);
        if (available < record_size) FailTruncated(vertex_, next_);
        const size_t k = std::min(available / record_size, n - done);
        const char* data = file_->data();
        for (size_t i = 0; i < k; ++i) {
          DecodeVertex<kBigEndian>(data + i * record_size, offsets_.data(), next_ + i, out);
        }
        file_->Consume(k * record_size);
        next_ += k;
        done += k;
      }
      return;
    }
    for (size_t done = 0; done < n; ++done) {
      const size_t size = VariableRecordSize<kBigEndian>(vertex_, next_, &offsets_);
      DecodeVertex<kBigEndian>(file_->data(), offsets_.data(), next_, out);
      file_->Consume(size);
      ++next_;
    }
  }

  // --- ASCII ---

  static constexpr size_t kMaxLineBytes = 64 << 20;

  // The next non-empty line, or false at the end of the file.
  bool NextLine(std::string_view& line) {
    for (;;) {
      size_t available = file_->Fill(1);
      if (available == 0) return false;
      const char* data = file_->data();
      const char* nl = static_cast<const char*>(std::memchr(data, '\n', available));
      while (nl == nullptr) {
        const size_t before = available;
        if (before > kMaxLineBytes) {
          Fail("{}:{}: a line longer than {} MB: not an ascii PLY body", name_, line_number_ + 1,
               kMaxLineBytes >> 20);
        }
        available = file_->Fill(available + 1);
        data = file_->data();
        if (available == before) break;  // the last line has no newline
        nl = static_cast<const char*>(std::memchr(data + before, '\n', available - before));
      }
      const size_t length = nl ? static_cast<size_t>(nl - data) : available;
      // The caller uses the line before the next call; consuming now keeps offsets simple.
      line_.assign(data, length);
      file_->Consume(nl ? length + 1 : length);
      ++line_number_;
      line = Trim(line_);
      if (!line.empty()) return true;
    }
  }

  // The token index of each property in `tokens` (lists take 1 + count tokens); false if short.
  bool AsciiTokenIndices(const PlyElement& element, const std::vector<std::string_view>& tokens,
                         std::vector<size_t>& indices) const {
    indices.clear();
    size_t t = 0;
    for (const PlyProperty& p : element.properties) {
      indices.push_back(t);
      if (t >= tokens.size()) return false;
      if (!p.is_list) {
        ++t;
        continue;
      }
      uint64_t count = 0;
      if (!ParseNumber(tokens[t], count) || count > tokens.size() - t - 1) return false;
      t += 1 + count;
    }
    return t <= tokens.size();
  }

  double AsciiValue(std::string_view token, const char* what, uint64_t index) const {
    double value = 0;
    if (!ParseNumber(token, value)) {
      Fail("{}:{}: vertex {}: cannot parse {} from \"{}\"", name_, line_number_, index, what,
           token);
    }
    return value;
  }

  void ReadAscii(std::vector<SfmPoint>& out, size_t n) {
    const auto& props = vertex_.properties;
    std::string_view line;
    for (size_t done = 0; done < n; ++done) {
      if (!NextLine(line)) FailTruncated(vertex_, next_);
      SplitWhitespace(line, tokens_);
      if (!AsciiTokenIndices(vertex_, tokens_, offsets_)) {
        Fail("{}:{}: vertex {}: expected {} properties, got \"{}\"", name_, line_number_, next_,
             props.size(), line);
      }
      SfmPoint& point = out.emplace_back();
      point.point_id = static_cast<int64_t>(next_);
      point.xyz = {AsciiValue(tokens_[offsets_[fields_.x]], "x", next_),
                   AsciiValue(tokens_[offsets_[fields_.y]], "y", next_),
                   AsciiValue(tokens_[offsets_[fields_.z]], "z", next_)};
      if (!point.xyz.allFinite()) FailNotFinite(next_, point.xyz);
      if (fields_.colour) {
        std::array<uint8_t, 3> rgb;
        for (int c = 0; c < 3; ++c) {
          const int channel = (*fields_.colour)[c];
          rgb[c] = CheckedColour(AsciiValue(tokens_[offsets_[channel]], "a colour", next_), channel,
                                 next_);
        }
        point.rgb = rgb;
      }
      if (fields_.intensity) {
        point.intensity = static_cast<uint16_t>(std::clamp(
            AsciiValue(tokens_[offsets_[*fields_.intensity]], "intensity", next_), 0.0, 65535.0));
      }
      if (fields_.classification) {
        point.classification = static_cast<uint8_t>(std::clamp(
            AsciiValue(tokens_[offsets_[*fields_.classification]], "classification", next_), 0.0,
            255.0));
      }
      ++next_;
    }
  }

  // --- Common ---

  uint8_t CheckedColour(double value, int channel, uint64_t index) const {
    const PlyProperty& p = vertex_.properties[channel];
    if (auto byte = ColourByte(value, p.type)) return *byte;
    const std::string where =
        header_.encoding == PlyEncoding::kAscii ? fmt::format("{}:{}", name_, line_number_) : name_;
    Fail("{}: vertex {}: {} = {} is outside the colour range 0 to {} of its type", where, index,
         p.name, Num(value), MaxColour(p.type));
  }

  // When the vertices are the last element, nothing may follow them: a header that declares fewer
  // vertices than the file holds would lose the rest.
  void CheckNothingAfterVertices() {
    if (checked_end_ || header_.vertex_element + 1 != header_.elements.size()) return;
    checked_end_ = true;
    if (header_.encoding == PlyEncoding::kAscii) {
      std::string_view line;
      if (NextLine(line)) {
        Fail(
            "{}:{}: more data after the {} vertices the header declares (\"{}\"); fix the "
            "header's element vertex count",
            name_, line_number_, vertex_.count, line.substr(0, 40));
      }
      return;
    }
    if (file_->Fill(1) > 0) {
      Fail(
          "{}: byte {}: {} more bytes after the {} vertices the header declares; fix the "
          "header's element vertex count",
          name_, file_->offset(), file_->size() - file_->offset(), vertex_.count);
    }
  }

  [[noreturn]] void FailNotFinite(uint64_t index, const Eigen::Vector3d& xyz) const {
    if (header_.encoding == PlyEncoding::kAscii) {
      Fail("{}:{}: vertex {} has coordinates ({}, {}, {})", name_, line_number_, index,
           Num(xyz.x()), Num(xyz.y()), Num(xyz.z()));
    }
    Fail("{}: vertex {} has coordinates ({}, {}, {})", name_, index, Num(xyz.x()), Num(xyz.y()),
         Num(xyz.z()));
  }

  void SkipElementsBeforeVertices() {
    for (size_t e = 0; e < header_.vertex_element; ++e) {
      const PlyElement& element = header_.elements[e];
      switch (header_.encoding) {
        case PlyEncoding::kAscii: {
          std::string_view line;
          for (uint64_t i = 0; i < element.count; ++i) {
            if (!NextLine(line)) FailTruncated(element, i);
          }
          break;
        }
        case PlyEncoding::kBinaryLittleEndian:
          SkipBinaryElement<false>(element);
          break;
        case PlyEncoding::kBinaryBigEndian:
          SkipBinaryElement<true>(element);
          break;
      }
    }
  }

  std::unique_ptr<ChunkedFile> file_;
  std::string name_;
  PlyHeader header_;
  const PlyElement& vertex_;
  VertexFields fields_;
  std::optional<size_t> fixed_size_;  // nullopt: the vertex element has list properties
  bool checked_end_ = false;
  std::vector<size_t> offsets_;  // byte offsets (binary) or token indices (ascii) per property
  std::vector<std::string_view> tokens_;
  std::string line_;
  int64_t line_number_ = 0;
  bool at_vertices_ = false;
  uint64_t next_ = 0;  // index of the next vertex
};

}  // namespace

Reconstruction ReadPly(const fs::path& ply_file) {
  const std::string name = ply_file.string();
  const std::string head = ReadFilePrefix(ply_file, 64);
  if (head.rfind("ply\n", 0) != 0 && head.rfind("ply\r\n", 0) != 0) {
    Fail("{}: not a PLY file ({}; a PLY file starts with \"ply\" on its own line)", name,
         DescribeStart(head));
  }
  Reconstruction out;
  out.format = "ply";
  auto file = std::make_unique<ChunkedFile>(ply_file);
  PlyHeader header = ParseHeader(*file);
  bool found = false;
  for (size_t e = 0; e < header.elements.size(); ++e) {
    if (header.elements[e].name == "vertex") {
      header.vertex_element = e;
      found = true;
      break;
    }
  }
  if (!found) Fail("{}: the PLY header declares no vertex element", name);
  const VertexFields fields =
      FindVertexFields(header.elements[header.vertex_element], name, out.warnings);

  // Binary files whose records up to the vertices have a fixed size: the declared counts must fit
  // in the file (a corrupt count fails here, not after a long read).
  if (header.encoding != PlyEncoding::kAscii) {
    uint64_t bytes = 0;
    bool fixed = true;
    for (size_t e = 0; e <= header.vertex_element && fixed; ++e) {
      const PlyElement& element = header.elements[e];
      const auto size = element.FixedSize();
      if (!size) {
        fixed = false;
        break;
      }
      if (*size != 0 && element.count > (std::numeric_limits<uint64_t>::max() - bytes) / *size) {
        Fail("{}: header line {}: element {} count {} is impossibly large", name,
             element.header_line, element.name, element.count);
      }
      bytes += element.count * *size;
    }
    const uint64_t after_header = file->size() - header.data_offset;
    if (fixed && bytes > after_header) {
      const PlyElement& vertex = header.elements[header.vertex_element];
      Fail(
          "{}: the header declares {} vertices ({} bytes with the elements before them), but "
          "only {} bytes follow the header: the file is truncated or the count is wrong",
          name, vertex.count, bytes, after_header);
    }
  }
  out.points = std::make_unique<PlyPointSource>(std::move(file), std::move(header), fields);
  out.source_files = {ply_file};
  return out;
}

}  // namespace geolift::ingest::sfm_internal
