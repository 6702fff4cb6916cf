#include "sql/point_patches.h"

#include <fmt/format.h>

#include <cstring>

#include "core/error.h"

namespace geolift::sql {
namespace {

uint32_t ReadU32(std::string_view bytes, size_t at) {
  uint32_t v;
  std::memcpy(&v, bytes.data() + at, sizeof v);
  return v;
}

constexpr size_t kWkbHeader = 9;       // byte order, type, point count
constexpr size_t kWkbPointBytes = 29;  // byte order, type, x, y, z

}  // namespace

Eigen::Vector3d StoredPatch::Point(uint32_t k) const {
  double xyz[3];
  std::memcpy(xyz, wkb.data() + kWkbHeader + size_t{k} * kWkbPointBytes + 5, sizeof xyz);
  return {xyz[0], xyz[1], xyz[2]};
}

void ForEachStoredPatch(Connection& conn, int64_t recon_id, const std::string& name,
                        const std::function<void(const StoredPatch&)>& patch) {
  ForEachStoredPatch(conn, recon_id, name, std::nullopt, patch);
}

void ForEachStoredPatch(Connection& conn, int64_t recon_id, const std::string& name,
                        const std::optional<std::array<double, 4>>& box,
                        const std::function<void(const StoredPatch&)>& patch) {
  // The box's numbers are ours (COPY takes no parameters), written so that they read back exactly.
  const std::string in_box =
      box ? fmt::format(
                " AND max_x >= {:.17g} AND min_x <= {:.17g} AND max_y >= {:.17g} AND "
                "min_y <= {:.17g}",
                (*box)[0], (*box)[2], (*box)[1], (*box)[3])
          : "";
  conn.CopyOutBinaryRows(
      "COPY (SELECT patch, xyz, classification FROM point_patches WHERE recon_id = " +
          std::to_string(recon_id) + in_box + ") TO STDOUT (FORMAT binary)",
      [&](const std::vector<CopyField>& f) {
        StoredPatch p;
        p.wkb = *f[1];
        if (p.wkb.size() < kWkbHeader || p.wkb[0] != 1 || ReadU32(p.wkb, 1) != (4u | 0x80000000u))
          Fail("database: a patch of reconstruction {} is not a MultiPoint Z", name);
        p.patch = CopyInt32(*f[0]);
        p.count = ReadU32(p.wkb, 5);
        p.source_classes = f[2];
        if (p.wkb.size() != kWkbHeader + size_t{p.count} * kWkbPointBytes ||
            (p.source_classes && p.source_classes->size() != p.count))
          Fail("database: patch {} of reconstruction {} has a wrong size", p.patch, name);
        patch(p);
      });
}

std::unordered_map<int32_t, std::string> LoadPatchClasses(Connection& conn, int64_t recon_id) {
  std::unordered_map<int32_t, std::string> out;
  conn.CopyOutBinaryRows(
      "COPY (SELECT patch, classification FROM point_patch_classes WHERE recon_id = " +
          std::to_string(recon_id) + ") TO STDOUT (FORMAT binary)",
      [&](const std::vector<CopyField>& f) { out.emplace(CopyInt32(*f[0]), std::string(*f[1])); });
  return out;
}

}  // namespace geolift::sql
