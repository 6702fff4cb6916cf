#include "sql/point_descriptors.h"

#include <algorithm>
#include <bit>
#include <cstdint>
#include <cstring>

#include "core/error.h"

namespace geolift::sql {

static_assert(std::endian::native == std::endian::little,
              "descriptor blocks are stored little-endian and loaded by memcpy");

void PointDescriptors::Check(const std::string& what) const {
  const size_t n = point_ids.size();
  if (descriptors.size() != n * kDescriptorBytes || track_ends.size() != n) {
    Fail("{}: {} points but {} descriptor bytes and {} track ends", what, n, descriptors.size(),
         track_ends.size());
  }
  for (size_t i = 1; i < n; ++i) {
    if (point_ids[i] <= point_ids[i - 1])
      Fail("{}: point ids are not ascending at point {}", what, point_ids[i]);
    if (track_ends[i] < track_ends[i - 1])
      Fail("{}: the track ends decrease at point {}", what, point_ids[i]);
  }
  if ((n == 0 ? 0 : track_ends.back()) != track_images.size()) {
    Fail("{}: the tracks end at {} but {} image ids are given", what,
         n == 0 ? 0 : track_ends.back(), track_images.size());
  }
}

namespace {

std::string PartitionName(int64_t recon_id) {
  return "point_descriptors_" + std::to_string(recon_id);
}

// One block: points [begin, end) of `points`, its track ends made relative to the block.
void CopyBlock(BinaryCopyWriter& copy, int32_t block, const PointDescriptors& points, size_t begin,
               size_t end) {
  const size_t n = end - begin;
  const uint32_t first_track = begin == 0 ? 0 : points.track_ends[begin - 1];
  const uint32_t last_track = points.track_ends[end - 1];
  copy.BeginRow(8);
  copy.Int32(block);
  copy.Int32(static_cast<int32_t>(n));
  copy.Int64(points.point_ids[begin]);
  copy.Int64(points.point_ids[end - 1]);
  copy.Bytes(points.point_ids.data() + begin, n * sizeof(int64_t));
  copy.Bytes(points.Descriptor(begin), n * kDescriptorBytes);
  char* ends = copy.BytesInPlace(n * sizeof(uint32_t));
  for (size_t i = 0; i < n; ++i) {
    const uint32_t end_in_block = points.track_ends[begin + i] - first_track;
    std::memcpy(ends + i * sizeof(uint32_t), &end_in_block, sizeof(uint32_t));
  }
  copy.Bytes(points.track_images.data() + first_track,
             (last_track - first_track) * sizeof(uint32_t));
}

// Appends a little-endian array field to `out`, checking that it holds `count` values.
template <typename T>
void AppendArray(std::vector<T>& out, std::string_view field, size_t count,
                 const std::string& what) {
  if (field.size() != count * sizeof(T)) {
    Fail("{}: a block holds {} bytes where {} values of {} bytes belong", what, field.size(), count,
         sizeof(T));
  }
  const size_t at = out.size();
  out.resize(at + count);
  std::memcpy(out.data() + at, field.data(), field.size());
}

}  // namespace

void StorePointDescriptors(Connection& conn, int64_t recon_id, const PointDescriptors& points,
                           const DescriptorSetInfo& info) {
  points.Check(fmt::format("the descriptors of reconstruction {}", recon_id));
  const std::string id = std::to_string(recon_id);
  const std::string table = conn.QuoteIdentifier(PartitionName(recon_id));
  // A partition made in this transaction: COPY FREEZE, and no WAL with wal_level = minimal.
  conn.Exec("CREATE TABLE " + table + " PARTITION OF point_descriptors FOR VALUES IN (" + id + ")");
  conn.Exec("ALTER TABLE " + table + " ALTER COLUMN recon_id SET DEFAULT " + id);
  {
    BinaryCopyWriter copy(conn,
                          "COPY " + table +
                              " (block, point_count, first_point_id, last_point_id, point_ids, "
                              "descriptors, track_ends, track_images) FROM STDIN (FORMAT binary, "
                              "FREEZE)");
    int32_t block = 0;
    for (size_t begin = 0; begin < points.size(); begin += kDescriptorBlockPoints) {
      CopyBlock(copy, block++, points, begin,
                std::min(points.size(), begin + kDescriptorBlockPoints));
    }
    copy.Finish();
  }
  conn.Query(
      "INSERT INTO point_descriptor_sets (recon_id, source, source_path, aggregate, point_count, "
      "descriptor_count, options) VALUES ($1, $2, $3, 'mean', $4, $5, $6::jsonb)",
      recon_id, info.source, info.source_path, static_cast<int64_t>(points.size()),
      info.descriptor_count, info.options.dump());
}

bool DeletePointDescriptors(Connection& conn, int64_t recon_id) {
  const bool had =
      conn.Query("DELETE FROM point_descriptor_sets WHERE recon_id = $1", recon_id).Affected() > 0;
  conn.Exec("DROP TABLE IF EXISTS " + conn.QuoteIdentifier(PartitionName(recon_id)));
  return had;
}

PointDescriptors LoadPointDescriptors(Connection& conn, int64_t recon_id, const std::string& name) {
  Result set =
      conn.Query("SELECT point_count FROM point_descriptor_sets WHERE recon_id = $1", recon_id);
  if (set.Rows() == 0) {
    Fail(
        "reconstruction '{}' has no point descriptors: ingest it with its COLMAP database "
        "(geolift ingest sfm MODEL --database database.db) or compute them (geolift features {} "
        "--images DIR)",
        name, name);
  }
  const int64_t expected = set.Int(0, 0);
  const std::string what = fmt::format("database: the descriptors of reconstruction '{}'", name);
  PointDescriptors out;
  // Reserved from the count the set row gives, which the blocks are checked against below.
  out.point_ids.reserve(static_cast<size_t>(std::max<int64_t>(expected, 0)));
  out.descriptors.reserve(out.point_ids.capacity() * kDescriptorBytes);
  out.track_ends.reserve(out.point_ids.capacity());
  conn.CopyOutBinaryRows(
      "COPY (SELECT point_count, point_ids, descriptors, track_ends, track_images FROM "
      "point_descriptors WHERE recon_id = " +
          std::to_string(recon_id) + " ORDER BY block) TO STDOUT (FORMAT binary)",
      [&](const std::vector<CopyField>& f) {
        const int32_t n = CopyInt32(*f[0]);
        if (n < 0) Fail("{}: a block of {} points", what, n);
        const uint32_t offset = out.track_images.size();
        AppendArray(out.point_ids, *f[1], n, what);
        if (f[2]->size() != size_t(n) * kDescriptorBytes)
          Fail("{}: a block of {} points holds {} descriptor bytes", what, n, f[2]->size());
        out.descriptors.insert(out.descriptors.end(), f[2]->begin(), f[2]->end());
        const size_t first_end = out.track_ends.size();
        AppendArray(out.track_ends, *f[3], n, what);
        for (size_t i = first_end; i < out.track_ends.size(); ++i) out.track_ends[i] += offset;
        const size_t images = f[4]->size() / sizeof(uint32_t);
        if (n > 0 && out.track_ends.back() - offset != images)
          Fail("{}: a block's tracks end at {} but it holds {} image ids", what,
               out.track_ends.back() - offset, images);
        if (out.track_images.size() + images > UINT32_MAX)
          Fail("{}: more than 2^32 track elements", what);
        AppendArray(out.track_images, *f[4], images, what);
      });
  if (static_cast<int64_t>(out.size()) != expected)
    Fail("{}: {} points stored where point_descriptor_sets says {}", what, out.size(), expected);
  out.Check(what);
  return out;
}

}  // namespace geolift::sql
