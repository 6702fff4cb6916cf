// Decoding what PostGIS sends: bytea's text form, the WKB of a PolyhedralSurface Z / TIN Z (the
// meshes table) into triangles, and the WKB of (multi)polygons (the features table) into rings.
#pragma once

#include <Eigen/Core>
#include <array>
#include <cstdint>
#include <string_view>
#include <vector>

namespace geolift::sql {

// bytea's text form "\x0a1b..." -> bytes. Throws Error for anything else.
std::vector<uint8_t> BytesFromByteaText(std::string_view text);

struct WkbMesh {
  std::vector<Eigen::Vector3d> vertices;      // shifted by -origin
  std::vector<std::array<int, 3>> triangles;  // fans of each polygon's exterior ring
};

// A little-endian PolyhedralSurface Z (1015) or TIN Z (1016): each patch's exterior ring becomes a
// fan of triangles. With `merge_vertices` equal coordinates share one vertex (closed shells stay
// closed by index). Throws Error naming `what` for truncated or other geometry.
WkbMesh MeshFromWkb(const uint8_t* wkb, size_t size, const Eigen::Vector3d& origin,
                    bool merge_vertices, std::string_view what = "a mesh geometry");

// A little-endian WKB Polygon or MultiPolygon (2D or Z; ISO or EWKB type codes, an EWKB SRID
// skipped) as its polygons' rings, the exterior first, each without its closing point and in the
// plane only, shifted by -origin_xy. Throws Error naming `what` for truncated or other geometry.
using WkbRing = std::vector<Eigen::Vector2d>;
std::vector<std::vector<WkbRing>> PolygonsFromWkb(const uint8_t* wkb, size_t size,
                                                  const Eigen::Vector2d& origin_xy,
                                                  std::string_view what = "a polygon geometry");

}  // namespace geolift::sql
