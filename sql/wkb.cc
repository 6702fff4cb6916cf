#include "sql/wkb.h"

#include <cstring>
#include <map>

#include "core/error.h"

namespace geolift::sql {
namespace {

// Little-endian WKB read front to back; a read past the end is an error naming `what`.
class WkbReader {
 public:
  WkbReader(const uint8_t* data, size_t size, std::string_view what)
      : data_(data), size_(size), what_(what) {}
  void Need(size_t bytes) const {
    if (bytes > size_ - at_) Fail("database: {} is truncated", what_);
  }
  uint8_t U8() { return Get<uint8_t>(); }
  uint32_t U32() { return Get<uint32_t>(); }
  double F64() { return Get<double>(); }
  const uint8_t* Here() const { return data_ + at_; }
  void Skip(size_t bytes) {
    Need(bytes);
    at_ += bytes;
  }

 private:
  template <typename T>
  T Get() {
    Need(sizeof(T));
    T v;
    std::memcpy(&v, data_ + at_, sizeof(T));
    at_ += sizeof(T);
    return v;
  }
  const uint8_t* data_;
  size_t size_;
  size_t at_ = 0;
  std::string_view what_;
};

}  // namespace

std::vector<uint8_t> BytesFromByteaText(std::string_view text) {
  if (text.size() < 2 || text[0] != '\\' || text[1] != 'x' || text.size() % 2 != 0)
    Fail("database: unexpected bytea text");
  std::vector<uint8_t> out((text.size() - 2) / 2);
  auto nibble = [](char c) -> uint8_t {
    return static_cast<uint8_t>(c <= '9' ? c - '0' : (c | 0x20) - 'a' + 10);
  };
  for (size_t i = 0; i < out.size(); ++i)
    out[i] = static_cast<uint8_t>(nibble(text[2 + 2 * i]) << 4 | nibble(text[3 + 2 * i]));
  return out;
}

WkbMesh MeshFromWkb(const uint8_t* wkb, size_t size, const Eigen::Vector3d& origin,
                    bool merge_vertices, std::string_view what) {
  if (size == 0 || wkb[0] != 1) Fail("database: {} is not little-endian WKB", what);
  WkbReader in(wkb, size, what);
  in.Skip(1);
  const uint32_t type = in.U32();
  if (type != 1015 && type != 1016)
    Fail("database: {} is not a PolyhedralSurface Z or TIN Z (WKB type {})", what, type);
  const uint32_t n = in.U32();
  WkbMesh mesh;
  std::map<std::array<double, 3>, int> ids;
  std::vector<int> ring_ids;
  for (uint32_t p = 0; p < n; ++p) {
    in.Skip(1);  // byte order
    in.U32();    // polygon / triangle type
    const uint32_t rings = in.U32();
    ring_ids.clear();
    for (uint32_t r = 0; r < rings; ++r) {
      const uint32_t points = in.U32();
      for (uint32_t k = 0; k < points; ++k) {
        const double x = in.F64(), y = in.F64(), z = in.F64();
        if (r != 0 || k + 1 == points) continue;
        if (merge_vertices) {
          auto [it, fresh] =
              ids.emplace(std::array<double, 3>{x, y, z}, static_cast<int>(mesh.vertices.size()));
          if (fresh) mesh.vertices.emplace_back(x - origin.x(), y - origin.y(), z - origin.z());
          ring_ids.push_back(it->second);
        } else {
          ring_ids.push_back(static_cast<int>(mesh.vertices.size()));
          mesh.vertices.emplace_back(x - origin.x(), y - origin.y(), z - origin.z());
        }
      }
    }
    for (size_t k = 1; k + 1 < ring_ids.size(); ++k)
      mesh.triangles.push_back({ring_ids[0], ring_ids[k], ring_ids[k + 1]});
  }
  return mesh;
}

std::vector<std::vector<WkbRing>> PolygonsFromWkb(const uint8_t* wkb, size_t size,
                                                  const Eigen::Vector2d& origin_xy,
                                                  std::string_view what) {
  WkbReader in(wkb, size, what);
  // The header of a geometry: its base type (1 point ... 6 multipolygon) and its dimension.
  auto header = [&](int& dims) {
    if (in.U8() != 1) Fail("database: {} is not little-endian WKB", what);
    uint32_t type = in.U32();
    bool z = false;
    if (type & 0x20000000u) in.U32();  // EWKB SRID
    if (type & 0x40000000u) Fail("database: {} has M values", what);
    if (type & 0x80000000u) z = true;
    type &= 0x0fffffffu;
    if (type >= 3000) Fail("database: {} has M values", what);
    if (type >= 1000) z = true, type -= 1000;
    dims = z ? 3 : 2;
    return type;
  };
  std::vector<std::vector<WkbRing>> polygons;
  auto polygon = [&](int dims) {
    const uint32_t rings = in.U32();
    std::vector<WkbRing>& out = polygons.emplace_back();
    out.reserve(rings);
    for (uint32_t r = 0; r < rings; ++r) {
      const uint32_t points = in.U32();
      const size_t stride = 8 * static_cast<size_t>(dims);
      in.Need(points * stride);
      WkbRing& ring = out.emplace_back();
      if (points > 0) ring.reserve(points - 1);
      for (uint32_t k = 0; k + 1 < points; ++k) {  // the closing point repeats the first
        double xy[2];
        std::memcpy(xy, in.Here() + k * stride, sizeof xy);
        ring.emplace_back(xy[0] - origin_xy.x(), xy[1] - origin_xy.y());
      }
      in.Skip(points * stride);
    }
  };
  int dims = 2;
  const uint32_t type = header(dims);
  if (type == 3) {
    polygon(dims);
  } else if (type == 6) {
    const uint32_t n = in.U32();
    for (uint32_t p = 0; p < n; ++p) {
      int part_dims = 2;
      if (header(part_dims) != 3) Fail("database: {} has a part that is not a polygon", what);
      polygon(part_dims);
    }
  } else {
    Fail("database: {} is not a Polygon or MultiPolygon (WKB type {})", what, type);
  }
  return polygons;
}

}  // namespace geolift::sql
