#include "tests/fuzz/sfm_fuzz.h"

#include <vector>

namespace geolift::fuzz {

void ReadAllOf(const std::filesystem::path& path, ingest::SfmFormat format) {
  ingest::Reconstruction reconstruction = ingest::ReadReconstruction(path, format);
  if (!reconstruction.points) return;
  std::vector<ingest::SfmPoint> batch;
  do {
    batch.clear();
  } while (reconstruction.points->Read(batch, 4096) > 0);
}

}  // namespace geolift::fuzz
