#include "ingest/sift_features.h"

#include <spdlog/spdlog.h>

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstring>
#include <fstream>
#include <mutex>
#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>
#include <unordered_map>

#include "core/error.h"
#include "core/input_file.h"
#include "core/parallel.h"
#include "core/progress.h"
#include "ingest/point_descriptors.h"
#include "sql/point_descriptors.h"

namespace fs = std::filesystem;

namespace geolift::ingest {

void FeaturesOptions::Check() const {
  if (name.empty()) FailUsage("the reconstruction's name is required");
  if (images_dir.empty())
    FailUsage("--images is required: the folder of the reconstruction's images");
  if (jobs < 1 || jobs > 256) FailUsage("--jobs: 1 to 256, got {}", jobs);
  if (!(match_radius_px > 0 && match_radius_px <= 16))
    FailUsage("--radius: more than 0 and at most 16 px, got {}", match_radius_px);
}

// --- Images ------------------------------------------------------------------------------------

namespace {

// The last `n` bytes of a file (fewer when it is shorter).
std::string FileTail(const fs::path& path, size_t n) {
  std::ifstream in(path, std::ios::binary | std::ios::ate);
  if (!in) Fail("{}: cannot open: {}", path.string(), std::strerror(errno));
  const std::streamoff size = in.tellg();
  const std::streamoff start = std::max<std::streamoff>(0, size - static_cast<std::streamoff>(n));
  in.seekg(start);
  std::string tail(static_cast<size_t>(size - start), '\0');
  in.read(tail.data(), static_cast<std::streamsize>(tail.size()));
  return tail;
}

// JPEG and PNG decoders make do with a truncated file (libjpeg fills the rest with grey and only
// warns), so their ends are checked: a JPEG's end-of-image marker, a PNG's IEND chunk.
void CheckComplete(const fs::path& path) {
  std::ifstream in(path, std::ios::binary);
  char magic[8] = {};
  in.read(magic, sizeof(magic));
  if (std::memcmp(magic, "\xFF\xD8", 2) == 0) {
    // Some cameras pad after the marker: look in the last 4 KB.
    if (FileTail(path, 4096).find("\xFF\xD9") == std::string::npos)
      Fail("{}: a truncated JPEG (it has no end-of-image marker)", path.string());
  } else if (std::memcmp(magic, "\x89PNG\r\n\x1A\n", 8) == 0) {
    const std::string tail = FileTail(path, 12);
    if (tail.size() < 12 || tail.compare(4, 4, "IEND") != 0)
      Fail("{}: a truncated PNG (it does not end with an IEND chunk)", path.string());
  }
}

}  // namespace

cv::Mat ReadGreyImage(const fs::path& path) {
  std::error_code ec;
  if (!fs::exists(path, ec)) Fail("{}: no such file", path.string());
  RequireRegularFile(path);
  if (!cv::haveImageReader(path.string()))
    Fail("{}: not an image OpenCV reads (JPEG, PNG, TIFF, ...)", path.string());
  CheckComplete(path);
  cv::Mat image = cv::imread(path.string(), cv::IMREAD_GRAYSCALE | cv::IMREAD_IGNORE_ORIENTATION);
  if (image.empty()) Fail("{}: cannot be decoded (truncated or corrupt?)", path.string());
  return image;
}

// --- Descriptors -------------------------------------------------------------------------------

void SiftToL1RootBytes(const float* descriptor, uint8_t* out) {
  double l1 = 0;
  for (size_t k = 0; k < sql::kDescriptorBytes; ++k) l1 += std::abs(descriptor[k]);
  for (size_t k = 0; k < sql::kDescriptorBytes; ++k) {
    const double v = l1 > 0 ? std::sqrt(std::abs(descriptor[k]) / l1) : 0.0;
    out[k] = static_cast<uint8_t>(std::min(255.0, std::round(512.0 * v)));
  }
}

std::vector<cv::KeyPoint> KeypointsAtObservations(const std::vector<cv::KeyPoint>& detections,
                                                  const std::vector<cv::Point2d>& observations_px,
                                                  double radius_px, std::vector<bool>& matched) {
  // Detections by x, to look at those within the radius in x only.
  std::vector<const cv::KeyPoint*> by_x;
  by_x.reserve(detections.size());
  for (const cv::KeyPoint& d : detections) by_x.push_back(&d);
  std::sort(by_x.begin(), by_x.end(), [](const auto* a, const auto* b) {
    return a->pt.x < b->pt.x || (a->pt.x == b->pt.x && a->pt.y < b->pt.y);
  });
  // The fallback: the median detection's scale (size and octave), upright; 4 px at the first
  // octave for an image without detections.
  cv::KeyPoint fallback({0, 0}, 4.0f, 0.0f, 0.0f, 0);
  if (!by_x.empty()) {
    // By size, equal sizes in detection order: the median is then one detection, whatever the
    // sort (sizes of different octaves may be equal).
    std::vector<const cv::KeyPoint*> by_size = by_x;
    std::sort(by_size.begin(), by_size.end(), [](const auto* a, const auto* b) {
      return a->size < b->size || (a->size == b->size && a < b);
    });
    const cv::KeyPoint* median = by_size[by_size.size() / 2];
    fallback.size = median->size;
    fallback.octave = median->octave;
  }
  std::vector<cv::KeyPoint> out;
  out.reserve(observations_px.size());
  matched.assign(observations_px.size(), false);
  for (size_t i = 0; i < observations_px.size(); ++i) {
    // OpenCV puts pixel centres at integers, COLMAP at half-integers.
    const cv::Point2f at(static_cast<float>(observations_px[i].x - 0.5),
                         static_cast<float>(observations_px[i].y - 0.5));
    const auto first = std::lower_bound(by_x.begin(), by_x.end(), at.x - radius_px,
                                        [](const auto* d, double x) { return d->pt.x < x; });
    // The nearest; among equally near ones (SIFT gives a keypoint per dominant orientation, at
    // one place) the first OpenCV detected.
    const cv::KeyPoint* best = nullptr;
    double best_d2 = radius_px * radius_px;
    for (auto it = first; it != by_x.end() && (*it)->pt.x <= at.x + radius_px; ++it) {
      const double dx = (*it)->pt.x - at.x, dy = (*it)->pt.y - at.y;
      const double d2 = dx * dx + dy * dy;
      if (d2 < best_d2 || (d2 == best_d2 && (!best || *it < best))) {
        best_d2 = d2;
        best = *it;
      }
    }
    cv::KeyPoint kp = best ? *best : fallback;
    kp.pt = at;
    matched[i] = best != nullptr;
    out.push_back(kp);
  }
  return out;
}

namespace {

struct StoredImage {
  int64_t image_id = 0;
  std::string name;
  std::optional<int> width, height;
};

struct Inputs {
  int64_t recon_id = 0;
  std::vector<StoredImage> images;
  std::vector<SfmObservation> observations;
};

// The reconstruction, locked against a concurrent replace or a second `geolift features`.
Inputs LoadInputs(sql::Connection& conn, const std::string& name) {
  sql::Result r = conn.Query("SELECT id FROM reconstructions WHERE name = $1 FOR UPDATE", name);
  if (r.Rows() == 0) Fail("no reconstruction named '{}' (geolift info lists them)", name);
  Inputs in;
  in.recon_id = r.Int(0, 0);
  sql::Result images = conn.Query(
      "SELECT i.image_id, i.name, c.width, c.height FROM sfm_images i JOIN sfm_cameras c ON "
      "c.recon_id = i.recon_id AND c.camera_id = i.camera_id WHERE i.recon_id = $1 ORDER BY "
      "i.image_id",
      in.recon_id);
  for (int i = 0; i < images.Rows(); ++i) {
    StoredImage image{images.Int(i, 0), std::string(images.Text(i, 1)), std::nullopt, std::nullopt};
    if (auto w = images.OptInt(i, 2)) image.width = static_cast<int>(*w);
    if (auto h = images.OptInt(i, 3)) image.height = static_cast<int>(*h);
    in.images.push_back(std::move(image));
  }
  conn.CopyOutBinaryRows(
      "COPY (SELECT image_id, point2d_idx, x_px, y_px, point_id FROM sfm_observations WHERE "
      "recon_id = " +
          std::to_string(in.recon_id) + ") TO STDOUT (FORMAT binary)",
      [&](const std::vector<sql::CopyField>& f) {
        in.observations.push_back({sql::CopyInt64(*f[0]), sql::CopyInt32(*f[1]),
                                   sql::CopyFloat8(*f[2]), sql::CopyFloat8(*f[3]),
                                   sql::CopyInt64(*f[4])});
      });
  if (in.images.empty() || in.observations.empty()) {
    Fail("reconstruction '{}' has no images with observations: there is nothing to describe", name);
  }
  return in;
}

// Every image is there before the long work starts.
void RequireImageFiles(const Inputs& in, const fs::path& dir) {
  std::vector<std::string> missing;
  for (const StoredImage& image : in.images) {
    std::error_code ec;
    if (!fs::exists(dir / image.name, ec)) missing.push_back((dir / image.name).string());
  }
  if (!missing.empty()) {
    Fail("{}: no such file ({} of the {} images are missing from {})", missing.front(),
         missing.size(), in.images.size(), dir.string());
  }
}

// What one image gives: per observation it describes, the observation and its bytes.
struct ImageDescriptors {
  std::vector<size_t> observations;
  std::vector<uint8_t> bytes;  // 128 per observation
  int64_t matched = 0, fallback = 0, outside = 0;
};

ImageDescriptors DescribeImage(const StoredImage& image, const fs::path& path,
                               const std::vector<size_t>& observed, const Inputs& in,
                               double radius_px) {
  const cv::Mat grey = ReadGreyImage(path);
  if ((image.width && *image.width != grey.cols) || (image.height && *image.height != grey.rows)) {
    Fail("{}: {}x{} pixels, but the reconstruction's camera of image '{}' is {}x{}", path.string(),
         grey.cols, grey.rows, image.name, image.width.value_or(0), image.height.value_or(0));
  }
  ImageDescriptors out;
  std::vector<cv::Point2d> at;
  for (size_t o : observed) {
    const SfmObservation& obs = in.observations[o];
    if (obs.x_px < 0 || obs.y_px < 0 || obs.x_px >= grey.cols || obs.y_px >= grey.rows) {
      ++out.outside;
      continue;
    }
    out.observations.push_back(o);
    at.emplace_back(obs.x_px, obs.y_px);
  }
  cv::Ptr<cv::SIFT> sift = cv::SIFT::create();
  std::vector<cv::KeyPoint> detections;
  sift->detect(grey, detections);
  std::vector<bool> matched;
  std::vector<cv::KeyPoint> keypoints = KeypointsAtObservations(detections, at, radius_px, matched);
  cv::Mat descriptors;
  // All of an image's keypoints in one call: the pyramid then starts at the same octave for all.
  sift->compute(grey, keypoints, descriptors);
  if (descriptors.rows != static_cast<int>(at.size()) || keypoints.size() != at.size())
    Fail("{}: OpenCV's SIFT described {} of {} keypoints", path.string(), descriptors.rows,
         at.size());
  out.bytes.resize(at.size() * sql::kDescriptorBytes);
  for (int i = 0; i < descriptors.rows; ++i)
    SiftToL1RootBytes(descriptors.ptr<float>(i), out.bytes.data() + i * sql::kDescriptorBytes);
  out.matched = std::count(matched.begin(), matched.end(), true);
  out.fallback = static_cast<int64_t>(matched.size()) - out.matched;
  return out;
}

// OpenCV's own threads off while images are described in parallel, on again after.
class OpenCvThreads {
 public:
  explicit OpenCvThreads(int jobs) : saved_(cv::getNumThreads()) {
    if (jobs > 1) cv::setNumThreads(1);
  }
  ~OpenCvThreads() { cv::setNumThreads(saved_); }

