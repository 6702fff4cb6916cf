// How fast a resection gets a reconstruction's point descriptors (migration 0013), against a row
// per point: stores N points with random descriptors and tracks (mean track 5 images) in a scratch
// reconstruction, then loads them `trials` times each way; prints medians as JSON.
//   geolift-bench-descriptors URL N TRIALS
// The scratch reconstruction and table are made in a transaction that is rolled back at the end.
#include <fmt/format.h>

#include <algorithm>
#include <chrono>
#include <cstring>
#include <iostream>
#include <random>

#include "sql/connection.h"
#include "sql/point_descriptors.h"

namespace {

using Clock = std::chrono::steady_clock;

double Seconds(Clock::time_point since) {
  return std::chrono::duration<double>(Clock::now() - since).count();
}

double Median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  return v[v.size() / 2];
}

geolift::sql::PointDescriptors RandomPoints(size_t n) {
  std::mt19937_64 rng(1);
  geolift::sql::PointDescriptors p;
  p.point_ids.resize(n);
  p.descriptors.resize(n * geolift::sql::kDescriptorBytes);
  for (size_t i = 0; i < n; ++i) p.point_ids[i] = static_cast<int64_t>(2 * i + 1);
  for (auto& b : p.descriptors) b = static_cast<uint8_t>(rng() % 160);
  for (size_t i = 0; i < n; ++i) {
    const uint32_t track = 2 + rng() % 7;
    uint32_t image = rng() % 50;
    for (uint32_t k = 0; k < track; ++k) p.track_images.push_back(image += 1 + rng() % 5);
    p.track_ends.push_back(static_cast<uint32_t>(p.track_images.size()));
  }
  return p;
}

// The same points as a row per point: (point_id, descriptor bytea, images int4[] as bytea).
void StoreRows(geolift::sql::Connection& conn, const geolift::sql::PointDescriptors& p) {
  conn.Exec(
      "CREATE TEMP TABLE bench_rows (point_id bigint, descriptor bytea, images bytea) "
      "ON COMMIT DROP");
  geolift::sql::BinaryCopyWriter copy(conn, "COPY bench_rows FROM STDIN (FORMAT binary)");
  for (size_t i = 0; i < p.size(); ++i) {
    const auto images = p.Images(i);
    copy.BeginRow(3);
    copy.Int64(p.point_ids[i]);
    copy.Bytes(p.Descriptor(i), geolift::sql::kDescriptorBytes);
    copy.Bytes(images.data(), images.size_bytes());
  }
  copy.Finish();
}

size_t LoadRows(geolift::sql::Connection& conn) {
  geolift::sql::PointDescriptors out;
  conn.CopyOutBinaryRows(
      "COPY (SELECT point_id, descriptor, images FROM bench_rows ORDER BY point_id) TO STDOUT "
      "(FORMAT binary)",
      [&](const std::vector<geolift::sql::CopyField>& f) {
        out.point_ids.push_back(geolift::sql::CopyInt64(*f[0]));
        out.descriptors.insert(out.descriptors.end(), f[1]->begin(), f[1]->end());
        const size_t at = out.track_images.size();
        out.track_images.resize(at + f[2]->size() / 4);
        std::memcpy(out.track_images.data() + at, f[2]->data(), f[2]->size());
        out.track_ends.push_back(static_cast<uint32_t>(out.track_images.size()));
      });
  return out.size();
}

}  // namespace

int main(int argc, char** argv) {
  if (argc != 4) {
    std::cerr << "usage: geolift-bench-descriptors URL POINTS TRIALS\n";
    return 2;
  }
  const size_t n = std::stoul(argv[2]);
  const int trials = std::stoi(argv[3]);
  geolift::sql::Connection conn = geolift::sql::Connection::Open(argv[1]);
  const geolift::sql::PointDescriptors points = RandomPoints(n);
  geolift::sql::Transaction tx(conn);  // rolled back: nothing stays
  const int64_t recon_id =
      conn.Exec(
              "INSERT INTO reconstructions (name, format, source_path, content_hash) VALUES "
              "('bench-descriptors', 'colmap', '-', 'bench') RETURNING id")
          .Int(0, 0);
  auto start = Clock::now();
  geolift::sql::StorePointDescriptors(conn, recon_id, points, {"colmap-database", "-", 0});
  const double store_blocks_s = Seconds(start);
  start = Clock::now();
  StoreRows(conn, points);
  const double store_rows_s = Seconds(start);
  conn.Exec("ANALYZE bench_rows");
  std::vector<double> blocks, rows;
  for (int t = 0; t < trials; ++t) {
    start = Clock::now();
    const auto loaded = geolift::sql::LoadPointDescriptors(conn, recon_id, "bench-descriptors");
    blocks.push_back(Seconds(start));
    if (loaded.descriptors != points.descriptors || loaded.track_images != points.track_images) {
      std::cerr << "loaded descriptors differ from the stored ones\n";
      return 1;
    }
    start = Clock::now();
    if (LoadRows(conn) != n) return 1;
    rows.push_back(Seconds(start));
  }
  const std::string size = std::string(
      conn.Exec(fmt::format("SELECT pg_total_relation_size('point_descriptors_{}')", recon_id))
          .Text(0, 0));
  const std::string rows_size =
      std::string(conn.Exec("SELECT pg_total_relation_size('bench_rows')").Text(0, 0));
  std::cout << fmt::format(
      "{{\"points\": {}, \"track_elements\": {}, \"store_blocks_s\": {:.3f}, \"store_rows_s\": "
      "{:.3f}, \"load_blocks_s\": {:.4f}, \"load_rows_s\": {:.4f}, \"blocks_bytes\": {}, "
      "\"rows_bytes\": {}}}\n",
      n, points.track_images.size(), store_blocks_s, store_rows_s, Median(blocks), Median(rows),
      size, rows_size);
  return 0;
}
