// Parse speed of geolift's SfM / point-cloud readers, without the database:
//   geolift-bench-read FILE...   (each file read twice; the second read is the one reported)
#include <chrono>
#include <cstdio>
#include <exception>

#include "ingest/sfm/reconstruction.h"

int main(int argc, char** argv) {
  if (argc < 2) {
    std::fprintf(stderr, "usage: %s FILE...\n", argv[0]);
    return 2;
  }
  try {
    for (int i = 1; i < argc; ++i) {
      double seconds = 0;
      size_t total = 0;
      for (int round = 0; round < 2; ++round) {
        const auto start = std::chrono::steady_clock::now();
        auto rec = geolift::ingest::ReadReconstruction(argv[i], geolift::ingest::SfmFormat::kAuto);
        std::vector<geolift::ingest::SfmPoint> batch;
        total = 0;
        while (rec.points && rec.points->Read(batch, 1 << 16) > 0) {
          total += batch.size();
          batch.clear();
        }
        seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
      }
      std::printf("%s: %zu points in %.3f s = %.1f M points/s\n", argv[i], total, seconds,
                  total / seconds / 1e6);
    }
  } catch (const std::exception& e) {
    std::fprintf(stderr, "%s\n", e.what());
    return 1;
  }
  return 0;
}
