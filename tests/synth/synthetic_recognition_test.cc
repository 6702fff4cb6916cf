// Issue 16's acceptance data: pedestrians rendered into the test photos, their exact boxes, the
// photos' exact labels, and the simulated detector. Images are small (320 x 240) so that every test
// runs in a few seconds.
#include "tests/synth/synthetic_recognition.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <map>
#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>
#include <set>
#include <string>
#include <vector>

#include "core/error.h"
#include "core/input_file.h"
#include "core/npy.h"
#include "core/process.h"
#include "query/raycaster.h"
#include "tests/support/pg_test.h"
#include "tests/synth/synthetic_campus.h"
#include "tests/synth/synthetic_photos.h"

namespace geolift::synth {
namespace {

using Eigen::Vector2d;
using Eigen::Vector3d;
using Box = std::array<double, 4>;
using ScratchDir = geolift::testing::TempDir;

SynthOptions SmallOptions() {
  SynthOptions o;
  o.seed = 16;
  o.site_size_m = {200.0, 200.0};
  o.buildings = 4;
  o.cameras = 12;
  o.points_per_building = 300;
  o.ground_points = 300;
  o.image_width_px = 320;
  o.image_height_px = 240;
  o.focal_length_px = 275.0;
  o.test_cameras = 6;
  return o;
}

PedestrianOptions SmallPedestrians() {
  PedestrianOptions o;
  o.per_test_camera = 6;
  o.max_distance_m = 25.0;
  return o;
}

std::vector<Figure> FiguresOf(const std::vector<Pedestrian>& pedestrians) {
  std::vector<Figure> figures;
  for (const Pedestrian& p : pedestrians) figures.push_back(PedestrianFigure(p));
  return figures;
}

TruthOptions SmallTruth() {
  TruthOptions o;
  o.min_box_height_px = 12.0;
  return o;
}

DetectorOptions SmallDetector() {
  DetectorOptions o;
  o.min_box_height_px = 12.0;
  return o;
}

// One scene with its pedestrians, for the tests that look at photos.
struct Fixture {
  SynthScene scene = GenerateSyntheticCampus(SmallOptions());
  std::vector<Pedestrian> pedestrians = PlacePedestrians(scene, SmallPedestrians());
  PhotoScene photos{scene, FiguresOf(pedestrians)};
};

const Fixture& Shared() {
  static const Fixture* fixture = new Fixture();
  return *fixture;
}

// PASCAL VOC average precision (IoU 0.5; the precision envelope integrated over recall) of
// scored boxes against truth boxes, per image.
double AveragePrecision(const std::vector<std::vector<Box>>& truth,
                        const std::vector<std::vector<std::pair<Box, double>>>& detections) {
  struct Ranked {
    double score;
    size_t image;
    Box box;
  };
  std::vector<Ranked> ranked;
  size_t positives = 0;
  for (size_t i = 0; i < truth.size(); ++i) {
    positives += truth[i].size();
    for (const auto& [box, score] : detections[i]) ranked.push_back({score, i, box});
  }
  std::stable_sort(ranked.begin(), ranked.end(),
                   [](const Ranked& a, const Ranked& b) { return a.score > b.score; });
  std::vector<std::vector<bool>> used(truth.size());
  for (size_t i = 0; i < truth.size(); ++i) used[i].assign(truth[i].size(), false);
  std::vector<double> precision, recall;
  size_t tp = 0;
  for (size_t k = 0; k < ranked.size(); ++k) {
    const Ranked& r = ranked[k];
    double best = 0.5;
    int match = -1;
    for (size_t j = 0; j < truth[r.image].size(); ++j) {
      const double iou = BoxIou(r.box, truth[r.image][j]);
      if (iou >= best) {
        best = iou;
        match = static_cast<int>(j);
      }
    }
    if (match >= 0 && !used[r.image][match]) {
      used[r.image][match] = true;
      ++tp;
    }
    precision.push_back(static_cast<double>(tp) / (k + 1));
    recall.push_back(static_cast<double>(tp) / std::max<size_t>(positives, 1));
  }
  for (size_t k = precision.size(); k-- > 1;)
    precision[k - 1] = std::max(precision[k - 1], precision[k]);
  double ap = 0.0, last_recall = 0.0;
  for (size_t k = 0; k < precision.size(); ++k) {
    ap += (recall[k] - last_recall) * precision[k];
    last_recall = recall[k];
  }
  return ap;
}

TEST(SynthRecognitionOptionsTest, ChecksRejectNonsense) {
  EXPECT_NO_THROW(RecognitionOptions{}.Check());
  RecognitionOptions o;
  o.pedestrians.per_test_camera = -1;
  EXPECT_THAT([&] { o.Check(); },
              ::testing::ThrowsMessage<Error>(::testing::HasSubstr("pedestrians per test photo")));
  o = {};
  o.pedestrians.min_height_m = 2.0;
  o.pedestrians.max_height_m = 1.0;
  EXPECT_THROW(o.Check(), Error);
  o = {};
  o.detector.recall = 1.5;
  EXPECT_THAT([&] { o.Check(); }, ::testing::ThrowsMessage<Error>(::testing::HasSubstr("recall")));
  o = {};
  o.detector.too_small_max = 1.2;
  EXPECT_THROW(o.Check(), Error);
  o = {};
  o.truth.min_visible_fraction = 0.0;
  EXPECT_THROW(o.Check(), Error);
}

TEST(SynthPedestrianTest, StandOnWalkableGroundInTheirCamerasViewAndApart) {
  const Fixture& f = Shared();
  ASSERT_FALSE(f.pedestrians.empty());
  std::map<int, int> per_camera;
  for (const Pedestrian& p : f.pedestrians) {
    ++per_camera[p.test_camera_index];
    const Vector2d foot = p.foot_map.head<2>();
    EXPECT_TRUE(IsWalkableLabel(TrueLabelAt(f.scene, foot))) << p.id;
    // The whole footprint (arms included) is on walkable ground at the foot's height.
    for (int k = 0; k < 16; ++k) {
      const double a = 2.0 * M_PI * (k + 0.5) / 16.0;
      const Vector2d q = foot + 0.4 * Vector2d(std::cos(a), std::sin(a));
      EXPECT_TRUE(IsWalkableLabel(TrueLabelAt(f.scene, q))) << p.id;
      EXPECT_EQ(*TrueGroundHeightAt(f.scene, q), p.foot_map.z()) << p.id;
    }
    EXPECT_EQ(p.foot_map.z(), *TrueGroundHeightAt(f.scene, foot));
    EXPECT_EQ(*TrueSurfacePolygonAt(f.scene, foot), p.ground_polygon_id);
    EXPECT_GE(p.height_m, 1.5);
    EXPECT_LE(p.height_m, 1.9);
    const SynthCamera& camera = f.scene.test_cameras[p.test_camera_index];
    const double distance_m = (camera.center_map - p.foot_map).head<2>().norm();
    EXPECT_GE(distance_m, 4.0);
    EXPECT_LE(distance_m, 25.0);
    for (const Pedestrian& q : f.pedestrians) {
      if (q.id != p.id) {
        EXPECT_GE((q.foot_map - p.foot_map).head<2>().norm(), 1.2);
      }
    }
  }
  for (int i = 0; i < static_cast<int>(f.scene.test_cameras.size()); ++i)
    EXPECT_GE(per_camera[i], 3) << f.scene.test_cameras[i].name << " shows too few";
}

TEST(SynthPedestrianTest, FiguresChangeOnlyTheirOwnPixelsAndAreNotInTheMap) {
  const Fixture& f = Shared();
  const PhotoScene plain(f.scene);
  const SynthCamera& camera = f.scene.test_cameras[0];
  const Photo with = f.photos.Render(camera), without = plain.Render(camera);
  const int ss = with.supersample;
  int figure_pixels = 0;
  for (int v = 0; v < with.image.rows; ++v) {
    for (int u = 0; u < with.image.cols; ++u) {
      bool figure = false;
      for (int dv = 0; dv < ss; ++dv) {
        for (int du = 0; du < ss; ++du) {
          const int32_t patch =
              with.patch_ids[static_cast<size_t>(v * ss + dv) * with.SampleWidth() + u * ss + du];
          figure |= patch >= 0 && f.photos.patches()[patch].kind == PatchKind::kFigure;
        }
      }
      figure_pixels += figure;
      if (!figure) {
        ASSERT_EQ(with.image.at<cv::Vec3b>(v, u), without.image.at<cv::Vec3b>(v, u))
            << "pixel " << u << "," << v;
      }
    }
  }
  EXPECT_GT(figure_pixels, 200);
  // Figure patches carry no map label, and the map's patches come first, unchanged.
  for (size_t i = 0; i < f.photos.patches().size(); ++i) {
    if (i < plain.patches().size()) {
      EXPECT_EQ(f.photos.patches()[i].kind, plain.patches()[i].kind);
    } else {
      EXPECT_EQ(f.photos.patches()[i].kind, PatchKind::kFigure);
      EXPECT_EQ(f.photos.PatchLabel(static_cast<int>(i)), 0);
    }
  }
}

TEST(SynthPedestrianTest, FigureIsAPersonShapeOfItsHeightWithClosedConvexParts) {
  Pedestrian p;
  p.id = 1;
  p.foot_map = Vector3d(100.0, 200.0, 1.0);
  p.height_m = 1.8;
  p.heading_rad = 0.3;
  const Figure figure = PedestrianFigure(p);
  ASSERT_EQ(figure.parts.size(), 8u);
  Eigen::AlignedBox3d box;
  for (const FigurePart& part : figure.parts) {
    Vector3d centre = Vector3d::Zero();
    for (const Vector3d& v : part.vertices_map) centre += v;
    centre /= static_cast<double>(part.vertices_map.size());
    for (size_t i = 0; i < part.faces.size(); ++i) {
      // Outward normals: the part's centre is behind every face; every vertex on or behind it.
      const Vector3d n = part.FaceNormal(i);
      const double offset = n.dot(part.vertices_map[part.faces[i][0]]);
      EXPECT_LT(n.dot(centre), offset - 1e-3);
      for (const Vector3d& v : part.vertices_map) EXPECT_LE(n.dot(v), offset + 1e-9);
      for (int k : part.faces[i]) EXPECT_NEAR(n.dot(part.vertices_map[k]), offset, 1e-9);
    }
    for (const Vector3d& v : part.vertices_map) box.extend(v);
  }
  EXPECT_NEAR(box.min().z(), 1.0, 1e-12);
  EXPECT_NEAR(box.max().z(), 2.8, 1e-12);
  const double width_m = (box.max() - box.min()).head<2>().norm();
  EXPECT_GT(width_m, 0.3);
  EXPECT_LT(width_m, 0.8);
  // A ray straight down onto the head enters it at the top; one beside the figure misses it.
  const FigureSolid solid(figure);
  const auto t = solid.RayEntry(Vector3d(100.0, 200.0, 10.0), Vector3d(0, 0, -1));
  ASSERT_TRUE(t.has_value());
  EXPECT_NEAR(*t, 10.0 - 2.8, 1e-9);
  EXPECT_FALSE(solid.RayEntry(Vector3d(101.0, 200.0, 10.0), Vector3d(0, 0, -1)).has_value());
  // Horizontally through the legs at knee height, from 5 m away: the nearer leg's side.
  const auto knee = solid.RayEntry(Vector3d(95.0, 200.0, 1.3), Vector3d(1, 0, 0));
  ASSERT_TRUE(knee.has_value());
  EXPECT_GT(*knee, 4.8);
  EXPECT_LT(*knee, 5.0);
}

// The samples of each figure recomputed from the renderer's patch ids: the truth box is exactly
// their extent, and each of them sees the figure in an exact ray test of the figure alone.
TEST(SynthRecognitionTruthTest, BoxesAreTheExactExtentOfThePedestriansSamples) {
  const Fixture& f = Shared();
  int boxes = 0, occluded = 0, truncated = 0, ignored = 0, samples = 0, misses = 0;
  for (const SynthCamera& camera : f.scene.test_cameras) {
    const Photo photo = f.photos.Render(camera);
    const auto views = ViewPedestrians(f.photos, camera, photo, f.pedestrians, SmallTruth());
    const int ss = photo.supersample, sw = photo.SampleWidth();
    const query::PixelRays rays(ToCamera(camera.intrinsics, ss));
    const Eigen::Matrix3d map_from_cam = camera.cam_from_map.RotationMatrix().transpose();
    std::map<int, Eigen::AlignedBox2i> extent;
    std::map<int, int> count;
    for (int v = 0; v < photo.SampleHeight(); ++v) {
      for (int u = 0; u < sw; ++u) {
        const int32_t patch = photo.patch_ids[static_cast<size_t>(v) * sw + u];
        if (patch < 0 || f.photos.patches()[patch].kind != PatchKind::kFigure) continue;
        const int figure = f.photos.patches()[patch].figure;
        extent[f.pedestrians[figure].id].extend(Eigen::Vector2i(u, v));
        ++count[f.pedestrians[figure].id];
        const Eigen::Vector2f xy = rays.At(u, v);
        const Vector3d direction = map_from_cam * Vector3d(xy.x(), xy.y(), 1.0);
        // Embree's float hits at the figure's very edge may differ from the exact test.
        misses += !FigureSolid(f.photos.figures()[figure])
                       .RayEntry(camera.center_map, direction)
                       .has_value();
        ++samples;
      }
    }
    ASSERT_EQ(views.size(), extent.size()) << camera.name;
    for (const PedestrianView& view : views) {
      const Eigen::AlignedBox2i& e = extent.at(view.pedestrian_id);
      EXPECT_EQ(view.box[0], static_cast<double>(e.min().x()) / ss);
      EXPECT_EQ(view.box[1], static_cast<double>(e.min().y()) / ss);
      EXPECT_EQ(view.box[2], static_cast<double>(e.max().x() + 1) / ss);
      EXPECT_EQ(view.box[3], static_cast<double>(e.max().y() + 1) / ss);
      EXPECT_EQ(view.visible_samples, count.at(view.pedestrian_id));
      EXPECT_GE(view.unoccluded_samples, view.visible_samples);
      // The projected box holds the visible samples' centres (half a sample inside the box's
      // edges); the flags follow their definitions.
      const double half = 0.5 / ss + 1e-6;
      EXPECT_LE(view.full_box[0], view.box[0] + half);
      EXPECT_LE(view.full_box[1], view.box[1] + half);
      EXPECT_GE(view.full_box[2], view.box[2] - half);
      EXPECT_GE(view.full_box[3], view.box[3] - half);
      EXPECT_EQ(view.occluded, view.visible_samples < 0.8 * view.unoccluded_samples);
      EXPECT_EQ(view.ignored, view.box[3] - view.box[1] < 12.0 ||
                                  view.visible_samples < 0.3 * view.unoccluded_samples);
      boxes += !view.ignored;
      occluded += view.occluded;
      truncated += view.truncated;
      ignored += view.ignored;
    }
  }
  std::printf(
      "%d truth boxes, %d occluded, %d truncated, %d ignored; %d of %d samples off the "
      "exact figure\n",
      boxes, occluded, truncated, ignored, misses, samples);
  EXPECT_LT(misses, 0.005 * samples);
  EXPECT_GE(boxes, 3 * static_cast<int>(f.scene.test_cameras.size()));
}

// Each pedestrian rendered with no other figure in the scene: it is seen at least as much as in
// the crowd and at most as much as the exact test of it alone says, and where nothing of the map
// hides it, exactly that much (up to Embree's float edges).
TEST(SynthRecognitionTruthTest, UnoccludedCountsAreWhatTheFigureAloneShows) {
  const Fixture& f = Shared();
  const SynthCamera& camera = f.scene.test_cameras[0];
  const Photo crowd = f.photos.Render(camera);
  const auto views = ViewPedestrians(f.photos, camera, crowd, f.pedestrians, SmallTruth());
  int whole = 0;
  for (const PedestrianView& view : views) {
    const auto it = std::find_if(f.pedestrians.begin(), f.pedestrians.end(),
                                 [&](const Pedestrian& p) { return p.id == view.pedestrian_id; });
    const std::vector<Pedestrian> one = {*it};
    const PhotoScene alone_scene(f.scene, FiguresOf(one));
    const Photo alone = alone_scene.Render(camera);
    const auto alone_views = ViewPedestrians(alone_scene, camera, alone, one, SmallTruth());
    ASSERT_EQ(alone_views.size(), 1u);
    const PedestrianView& a = alone_views[0];
    EXPECT_GE(a.visible_samples, view.visible_samples);
    const double edge = 0.01 * view.unoccluded_samples + 2;  // float edges go either way
    EXPECT_NEAR(a.unoccluded_samples, view.unoccluded_samples, edge);
    EXPECT_LE(a.visible_samples, view.unoccluded_samples + edge);
    if (a.visible_samples >= 0.99 * view.unoccluded_samples) ++whole;
  }
  EXPECT_GE(whole, 1) << "no pedestrian of " << views.size() << " seen whole";
}

TEST(SynthRecognitionTruthTest, PixelLabelsFollowTheRenderersSamplesAndTheTruthRaycast) {
  const Fixture& f = Shared();
  const SynthCamera& camera = f.scene.test_cameras[1];
  const Photo photo = f.photos.Render(camera);
  const cv::Mat labels = PixelLabels(f.photos, photo);
  ASSERT_EQ(labels.type(), CV_8UC1);
  ASSERT_EQ(labels.rows, 240);
  const int ss = photo.supersample;
  const TruthMaps truth = RenderTruth(f.scene, camera);
  int uniform = 0, agree_truth = 0, figure_pixels = 0;
  std::set<int> seen;
  for (int v = 0; v < labels.rows; ++v) {
    for (int u = 0; u < labels.cols; ++u) {
      std::map<int, int> counts;
      bool figure = false;
      for (int dv = 0; dv < ss; ++dv) {
        for (int du = 0; du < ss; ++du) {
          const size_t i = static_cast<size_t>(v * ss + dv) * photo.SampleWidth() + u * ss + du;
          const int32_t patch = photo.patch_ids[i];
          figure |= patch >= 0 && f.photos.patches()[patch].kind == PatchKind::kFigure;
          // The sample label is the patch's polygon label, sky above the horizon, else 0.
          if (patch >= 0 && f.photos.patches()[patch].kind != PatchKind::kFigure) {
            ASSERT_EQ(photo.sample_labels[i],
                      TruthLabelId(f.scene.Polygon(f.photos.patches()[patch].polygon_id).label));
          }
          ++counts[photo.sample_labels[i]];
        }
      }
      const int label = labels.at<uint8_t>(v, u);
      seen.insert(label);
      if (figure) {
        EXPECT_EQ(label, 0);
        ++figure_pixels;
        continue;
      }
      int most = 0;
      for (const auto& [l, c] : counts) most = std::max(most, c);
      EXPECT_EQ(counts[label], most) << u << "," << v;
      if (counts.size() == 1) {
        ++uniform;
        agree_truth += truth.labels[static_cast<size_t>(v) * truth.width + u] == label;
      }
    }
  }
  EXPECT_GT(figure_pixels, 50);
  EXPECT_TRUE(seen.count(1) && seen.count(3) && seen.count(5)) << "building, pavement, sky";
  // Where a pixel's rays agree, the truth ray cast through its centre (another code path) agrees.
  EXPECT_GT(agree_truth, 0.995 * uniform);
}

struct DetectorRunResult {
  std::vector<std::vector<Box>> truth;
  std::vector<std::vector<std::pair<Box, double>>> raw, context;
  std::map<DetectionKind, int> kinds;
};

// The simulated detector on every test photo, checked box by box; `context` rescoring keeps the
// raw score of boxes whose foot stands on walkable ground at a plausible height for its depth and
// sets the others to 0, as the context features would tell them.
DetectorRunResult RunDetector(const Fixture& f) {
  DetectorRunResult result;
  for (const SynthCamera& camera : f.scene.test_cameras) {
    const Photo photo = f.photos.Render(camera);
    const auto views = ViewPedestrians(f.photos, camera, photo, f.pedestrians, SmallTruth());
    auto& truth = result.truth.emplace_back();
    for (const PedestrianView& view : views) {
      if (!view.ignored) truth.push_back(view.box);
    }
    auto& raw = result.raw.emplace_back();
    auto& context = result.context.emplace_back();
    const auto detections = SimulateDetections(f.photos, camera, photo, views, SmallDetector());
    for (size_t k = 0; k < detections.size(); ++k) {
      const SimulatedDetection& d = detections[k];
      ++result.kinds[d.kind];
      if (k > 0) {
        EXPECT_LE(d.score, detections[k - 1].score);
      }
      EXPECT_EQ(d.component, AspectComponent(d.box));
      EXPECT_GE(d.box[0], 0.0);
      EXPECT_LE(d.box[2], 320.0);
      EXPECT_GT(d.score, 0.0);
      EXPECT_LT(d.score, 1.0);
      double best_iou = 0.0;
      for (const PedestrianView& view : views)
        best_iou = std::max(best_iou, BoxIou(d.box, view.box));
      if (d.kind == DetectionKind::kPedestrian) {
        EXPECT_GT(best_iou, 0.3);
      } else {
        EXPECT_LT(best_iou, 0.2);
      }
      // What stands at the box's foot (the bottom centre).
      const Vector2d foot(0.5 * (d.box[0] + d.box[2]), d.box[3]);
      const int su =
          std::min(static_cast<int>(foot.x() * photo.supersample), photo.SampleWidth() - 1);
      const int sv =
          std::min(static_cast<int>(foot.y() * photo.supersample), photo.SampleHeight() - 1);
      const size_t i = static_cast<size_t>(sv) * photo.SampleWidth() + su;
      const int patch = photo.patch_ids[i];
      const PatchKind kind = patch >= 0 ? f.photos.patches()[patch].kind : PatchKind::kFigure;
      if (d.kind == DetectionKind::kWall) {
        EXPECT_EQ(kind, PatchKind::kWall);
      }
      if (d.kind == DetectionKind::kSky) {
        EXPECT_EQ(photo.sample_labels[i], 5);
      }
      bool plausible = false;
      if (patch >= 0 && kind == PatchKind::kGround) {
        const auto x = f.photos.IntersectPatch(camera, foot, patch);
        const Vector3d x_map = *x + f.photos.origin_map();
        const double depth_m = camera.cam_from_map.Apply(x_map).z();
        const double person_px = 1.7 * 275.0 / depth_m;  // about: focal lengths vary by 5%
        const double ratio = (d.box[3] - d.box[1]) / person_px;
        plausible = ratio > 0.7 && ratio < 1.4;
        if (d.kind == DetectionKind::kTooLarge) {
          EXPECT_GT(ratio, 1.5);
        }
        if (d.kind == DetectionKind::kTooSmall) {
          EXPECT_LT(ratio, 0.7);
        }
        if (d.kind == DetectionKind::kGround) {
          EXPECT_TRUE(plausible) << ratio;
        }
      }
      raw.emplace_back(d.box, d.score);
      if (d.kind == DetectionKind::kPedestrian || plausible) context.emplace_back(d.box, d.score);
    }
  }
  return result;
}

TEST(SynthDetectorTest, FalseBoxesOfEveryKindMakeRawScoresMediocreAndContextTellsThemApart) {
  const DetectorRunResult r = RunDetector(Shared());
  for (DetectionKind kind :
       {DetectionKind::kPedestrian, DetectionKind::kWall, DetectionKind::kSky,
        DetectionKind::kTooLarge, DetectionKind::kTooSmall, DetectionKind::kGround}) {
    EXPECT_GT(r.kinds.count(kind) ? r.kinds.at(kind) : 0, 0) << DetectionKindName(kind);
  }
  const double raw_ap = AveragePrecision(r.truth, r.raw);
  const double context_ap = AveragePrecision(r.truth, r.context);
  std::printf("AP of the raw scores %.3f; with the foot and height test %.3f\n", raw_ap,
              context_ap);
  EXPECT_GT(raw_ap, 0.25);
  EXPECT_LT(raw_ap, 0.7);
  EXPECT_GT(context_ap, raw_ap + 0.15);
}

TEST(SynthRecognitionPhotoTest, JitterMovesColoursByAGainPerChannelAndNoise) {
  cv::Mat flat(60, 80, CV_8UC3, cv::Scalar(100, 120, 140));
  cv::Mat same = flat.clone();
  JitterPhoto(same, 0.0, 7);
  EXPECT_EQ(cv::countNonZero(cv::Mat(same != flat).reshape(1)), 0);
  cv::Mat a = flat.clone(), b = flat.clone(), c = flat.clone();
  JitterPhoto(a, 0.3, 7);
  JitterPhoto(b, 0.3, 7);
  JitterPhoto(c, 0.3, 8);
  EXPECT_EQ(cv::countNonZero(cv::Mat(a != b).reshape(1)), 0);
  EXPECT_GT(cv::countNonZero(cv::Mat(a != c).reshape(1)), 0);
  cv::Scalar mean, sd;
  cv::meanStdDev(a, mean, sd);
  for (int k = 0; k < 3; ++k) {
    const double value = 100.0 + 20.0 * k;
    // The gain is within exp(+-0.45) and the noise about 3 grey levels.
    EXPECT_GT(mean[k], value * std::exp(-0.45) - 1.0);
    EXPECT_LT(mean[k], value * std::exp(0.45) + 1.0);
    EXPECT_NEAR(sd[k], 3.0, 0.5);
  }
}

TEST(SynthDetectorTest, IsDeterministicForASeedAndChangesWithIt) {
  const Fixture& f = Shared();
  const SynthCamera& camera = f.scene.test_cameras[2];
  const Photo photo = f.photos.Render(camera);
  const auto views = ViewPedestrians(f.photos, camera, photo, f.pedestrians, SmallTruth());
  DetectorOptions o = SmallDetector();
  const auto a = SimulateDetections(f.photos, camera, photo, views, o);
  const auto b = SimulateDetections(f.photos, camera, photo, views, o);
  ASSERT_EQ(a.size(), b.size());
  for (size_t k = 0; k < a.size(); ++k) {
    EXPECT_EQ(a[k].box, b[k].box);
    EXPECT_EQ(a[k].score, b[k].score);
  }
  o.seed = 2;
  const auto c = SimulateDetections(f.photos, camera, photo, views, o);
  bool differs = c.size() != a.size();
  for (size_t k = 0; !differs && k < a.size(); ++k) differs = a[k].box != c[k].box;
  EXPECT_TRUE(differs);
  EXPECT_EQ(PlacePedestrians(f.scene, SmallPedestrians()).size(), f.pedestrians.size());
}

TEST(SynthRecognitionCommandTest, WritesTheDataDeterministicallyAndRejectsBadArguments) {
  const std::string binary = std::string(GEOLIFT_BINARY_DIR) + "/bin/geolift-synth";
  if (!std::filesystem::exists(binary)) GTEST_SKIP() << binary << " is not built";
  ScratchDir dir;
  const std::vector<std::string> args = {"--seed",           "16",      "--site-size",    "200,200",
                                         "--buildings",      "4",       "--cameras",      "12",
                                         "--image-size",     "320,240", "--focal",        "275",
                                         "--test-photos",    "3",       "--pedestrians",  "5",
                                         "--min-box-height", "12",      "--photo-jitter", "0.3"};
  std::vector<std::string> first = {binary, "--out", (dir.path() / "a").string()};
  first.insert(first.end(), args.begin(), args.end());
  std::vector<std::string> second = {binary, "--out", (dir.path() / "b").string()};
  second.insert(second.end(), args.begin(), args.end());
  const RunResult a = RunProcess(first), b = RunProcess(second);
  ASSERT_EQ(a.exit_code, 0) << a.output;
  ASSERT_EQ(b.exit_code, 0) << b.output;
  EXPECT_THAT(a.output, ::testing::HasSubstr("pedestrians"));
  for (const std::string file :
       {"recognition/truth.json", "recognition/detections.json",
        "recognition/detections_truth.json", "recognition/pedestrians.json",
        "recognition/labels/test_0002.png", "recognition/labels/test_0002.npy",
        "recognition/labels.json", "recognition/README.md", "test_photos/images/test_0003.jpg",
        "test_photos/ground_truth/test_0003.json"}) {
    ASSERT_TRUE(std::filesystem::is_regular_file(dir.path() / "a" / file)) << file;
    EXPECT_EQ(ReadTextFile(dir.path() / "a" / file), ReadTextFile(dir.path() / "b" / file)) << file;
  }
  // The files hold what the library computes: the labels of a fresh render of the same scene.
  SynthOptions o;  // what the flags above ask for
  o.seed = 16;
  o.site_size_m = {200.0, 200.0};
  o.buildings = 4;
  o.cameras = 12;
  o.image_width_px = 320;
  o.image_height_px = 240;
  o.focal_length_px = 275.0;
  o.test_cameras = 3;
  const SynthScene scene = GenerateSyntheticCampus(o);
  PedestrianOptions po;
  po.per_test_camera = 5;
  po.seed = 16;
  const auto pedestrians = PlacePedestrians(scene, po);
  const PhotoScene photos(scene, FiguresOf(pedestrians));
  const cv::Mat labels = PixelLabels(photos, photos.Render(scene.test_cameras[1]));
  const cv::Mat png = cv::imread((dir.path() / "a/recognition/labels/test_0002.png").string(),
                                 cv::IMREAD_UNCHANGED);
  ASSERT_EQ(png.type(), CV_8UC1);
  EXPECT_EQ(cv::countNonZero(png != labels), 0);
  const NpyArray npy = ReadNpy(dir.path() / "a/recognition/labels/test_0002.npy");
  ASSERT_EQ(npy.shape, (std::vector<size_t>{240, 320}));
  EXPECT_TRUE(std::equal(npy.bytes.begin(), npy.bytes.end(), labels.datastart));
  const auto truth = nlohmann::json::parse(ReadTextFile(dir.path() / "a/recognition/truth.json"));
  const auto dets =
      nlohmann::json::parse(ReadTextFile(dir.path() / "a/recognition/detections.json"));
  ASSERT_EQ(truth["images"].size(), 3u);
  ASSERT_EQ(dets["images"].size(), 3u);
  EXPECT_EQ(truth["images"][0]["image"], "test_0001.jpg");
  EXPECT_EQ(dets["images"][0]["image"], "test_0001.jpg");
  const auto& d0 = dets["images"][0]["detections"][0];
  EXPECT_EQ(d0["box"].size(), 4u);
  EXPECT_TRUE(d0["score"].is_number());
  EXPECT_TRUE(d0["component"].is_number_integer());
  EXPECT_EQ(pedestrians.size(), nlohmann::json::parse(ReadTextFile(
                                    dir.path() / "a/recognition/pedestrians.json"))["pedestrians"]
                                    .size());

  auto fails = [&](std::vector<std::string> extra, const std::string& message) {
    std::vector<std::string> argv = {binary, "--out", (dir.path() / "c").string()};
    argv.insert(argv.end(), extra.begin(), extra.end());
    const RunResult r = RunProcess(argv);
    EXPECT_EQ(r.exit_code, 2) << r.output;
    EXPECT_THAT(r.output, ::testing::HasSubstr(message));
  };
  fails({"--pedestrians", "3"}, "--test-photos");
  fails({"--test-photos", "1", "--pedestrians", "2", "--photo-jitter", "2"}, "photo jitter");
  fails({"--test-photos", "1", "--pedestrians", "-1"}, "pedestrians per test photo");
  fails({"--test-photos", "1", "--pedestrians", "2", "--distractors", "1,2"}, "--distractors");
  fails({"--test-photos", "1", "--pedestrians", "2", "--score-logits", "a,b,c"}, "--score-logits");
  fails({"--test-photos", "1", "--pedestrians", "2", "--detector-recall", "2"}, "recall");
  fails({"--test-photos", "1", "--pedestrians", "2", "--pedestrian-distance", "9,3"}, "distances");
}

}  // namespace
}  // namespace geolift::synth