 private:
  int saved_;
};

}  // namespace

FeaturesReport ComputePointFeatures(sql::Connection& conn, const FeaturesOptions& options) {
  options.Check();
  std::error_code ec;
  if (!fs::is_directory(options.images_dir, ec))
    Fail("{}: not a directory (--images: the folder of the images)", options.images_dir.string());
  const Inputs in = LoadInputs(conn, options.name);
  FeaturesReport report;
  report.name = options.name;
  report.recon_id = in.recon_id;
  report.images = static_cast<int64_t>(in.images.size());
  sql::Result existing = conn.Query(
      "SELECT source, source_path FROM point_descriptor_sets WHERE recon_id = $1", in.recon_id);
  if (existing.Rows() > 0 && !options.replace) {
    Fail("reconstruction '{}' has descriptors already ({}, {}); --replace computes them again",
         options.name, existing.Text(0, 0), existing.Text(0, 1));
  }
  RequireImageFiles(in, options.images_dir);

  std::unordered_map<int64_t, std::vector<size_t>> by_image;
  for (size_t o = 0; o < in.observations.size(); ++o)
    by_image[in.observations[o].image_id].push_back(o);
  DescriptorAccumulator sums(in.observations);
  std::mutex mutex;  // guards sums, report and progress
  Progress progress("features " + options.name, in.images.size(), "images");
  {
    OpenCvThreads threads(options.jobs);
    ParallelFor(
        in.images.size(),
        [&](size_t i) {
          const StoredImage& image = in.images[i];
          const auto observed = by_image.find(image.image_id);
          ImageDescriptors d;
          if (observed != by_image.end()) {
            d = DescribeImage(image, options.images_dir / image.name, observed->second, in,
                              options.match_radius_px);
          }
          std::lock_guard lock(mutex);
          for (size_t k = 0; k < d.observations.size(); ++k)
            sums.Add(d.observations[k], d.bytes.data() + k * sql::kDescriptorBytes);
          report.matched += d.matched;
          report.fallback += d.fallback;
          report.outside += d.outside;
          progress.Add(1);
        },
        static_cast<unsigned>(options.jobs), /*chunk=*/1);
  }
  progress.Finish();
  const sql::PointDescriptors points = sums.Finish();
  report.observations = sums.added();
  report.points = static_cast<int64_t>(points.size());
  report.replaced = existing.Rows() > 0 && sql::DeletePointDescriptors(conn, in.recon_id);
  sql::DescriptorSetInfo info;
  info.source = "opencv-sift";
  info.source_path = fs::absolute(options.images_dir).lexically_normal().string();
  CheckUtf8Text(info.source_path, "the folder name", options.images_dir.string());
  info.descriptor_count = report.observations;
  info.options = {{"normalization", "l1_root"},
                  {"match_radius_px", options.match_radius_px},
                  {"matched", report.matched},
                  {"fallback", report.fallback},
                  {"outside", report.outside}};
  sql::StorePointDescriptors(conn, in.recon_id, points, info);
  return report;
}

}  // namespace geolift::ingest
