#include "ingest/point_descriptors.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <unordered_map>

#include "core/error.h"
#include "core/progress.h"
#include "ingest/colmap_database.h"

namespace fs = std::filesystem;

namespace geolift::ingest {

using sql::kDescriptorBytes;

DescriptorAccumulator::DescriptorAccumulator(std::span<const SfmObservation> observations)
    : observations_(observations) {
  point_ids_.reserve(observations.size());
  for (const SfmObservation& o : observations) point_ids_.push_back(o.point_id);
  std::sort(point_ids_.begin(), point_ids_.end());
  point_ids_.erase(std::unique(point_ids_.begin(), point_ids_.end()), point_ids_.end());
  if (point_ids_.size() > std::numeric_limits<uint32_t>::max())
    Fail("more than 2^32 points observed: too many to give descriptors");
  point_of_.reserve(observations.size());
  for (const SfmObservation& o : observations) {
    point_of_.push_back(static_cast<uint32_t>(
        std::lower_bound(point_ids_.begin(), point_ids_.end(), o.point_id) - point_ids_.begin()));
  }
  sums_.assign(point_ids_.size() * kDescriptorBytes, 0);
  counts_.assign(point_ids_.size(), 0);
  added_.assign(observations.size(), false);
}

void DescriptorAccumulator::Add(size_t o, const uint8_t* descriptor) {
  if (added_[o]) {
    Fail("image {} point2D {}: a second descriptor for the same observation",
         observations_[o].image_id, observations_[o].point2d_idx);
  }
  added_[o] = true;
  ++added_count_;
  const uint32_t p = point_of_[o];
  uint32_t* sum = sums_.data() + size_t{p} * kDescriptorBytes;
  for (size_t k = 0; k < kDescriptorBytes; ++k) sum[k] += descriptor[k];
  ++counts_[p];
}

sql::PointDescriptors DescriptorAccumulator::Finish() const {
  // The images of each point's added observations, grouped by point.
  std::vector<std::pair<uint32_t, int64_t>> seen;  // (point index, image id)
  seen.reserve(static_cast<size_t>(added_count_));
  for (size_t o = 0; o < observations_.size(); ++o) {
    if (added_[o]) seen.emplace_back(point_of_[o], observations_[o].image_id);
  }
  std::sort(seen.begin(), seen.end());
  seen.erase(std::unique(seen.begin(), seen.end()), seen.end());

  sql::PointDescriptors out;
  size_t next = 0;
  for (size_t p = 0; p < point_ids_.size(); ++p) {
    const uint32_t n = counts_[p];
    if (n == 0) continue;
    out.point_ids.push_back(point_ids_[p]);
    const uint32_t* sum = sums_.data() + p * kDescriptorBytes;
    for (size_t k = 0; k < kDescriptorBytes; ++k)
      out.descriptors.push_back(static_cast<uint8_t>((sum[k] + n / 2) / n));
    for (; next < seen.size() && seen[next].first == p; ++next) {
      const int64_t image_id = seen[next].second;
      if (image_id < 0 || image_id > std::numeric_limits<uint32_t>::max())
        Fail("image id {} does not fit the 32 bits descriptors keep", image_id);
      out.track_images.push_back(static_cast<uint32_t>(image_id));
    }
    out.track_ends.push_back(static_cast<uint32_t>(out.track_images.size()));
  }
  return out;
}

std::optional<fs::path> FindColmapDatabase(const fs::path& given, const fs::path& model_dir) {
  const fs::path model = fs::absolute(model_dir).lexically_normal();
  const fs::path path = fs::absolute(given).lexically_normal();
  for (const fs::path& dir :
       {model, model.parent_path(), model.parent_path().parent_path(), path, path.parent_path()}) {
    std::error_code ec;
    const fs::path candidate = dir / "database.db";
    if (fs::is_regular_file(candidate, ec)) return candidate;
  }
  return std::nullopt;
}

namespace {

// Checks observation `o` against keypoint point2d_idx of its image in the database.
void CheckKeypoint(const SfmObservation& o, const ColmapImageFeatures& features,
                   const std::string& file, const std::string& image) {
  if (o.point2d_idx < 0 || static_cast<size_t>(o.point2d_idx) >= features.count) {
    Fail(
        "{}: image '{}' has {} keypoints, but the model's point2D {} observes point {}: the "
        "database of another model? (--database FILE names the right one, --no-descriptors skips "
        "it)",
        file, image, features.count, o.point2d_idx, o.point_id);
  }
  const double dx = features.X(o.point2d_idx) - o.x_px;
  const double dy = features.Y(o.point2d_idx) - o.y_px;
  if (!(std::abs(dx) <= 1e-3 && std::abs(dy) <= 1e-3)) {
    Fail(
        "{}: image '{}': keypoint {} is at ({}, {}), but the model's point2D {} is at ({}, {}): "
        "the database of another model? (--database FILE names the right one, --no-descriptors "
        "skips it)",
        file, image, o.point2d_idx, features.X(o.point2d_idx), features.Y(o.point2d_idx),
        o.point2d_idx, o.x_px, o.y_px);
  }
}

}  // namespace

sql::PointDescriptors DescriptorsFromColmapDatabase(const Reconstruction& rec,
                                                    const fs::path& database,
                                                    int64_t& descriptor_count) {
  ColmapDatabase db(database);
  std::unordered_map<int64_t, std::vector<size_t>> by_image;  // image id -> observations
  for (size_t o = 0; o < rec.observations.size(); ++o)
    by_image[rec.observations[o].image_id].push_back(o);
  DescriptorAccumulator sums(rec.observations);
  Progress progress("descriptors from " + database.filename().string(), rec.images.size(),
                    "images");
  for (const SfmImage& image : rec.images) {
    const std::optional<int64_t> id = db.ImageId(image.name);
    if (!id) {
      Fail(
          "{}: has no image named '{}' (image {} of the model): the database of another model? "
          "(--database FILE names the right one, --no-descriptors skips it)",
          db.path(), image.name, image.image_id);
    }
    const auto observed = by_image.find(image.image_id);
    if (observed != by_image.end()) {
      const ColmapImageFeatures features = db.Read(*id, image.name);
      for (size_t o : observed->second) {
        CheckKeypoint(rec.observations[o], features, db.path(), image.name);
        sums.Add(o, features.Descriptor(rec.observations[o].point2d_idx));
      }
    }
    progress.Add(1);
  }
  descriptor_count = sums.added();
  return sums.Finish();
}

}  // namespace geolift::ingest
