#pragma once
// Reading clouds stored in patches (table point_patches, migration 0004; geolift's own classes in
// point_patch_classes, migration 0007), shared by the lift and the classifier.

#include <Eigen/Core>
#include <array>
#include <cstdint>
#include <functional>
#include <optional>
#include <string>
#include <string_view>
#include <unordered_map>

#include "sql/connection.h"

namespace geolift::sql {

// One patch as stored: its number, its points (the WKB MultiPoint Z of ingest, project CRS) and
// the classes the cloud came with (a byte per point; none when the file had none).
struct StoredPatch {
  int32_t patch = 0;
  uint32_t count = 0;
  std::string_view wkb;
  std::optional<std::string_view> source_classes;

  // Point k (< count), in project CRS coordinates.
  Eigen::Vector3d Point(uint32_t k) const;
};

// Calls `patch` for every patch of reconstruction `recon_id` (named `name` in errors), in storage
// order (patch order: a partition is written once, by one COPY); a patch whose bytes do not match
// its declared size is an error. With `box` (CRS: min x, min y, max x, max y), only the patches
// whose boxes meet it, still in storage order.
void ForEachStoredPatch(Connection& conn, int64_t recon_id, const std::string& name,
                        const std::function<void(const StoredPatch&)>& patch);
void ForEachStoredPatch(Connection& conn, int64_t recon_id, const std::string& name,
                        const std::optional<std::array<double, 4>>& box,
                        const std::function<void(const StoredPatch&)>& patch);

// geolift's classes of the reconstruction's patches (patch number -> a byte per point); empty when
// geolift has not classified it.
std::unordered_map<int32_t, std::string> LoadPatchClasses(Connection& conn, int64_t recon_id);

}  // namespace geolift::sql
