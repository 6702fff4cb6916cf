#include "tests/synth/synthetic_photo_db.h"

#include <fmt/format.h>

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstring>
#include <fstream>
#include <map>
#include <numeric>
#include <opencv2/features2d.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <unordered_map>

#include "core/error.h"
#include "tests/synth/colmap_database.h"

namespace geolift::synth {
namespace {

using Eigen::Vector2d;
using Eigen::Vector3d;

constexpr double kPi = 3.14159265358979323846;

void WriteBytes(const std::filesystem::path& path, const void* data, size_t bytes) {
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  if (!out) Fail("cannot write {}: {}", path.string(), std::strerror(errno));
  out.write(static_cast<const char*>(data), static_cast<std::streamsize>(bytes));
  out.close();
  if (!out) Fail("cannot write {}: {}", path.string(), std::strerror(errno));
}

void MakeDirectories(const std::filesystem::path& dir) {
  std::error_code error;
  std::filesystem::create_directories(dir, error);
  if (error) Fail("cannot create {}: {}", dir.string(), error.message());
}

// COLMAP's L1_ROOT descriptor bytes of OpenCV's float SIFT descriptor.
void RootSiftBytes(const float* in, uint8_t* out) {
  double l1 = 0.0;
  for (int k = 0; k < 128; ++k) l1 += std::abs(in[k]);
  for (int k = 0; k < 128; ++k) {
    const double root = l1 > 0.0 ? std::sqrt(std::abs(in[k]) / l1) : 0.0;
    out[k] = static_cast<uint8_t>(std::min(255.0, std::round(512.0 * root)));
  }
}

std::optional<Vector2d> ProjectMap(const SynthCamera& camera, const Vector3d& x_map) {
  return camera.intrinsics.Project(camera.cam_from_map.Apply(x_map));
}

double FocalPx(const Intrinsics& intrinsics) {
  const Camera camera = ToCamera(intrinsics);
  return std::sqrt(camera.FocalX() * camera.FocalY());
}

// Whether every ray within one pixel of sample (su, sv) that hits something hits `plane`.
bool OnePlaneAround(const PhotoScene& scene, const Photo& photo, int su, int sv, int plane) {
  const int ss = photo.supersample, w = photo.SampleWidth(), h = photo.SampleHeight();
  for (int v = std::max(0, sv - ss); v <= std::min(h - 1, sv + ss); ++v) {
    for (int u = std::max(0, su - ss); u <= std::min(w - 1, su + ss); ++u) {
      const int32_t patch = photo.patch_ids[static_cast<size_t>(v) * w + u];
      if (patch >= 0 && scene.patches()[patch].plane != plane) return false;
    }
  }
  return true;
}

// Whether a local point on a wall or plinth patch lies within its rectangle.
bool WithinPatch(const SurfacePatch& patch, const Vector3d& x_local) {
  if (patch.kind != PatchKind::kWall && patch.kind != PatchKind::kPlinth) return true;
  const double u = (x_local.head<2>() - patch.edge_start).dot(patch.edge_direction);
  return u >= 0.0 && u <= patch.edge_length_m && x_local.z() >= patch.z_min_m &&
         x_local.z() <= patch.z_max_m;
}

Surface SurfaceOf(PatchKind kind) {
  switch (kind) {
    case PatchKind::kWall:
      return Surface::kFacade;
    case PatchKind::kRoof:
      return Surface::kRoof;
    case PatchKind::kGround:
    case PatchKind::kPlinth:
    case PatchKind::kFigure:  // not a map surface: KeypointTruths leaves it out
      break;
  }
  return Surface::kGround;
}

// One keypoint with a valid back-projection, for the track search.
struct Entry {
  int image = 0;
  int keypoint = 0;
  const KeypointTruth* truth = nullptr;
  Vector2d pixel = Vector2d::Zero();
};

struct CellKey {
  int64_t x, y, z;
  bool operator==(const CellKey& o) const { return x == o.x && y == o.y && z == o.z; }
};
struct CellHash {
  size_t operator()(const CellKey& k) const {
    return static_cast<size_t>(k.x * 73856093LL ^ k.y * 19349663LL ^ k.z * 83492791LL);
  }
};

// Union-find over entries whose components keep one keypoint per image.
class TrackSets {
 public:
  explicit TrackSets(const std::vector<Entry>& entries) : parent_(entries.size()) {
    std::iota(parent_.begin(), parent_.end(), 0);
    members_.resize(entries.size());
    for (size_t i = 0; i < entries.size(); ++i) members_[i] = {static_cast<int>(i)};
    entries_ = &entries;
  }
  int Find(int a) {
    while (parent_[a] != a) a = parent_[a] = parent_[parent_[a]];
    return a;
  }
  // Joins the components of a and b unless that puts two keypoints of one image in one track.
  void Join(int a, int b) {
    int ra = Find(a), rb = Find(b);
    if (ra == rb) return;
    for (int x : members_[ra]) {
      for (int y : members_[rb]) {
        if ((*entries_)[x].image == (*entries_)[y].image) return;
      }
    }
    if (members_[ra].size() < members_[rb].size()) std::swap(ra, rb);
    parent_[rb] = ra;
    members_[ra].insert(members_[ra].end(), members_[rb].begin(), members_[rb].end());
    members_[rb].clear();
  }
  const std::vector<int>& Members(int root) const { return members_[root]; }

 private:
  std::vector<int> parent_;
  std::vector<std::vector<int>> members_;
  const std::vector<Entry>* entries_;
};

struct Candidate {
  double cost;
  int a, b;
  bool operator<(const Candidate& o) const {
    return std::tie(cost, a, b) < std::tie(o.cost, o.a, o.b);
  }
};

// Whether entries a and b (of different images) see one point: the same plane, 3D points close,
// each projecting near the other keypoint, blob sizes alike; the cost is the reprojection sum.
std::optional<double> PairCost(const SynthScene& scene, const Entry& a, const Entry& b,
                               const TrackOptions& options) {
  if (a.image == b.image || a.truth->plane != b.truth->plane) return std::nullopt;
  if ((a.truth->xyz_map - b.truth->xyz_map).norm() > options.max_point_distance_m)
    return std::nullopt;
  const double ratio = a.truth->scale_m / b.truth->scale_m;
  if (!(ratio <= options.max_scale_ratio && ratio >= 1.0 / options.max_scale_ratio))
    return std::nullopt;
  const auto in_b = ProjectMap(scene.cameras[b.image], a.truth->xyz_map);
  const auto in_a = ProjectMap(scene.cameras[a.image], b.truth->xyz_map);
  if (!in_a || !in_b) return std::nullopt;
  const double ea = (*in_a - a.pixel).norm(), eb = (*in_b - b.pixel).norm();
  if (ea > options.max_reprojection_px || eb > options.max_reprojection_px) return std::nullopt;
  return ea + eb;
}

std::vector<Candidate> FindCandidates(const SynthScene& scene, const std::vector<Entry>& entries,
                                      const TrackOptions& options) {
  const double cell = options.max_point_distance_m;
  auto key_of = [&](const Vector3d& x) {
    return CellKey{static_cast<int64_t>(std::floor(x.x() / cell)),
                   static_cast<int64_t>(std::floor(x.y() / cell)),
                   static_cast<int64_t>(std::floor(x.z() / cell))};
  };
  std::unordered_map<CellKey, std::vector<int>, CellHash> grid;
  for (size_t i = 0; i < entries.size(); ++i)
    grid[key_of(entries[i].truth->xyz_map)].push_back(static_cast<int>(i));
  std::vector<Candidate> candidates;
  for (size_t i = 0; i < entries.size(); ++i) {
    const CellKey k = key_of(entries[i].truth->xyz_map);
    for (int64_t dz = -1; dz <= 1; ++dz) {
      for (int64_t dy = -1; dy <= 1; ++dy) {
        for (int64_t dx = -1; dx <= 1; ++dx) {
          const auto found = grid.find(CellKey{k.x + dx, k.y + dy, k.z + dz});
          if (found == grid.end()) continue;
          for (int j : found->second) {
            if (j <= static_cast<int>(i)) continue;
            if (auto cost = PairCost(scene, entries[i], entries[j], options))
              candidates.push_back({*cost, static_cast<int>(i), j});
          }
        }
      }
    }
  }
  std::sort(candidates.begin(), candidates.end());
  return candidates;
}

// The track of `members` (sorted by image): their mean point, with members whose keypoint is
// farther than max_track_reprojection_px from its projection dropped (and the mean taken again);
// nullopt when fewer than min_track_length remain.
std::optional<SynthPoint> FinishTrack(const PhotoScene& scene, const std::vector<Entry>& entries,
                                      std::vector<int> members, const TrackOptions& options) {
  const SynthScene& synth = scene.scene();
  for (int round = 0; round < 4; ++round) {
    if (static_cast<int>(members.size()) < options.min_track_length) return std::nullopt;
    Vector3d mean = Vector3d::Zero();
    for (int m : members) mean += entries[m].truth->xyz_map;
    mean /= static_cast<double>(members.size());
    std::vector<int> kept;
    for (int m : members) {
      const auto pixel = ProjectMap(synth.cameras[entries[m].image], mean);
      if (pixel && (*pixel - entries[m].pixel).norm() <= options.max_track_reprojection_px)
        kept.push_back(m);
    }
    if (kept.size() < members.size()) {
      members = std::move(kept);
      continue;
    }
    const KeypointTruth& first = *entries[members.front()].truth;
    const SurfacePatch& patch = scene.patches()[first.patch];
    SynthPoint point;
    point.surface = SurfaceOf(patch.kind);
    point.polygon_id = patch.polygon_id;
    if (patch.kind == PatchKind::kWall) {
      point.ring_index = patch.ring_index;
      point.edge_index = patch.edge_index;
    }
    point.xyz_map = mean;
    point.normal_map = patch.normal;
    point.xyz_sfm = synth.sfm_from_map.Apply(mean);
    const Vector3d rgb = 255.0 * scene.SurfaceColour(first.patch, mean - scene.origin_map(), 0.02);
    for (int c = 0; c < 3; ++c)
      point.rgb[c] = static_cast<uint8_t>(std::clamp(std::lround(rgb[c]), 0L, 255L));
    for (int m : members) {
      Observation observation;
      observation.camera_index = entries[m].image;
      observation.point2d_index = entries[m].keypoint;
      observation.pixel = entries[m].pixel;
      point.observations.push_back(observation);
    }
    return point;
  }
  return std::nullopt;
}

// The relative pose, essential and fundamental matrices of two cameras, as COLMAP stores them.
void SetTwoViewGeometry(const SynthCamera& c1, const SynthCamera& c2, ColmapDbPair& pair) {
  const Eigen::Matrix3d r1 = c1.cam_from_map.RotationMatrix(),
                        r2 = c2.cam_from_map.RotationMatrix();
  const Eigen::Matrix3d r = r2 * r1.transpose();
  Vector3d t = c2.cam_from_map.translation - r * c1.cam_from_map.translation;
  t.normalize();
  pair.cam2_from_cam1_rotation = Eigen::Quaterniond(r).normalized();
  pair.cam2_from_cam1_translation = t;
  Eigen::Matrix3d tx;
  tx << 0, -t.z(), t.y(), t.z(), 0, -t.x(), -t.y(), t.x(), 0;
  pair.E = tx * r;
  auto k_of = [](const SynthCamera& c) {
    const Camera camera = ToCamera(c.intrinsics);
    Eigen::Matrix3d k = Eigen::Matrix3d::Identity();
    k(0, 0) = camera.FocalX();
    k(1, 1) = camera.FocalY();
    k.block<2, 1>(0, 2) = camera.PrincipalPoint();
    return k;
  };
  pair.F = k_of(c2).inverse().transpose() * pair.E * k_of(c1).inverse();
}

// photos/README.md: what is in the folder and the conventions a reader needs.
std::string PhotoReadme(const PhotoDatabase& database, int min_pair_matches) {
  size_t keypoints = 0, observations = 0;
  for (const PhotoDatabaseImage& image : database.images) keypoints += image.features.Size();
  for (const SynthPoint& point : database.model.points) observations += point.observations.size();
  return fmt::format(
      "# Photo database from the exact geometry\n\n"
      "A COLMAP project made by geolift-synth --photos without an SfM run: the database cameras' "
      "photos rendered from the synthetic campus, SIFT keypoints detected in them, and tracks of "
      "keypoints whose exact 3D points coincide (within a few cm, reprojecting within 1.5 px, on "
      "one plane of the scene).\n\n"
      "- {} photos, {} keypoints, {} tracks, {} observations\n"
      "- `images/NAME.jpg`: the photos (JPEG)\n"
      "- `database.db`: COLMAP 3.8's SQLite schema. image_id = camera_id = the image's id in "
      "`sparse/images.txt`. `keypoints`: float32 rows x 6 (x, y, a11, a12, a21, a22; the centre "
      "of the top-left pixel is (0.5, 0.5), the affine shape is scale * rotation(orientation), "
      "scale the blob's sigma). `descriptors`: uint8 rows x 128, OpenCV's SIFT normalised as "
      "COLMAP stores its own (L1_ROOT: L1-normalised, square-rooted, 512 * value clamped to 255). "
      "`matches` and `two_view_geometries` (config 2, CALIBRATED; exact F, E, relative pose): "
      "the keypoint pairs of the tracks two images share, for pairs sharing at least {}.\n"
      "- `sparse/{{cameras,images,points3D}}.txt`: the COLMAP text model in the SfM frame of "
      "`../ground_truth.json`; 2D point i of an image is keypoint i of database.db (POINT3D_ID "
      "-1 where it is in no track).\n\n"
      "COLMAP's own database of the same photos (bench/build_synth_colmap.sh) numbers the images "
      "in its own order: join on the image name.\n",
      database.images.size(), keypoints, database.model.points.size(), observations,
      min_pair_matches);
}

int ColmapModelId(CameraModel model) {
  return model == CameraModel::kPinhole ? kColmapPinhole : kColmapSimpleRadial;
}

}  // namespace

void SiftOptions::Check() const {
  if (max_features < 1 || max_features > 1000000)
    FailUsage("SIFT max_features must be 1..1000000, not {}", max_features);
  if (octave_layers < 1 || octave_layers > 10)
    FailUsage("SIFT octave_layers must be 1..10, not {}", octave_layers);
  if (!(contrast_threshold > 0.0 && contrast_threshold < 1.0))
    FailUsage("SIFT contrast_threshold must be in (0, 1), not {}", contrast_threshold);
  if (!(edge_threshold > 1.0 && edge_threshold < 1000.0))
    FailUsage("SIFT edge_threshold must be in (1, 1000), not {}", edge_threshold);
}

void TrackOptions::Check() const {
  if (!(max_point_distance_m > 0.0 && max_point_distance_m <= 1.0))
    FailUsage("tracks: max_point_distance_m must be in (0, 1], not {}", max_point_distance_m);
  if (!(max_reprojection_px > 0.0 && max_reprojection_px <= 100.0))
    FailUsage("tracks: max_reprojection_px must be in (0, 100], not {}", max_reprojection_px);
  if (!(max_track_reprojection_px > 0.0 && max_track_reprojection_px <= 100.0))
    FailUsage("tracks: max_track_reprojection_px must be in (0, 100], not {}",
              max_track_reprojection_px);
  if (!(max_scale_ratio >= 1.0)) FailUsage("tracks: max_scale_ratio must be >= 1");
  if (min_track_length < 2) FailUsage("tracks: min_track_length must be >= 2");
  if (min_pair_matches < 1) FailUsage("tracks: min_pair_matches must be >= 1");
}

void PhotoDatabaseOptions::Check() const {
  photo.Check();
  sift.Check();
  tracks.Check();
  if (jpeg_quality < 1 || jpeg_quality > 100)
    FailUsage("JPEG quality must be 1..100, not {}", jpeg_quality);
}

double SiftFeatures::ScalePx(size_t i) const {
  return std::hypot(keypoints[i][2], keypoints[i][4]);
}

SiftFeatures DetectSift(const cv::Mat& image, const SiftOptions& options) {
  options.Check();
  cv::Mat grey = image;
  if (image.channels() == 3) cv::cvtColor(image, grey, cv::COLOR_BGR2GRAY);
  const cv::Ptr<cv::SIFT> sift =
      cv::SIFT::create(options.max_features, options.octave_layers, options.contrast_threshold,
                       options.edge_threshold, 1.6);
  std::vector<cv::KeyPoint> found;
  cv::Mat descriptors;
  sift->detectAndCompute(grey, cv::noArray(), found, descriptors);
  // A fixed order whatever order OpenCV's threads found them in.
  std::vector<int> order(found.size());
  std::iota(order.begin(), order.end(), 0);
  std::sort(order.begin(), order.end(), [&](int a, int b) {
    const cv::KeyPoint &p = found[a], &q = found[b];
    return std::tie(p.pt.y, p.pt.x, p.size, p.angle, a) <
           std::tie(q.pt.y, q.pt.x, q.size, q.angle, b);
  });
  SiftFeatures features;
  features.descriptors = cv::Mat(static_cast<int>(found.size()), 128, CV_8U);
  for (size_t r = 0; r < order.size(); ++r) {
    const cv::KeyPoint& k = found[order[r]];
    const double scale = k.size / 2.0, angle = k.angle * kPi / 180.0;
    const auto c = static_cast<float>(scale * std::cos(angle));
    const auto s = static_cast<float>(scale * std::sin(angle));
    features.keypoints.push_back({k.pt.x + 0.5f, k.pt.y + 0.5f, c, -s, s, c});
    RootSiftBytes(descriptors.ptr<float>(order[r]),
                  features.descriptors.ptr<uint8_t>(static_cast<int>(r)));
  }
  return features;
}

std::vector<std::pair<int, int>> MatchSift(const SiftFeatures& a, const SiftFeatures& b,
                                           double max_ratio) {
  std::vector<std::pair<int, int>> matches;
  if (a.Size() < 2 || b.Size() < 2) return matches;
  cv::Mat fa, fb;
  a.descriptors.convertTo(fa, CV_32F);
  b.descriptors.convertTo(fb, CV_32F);
  cv::BFMatcher matcher(cv::NORM_L2);
  std::vector<std::vector<cv::DMatch>> ab, ba;
  matcher.knnMatch(fa, fb, ab, 2);
  matcher.knnMatch(fb, fa, ba, 1);
  for (const auto& m : ab) {
    if (m.size() < 2 || !(m[0].distance < max_ratio * m[1].distance)) continue;
    const auto& back = ba[m[0].trainIdx];
    if (back.empty() || back[0].trainIdx != m[0].queryIdx) continue;
    matches.emplace_back(m[0].queryIdx, m[0].trainIdx);
  }
  return matches;
}

std::vector<KeypointTruth> KeypointTruths(const PhotoScene& scene, const SynthCamera& camera,
                                          const Photo& photo, const SiftFeatures& features) {
  std::vector<KeypointTruth> truths(features.Size());
  const int ss = photo.supersample;
  const double focal_px = FocalPx(camera.intrinsics);
  for (size_t k = 0; k < features.Size(); ++k) {
    const Vector2d pixel = features.Pixel(k);
    const int su =
        std::clamp(static_cast<int>(std::floor(pixel.x() * ss)), 0, photo.SampleWidth() - 1);
    const int sv =
        std::clamp(static_cast<int>(std::floor(pixel.y() * ss)), 0, photo.SampleHeight() - 1);
    const int patch = photo.patch_ids[static_cast<size_t>(sv) * photo.SampleWidth() + su];
    if (patch < 0) continue;
    const SurfacePatch& surface = scene.patches()[patch];
    if (surface.kind == PatchKind::kFigure) continue;  // figures are not in the map
    if (!OnePlaneAround(scene, photo, su, sv, surface.plane)) continue;
    const std::optional<Vector3d> x_local = scene.IntersectPatch(camera, pixel, patch);
    if (!x_local || !WithinPatch(surface, *x_local)) continue;
    KeypointTruth& truth = truths[k];
    truth.valid = true;
    truth.patch = patch;
    truth.plane = surface.plane;
    truth.xyz_map = *x_local + scene.origin_map();
    truth.scale_m = features.ScalePx(k) * (truth.xyz_map - camera.center_map).norm() / focal_px;
  }
  return truths;
}

std::vector<SynthPoint> BuildTracks(const PhotoScene& scene,
                                    const std::vector<PhotoDatabaseImage>& images,
                                    const TrackOptions& options) {
  options.Check();
  std::vector<Entry> entries;
  for (size_t i = 0; i < images.size(); ++i) {
    for (size_t k = 0; k < images[i].truth.size(); ++k) {
      if (!images[i].truth[k].valid) continue;
      entries.push_back({static_cast<int>(i), static_cast<int>(k), &images[i].truth[k],
                         images[i].features.Pixel(k)});
    }
  }
  TrackSets sets(entries);
  for (const Candidate& c : FindCandidates(scene.scene(), entries, options)) sets.Join(c.a, c.b);
  std::vector<SynthPoint> points;
  for (size_t i = 0; i < entries.size(); ++i) {
    if (sets.Find(static_cast<int>(i)) != static_cast<int>(i)) continue;
    std::vector<int> members = sets.Members(static_cast<int>(i));
    std::sort(members.begin(), members.end());  // entries are in (image, keypoint) order
    if (auto point = FinishTrack(scene, entries, std::move(members), options))
      points.push_back(std::move(*point));
  }
  // Number the tracks in the order of their first keypoint.
  std::sort(points.begin(), points.end(), [](const SynthPoint& a, const SynthPoint& b) {
    const Observation &x = a.observations.front(), &y = b.observations.front();
    return std::tie(x.camera_index, x.point2d_index) < std::tie(y.camera_index, y.point2d_index);
  });
  for (size_t i = 0; i < points.size(); ++i) points[i].point3d_id = static_cast<int>(i) + 1;
  return points;
}

std::vector<uchar> EncodeJpeg(const cv::Mat& image, int quality) {
  std::vector<uchar> bytes;
  if (!cv::imencode(".jpg", image, bytes, {cv::IMWRITE_JPEG_QUALITY, quality}))
    Fail("cannot encode a {} x {} photo as JPEG", image.cols, image.rows);
  return bytes;
}

PhotoDatabase BuildPhotoDatabase(const PhotoScene& scene, const PhotoDatabaseOptions& options) {
  options.Check();
  const SynthScene& synth = scene.scene();
  PhotoDatabase database;
  for (const SynthCamera& camera : synth.cameras) {
    const Photo photo = scene.Render(camera, options.photo);
    PhotoDatabaseImage& image = database.images.emplace_back();
    image.jpeg = EncodeJpeg(photo.image, options.jpeg_quality);
    const cv::Mat decoded = cv::imdecode(image.jpeg, cv::IMREAD_GRAYSCALE);
    image.features = DetectSift(decoded, options.sift);
    image.truth = KeypointTruths(scene, camera, photo, image.features);
  }
  database.model = synth;
  database.model.test_cameras.clear();
  database.model.points = BuildTracks(scene, database.images, options.tracks);
  return database;
}

std::vector<std::vector<Eigen::Vector2d>> PhotoDatabase::Points2d() const {
  std::vector<std::vector<Eigen::Vector2d>> points(images.size());
  for (size_t i = 0; i < images.size(); ++i) {
    for (size_t k = 0; k < images[i].features.Size(); ++k)
      points[i].push_back(images[i].features.Pixel(k));
  }
  return points;
}

std::vector<std::pair<std::pair<int, int>, std::vector<std::array<uint32_t, 2>>>>
PhotoDatabase::Matches(int min_matches) const {
  std::map<std::pair<int, int>, std::vector<std::array<uint32_t, 2>>> pairs;
  for (const SynthPoint& point : model.points) {
    const auto& obs = point.observations;
    for (size_t a = 0; a < obs.size(); ++a) {
      for (size_t b = a + 1; b < obs.size(); ++b) {
        pairs[{obs[a].camera_index, obs[b].camera_index}].push_back(
            {static_cast<uint32_t>(obs[a].point2d_index),
             static_cast<uint32_t>(obs[b].point2d_index)});
      }
    }
  }
  std::vector<std::pair<std::pair<int, int>, std::vector<std::array<uint32_t, 2>>>> out;
  for (auto& [pair, matches] : pairs) {
    if (static_cast<int>(matches.size()) >= min_matches) out.emplace_back(pair, std::move(matches));
  }
  return out;
}

void WritePhotoDatabase(const PhotoDatabase& database, const std::filesystem::path& dir,
                        int min_pair_matches) {
  const SynthScene& model = database.model;
  MakeDirectories(dir / "images");
  MakeDirectories(dir / "sparse");
  std::vector<ColmapDbCamera> cameras;
  std::vector<ColmapDbImage> images;
  for (size_t i = 0; i < database.images.size(); ++i) {
    const SynthCamera& camera = model.cameras[i];
    const PhotoDatabaseImage& image = database.images[i];
    WriteBytes(dir / "images" / camera.name, image.jpeg.data(), image.jpeg.size());
    cameras.push_back({camera.image_id, ColmapModelId(camera.intrinsics.model),
                       camera.intrinsics.width_px, camera.intrinsics.height_px,
                       camera.intrinsics.params, true});
    ColmapDbImage& row = images.emplace_back();
    row.image_id = camera.image_id;
    row.name = camera.name;
    row.camera_id = camera.image_id;
    for (const auto& k : image.features.keypoints)
      row.keypoints.insert(row.keypoints.end(), k.begin(), k.end());
    const cv::Mat& d = image.features.descriptors;
    row.descriptors.assign(d.data, d.data + d.total());
  }
  std::vector<ColmapDbPair> pairs;
  for (auto& [ij, matches] : database.Matches(min_pair_matches)) {
    ColmapDbPair& pair = pairs.emplace_back();
    pair.image_id1 = model.cameras[ij.first].image_id;
    pair.image_id2 = model.cameras[ij.second].image_id;
    pair.matches = std::move(matches);
    SetTwoViewGeometry(model.cameras[ij.first], model.cameras[ij.second], pair);
  }
  WriteColmapDatabase(dir / "database.db", cameras, images, pairs);
  const ColmapText text = ColmapTextModel(model, database.Points2d());
  WriteBytes(dir / "sparse" / "cameras.txt", text.cameras.data(), text.cameras.size());
  WriteBytes(dir / "sparse" / "images.txt", text.images.data(), text.images.size());
  WriteBytes(dir / "sparse" / "points3D.txt", text.points3d.data(), text.points3d.size());
  const std::string readme = PhotoReadme(database, min_pair_matches);
  WriteBytes(dir / "README.md", readme.data(), readme.size());
}

void WriteTestPhotos(const PhotoScene& scene, const std::filesystem::path& dir,
                     const PhotoOptions& options, int jpeg_quality) {
  MakeDirectories(dir);
  for (const SynthCamera& camera : scene.scene().test_cameras) {
    const std::vector<uchar> jpeg = EncodeJpeg(scene.Render(camera, options).image, jpeg_quality);
    WriteBytes(dir / camera.name, jpeg.data(), jpeg.size());
  }
}

}  // namespace geolift::synth
