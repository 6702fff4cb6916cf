#include "tests/synth/synthetic_recognition.h"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>
#include <optional>
#include <system_error>

#include "core/colmap_text.h"
#include "core/error.h"
#include "core/labels.h"
#include "core/npy.h"
#include "query/raycaster.h"
#include "tests/synth/synth_rng.h"
#include "tests/synth/synthetic_photo_db.h"
#include "tests/synth/synthetic_textures.h"

namespace geolift::synth {
namespace {

using Eigen::Vector2d;
using Eigen::Vector3d;
using Box = std::array<double, 4>;

constexpr double kPi = 3.14159265358979323846;
constexpr uint8_t kSkyLabelId = 5;  // core/labels.h
constexpr double kCameraClearanceM = 1.5;

// ---- Placement.

// The ground polygon under a whole footprint, when it is walkable and at one height there.
std::optional<int> WalkableGroundAt(const SynthScene& scene, const Vector2d& foot_map,
                                    double radius_m) {
  const std::optional<int> centre = TrueSurfacePolygonAt(scene, foot_map);
  if (!centre || !IsWalkableLabel(scene.Polygon(*centre).label)) return std::nullopt;
  const double height_m = scene.Polygon(*centre).base_height_m;
  for (int k = 0; k < 12; ++k) {
    const double a = 2.0 * kPi * k / 12.0;
    const Vector2d p = foot_map + radius_m * Vector2d(std::cos(a), std::sin(a));
    const std::optional<int> id = TrueSurfacePolygonAt(scene, p);
    if (!id || !IsWalkableLabel(scene.Polygon(*id).label) ||
        scene.Polygon(*id).base_height_m != height_m)
      return std::nullopt;
  }
  return centre;
}

std::optional<Vector2d> ProjectMap(const SynthCamera& camera, const Vector3d& x_map) {
  return camera.intrinsics.Project(camera.cam_from_map.Apply(x_map));
}

Vector3d Jittered(Rng& rng, const Vector3d& rgb) {
  Vector3d out = rgb * rng.Uniform(0.85, 1.1);
  for (int c = 0; c < 3; ++c) out[c] = std::clamp(out[c] * rng.Uniform(0.95, 1.05), 0.0, 1.0);
  return out;
}

void DressPedestrian(Rng& rng, Pedestrian& p) {
  static const Vector3d kShirts[] = {{0.75, 0.15, 0.15}, {0.15, 0.30, 0.70}, {0.20, 0.55, 0.25},
                                     {0.85, 0.75, 0.20}, {0.85, 0.85, 0.82}, {0.12, 0.12, 0.13},
                                     {0.90, 0.45, 0.10}, {0.45, 0.20, 0.55}, {0.10, 0.55, 0.55},
                                     {0.90, 0.55, 0.65}, {0.50, 0.50, 0.52}};
  static const Vector3d kTrousers[] = {{0.20, 0.25, 0.40},
                                       {0.10, 0.10, 0.10},
                                       {0.35, 0.35, 0.37},
                                       {0.60, 0.52, 0.38},
                                       {0.35, 0.25, 0.18}};
  static const Vector3d kSkins[] = {
      {0.95, 0.80, 0.68}, {0.85, 0.65, 0.50}, {0.65, 0.45, 0.32}, {0.42, 0.28, 0.20}};
  static const Vector3d kHair[] = {
      {0.10, 0.07, 0.05}, {0.30, 0.20, 0.10}, {0.75, 0.62, 0.35}, {0.50, 0.50, 0.50}};
  p.shirt_rgb = Jittered(rng, kShirts[rng.Index(std::size(kShirts))]);
  p.trousers_rgb = Jittered(rng, kTrousers[rng.Index(std::size(kTrousers))]);
  p.skin_rgb = Jittered(rng, kSkins[rng.Index(std::size(kSkins))]);
  p.hair_rgb = Jittered(rng, kHair[rng.Index(std::size(kHair))]);
}

// The places pedestrians are tried at and kept: one camera's part of PlacePedestrians.
class Placer {
 public:
  Placer(const SynthScene& scene, const PedestrianOptions& options, std::vector<Pedestrian>& out)
      : scene_(scene),
        options_(options),
        out_(out),
        rng_(options.seed * 0x9e3779b97f4a7c15ULL ^ scene.options.seed) {}

  void PlaceFor(int camera_index) {
    const SynthCamera& camera = scene_.test_cameras[camera_index];
    const Vector3d forward = camera.cam_from_map.RotationMatrix().row(2).transpose();
    const double heading = std::atan2(forward.y(), forward.x());
    const Camera intrinsics = ToCamera(camera.intrinsics);
    const double half_fov = 0.9 * std::atan(0.5 * camera.intrinsics.width_px / intrinsics.FocalX());
    int placed = 0;
    for (int attempt = 0; attempt < options_.max_attempts && placed < options_.per_test_camera;
         ++attempt) {
      const double distance_m = rng_.Uniform(options_.min_distance_m, options_.max_distance_m);
      const double bearing = heading + rng_.Uniform(-half_fov, half_fov);
      const double height_m = rng_.Uniform(options_.min_height_m, options_.max_height_m);
      const double facing = rng_.Uniform(0.0, 2.0 * kPi);
      const Vector2d foot =
          camera.center_map.head<2>() + distance_m * Vector2d(std::cos(bearing), std::sin(bearing));
      const std::optional<int> ground = WalkableGroundAt(scene_, foot, options_.footprint_radius_m);
      if (!ground || !Clear(foot)) continue;
      const Vector3d foot_map(foot.x(), foot.y(), scene_.Polygon(*ground).base_height_m);
      if (!Seen(camera, foot_map, height_m)) continue;
      Pedestrian& p = out_.emplace_back();
      p.id = static_cast<int>(out_.size());
      p.foot_map = foot_map;
      p.height_m = height_m;
      p.heading_rad = facing;
      p.ground_polygon_id = *ground;
      p.test_camera_index = camera_index;
      DressPedestrian(rng_, p);
      ++placed;
    }
  }

 private:
  // Room: away from the other pedestrians and from every test camera.
  bool Clear(const Vector2d& foot) const {
    for (const Pedestrian& p : out_) {
      if ((p.foot_map.head<2>() - foot).norm() < options_.min_spacing_m) return false;
    }
    for (const SynthCamera& c : scene_.test_cameras) {
      if ((c.center_map.head<2>() - foot).norm() < kCameraClearanceM) return false;
    }
    return true;
  }

  // Its middle seen past every building, its foot and head inside the image.
  bool Seen(const SynthCamera& camera, const Vector3d& foot_map, double height_m) const {
    const Vector3d middle = foot_map + Vector3d(0, 0, 0.5 * height_m);
    if (SegmentBlocked(scene_.polygons, camera.center_map, middle)) return false;
    for (const Vector3d& x : {foot_map, Vector3d(foot_map + Vector3d(0, 0, height_m))}) {
      const auto pixel = ProjectMap(camera, x);
      if (!pixel || !camera.intrinsics.Contains(*pixel)) return false;
    }
    return true;
  }

  const SynthScene& scene_;
  const PedestrianOptions& options_;
  std::vector<Pedestrian>& out_;
  Rng rng_;
};

// ---- The figure.

// A prism (or frustum) of a convex ring in the pedestrian's own frame (x right, y forward), from
// z0 to z1, the ring scaled by scale0 at z0 and scale1 at z1, its sides coloured by side_rgb(k)
// for the side from ring vertex k to k + 1.
template <typename SideColour>
FigurePart Prism(const Pedestrian& p, const std::vector<Vector2d>& ring, double z0, double z1,
                 double scale0, double scale1, SideColour side_rgb, const Vector3d& bottom_rgb,
                 const Vector3d& top_rgb) {
  const Vector2d forward(std::cos(p.heading_rad), std::sin(p.heading_rad));
  const Vector2d right(forward.y(), -forward.x());
  FigurePart part;
  const int n = static_cast<int>(ring.size());
  for (const auto& [z, scale] : {std::pair{z0, scale0}, std::pair{z1, scale1}}) {
    for (const Vector2d& q : ring) {
      const Vector2d xy = p.foot_map.head<2>() + scale * (q.x() * right + q.y() * forward);
      part.vertices_map.emplace_back(xy.x(), xy.y(), p.foot_map.z() + z);
    }
  }
  // (right, forward, up) is right-handed and the rings run clockwise seen from above, so the
  // bottom face (seen from below) follows the ring, the top face runs backwards over it, and the
  // outside of every ring edge is on its left.
  std::vector<int> bottom, top;
  for (int k = 0; k < n; ++k) {
    bottom.push_back(k);
    top.push_back(2 * n - 1 - k);
  }
  part.faces = {bottom, top};
  part.face_rgb = {bottom_rgb, top_rgb};
  for (int k = 0; k < n; ++k) {
    const int k1 = (k + 1) % n;
    part.faces.push_back({k1, k, n + k, n + k1});
    part.face_rgb.push_back(side_rgb(k));
  }
  return part;
}

std::vector<Vector2d> BoxRing(double cx, double cy, double hx, double hy) {
  return {{cx - hx, cy - hy}, {cx - hx, cy + hy}, {cx + hx, cy + hy}, {cx + hx, cy - hy}};
}
// Rings in (right, forward), clockwise seen from above, as Prism wants them.
std::vector<Vector2d> OctagonRing(double ax, double ay) {
  std::vector<Vector2d> ring;
  for (int k = 0; k < 8; ++k) {
    const double a = -(2.0 * kPi * k / 8.0 + kPi / 8.0);
    ring.emplace_back(ax * std::cos(a), ay * std::sin(a));
  }
  return ring;
}

// ---- What a photo shows of the pedestrians.

// The box of a figure's visible samples, accumulated over the photo.
struct SampleBox {
  int count = 0;
  int u0 = 0, v0 = 0, u1 = -1, v1 = -1;
  void Add(int u, int v) {
    if (count++ == 0) {
      u0 = u1 = u;
      v0 = v1 = v;
      return;
    }
    u0 = std::min(u0, u);
    u1 = std::max(u1, u);
    v0 = std::min(v0, v);
    v1 = std::max(v1, v);
  }
};

std::vector<SampleBox> FigureSampleBoxes(const PhotoScene& scene, const Photo& photo) {
  std::vector<SampleBox> boxes(scene.figures().size());
  const int sw = photo.SampleWidth(), sh = photo.SampleHeight();
  for (int v = 0; v < sh; ++v) {
    for (int u = 0; u < sw; ++u) {
      const int32_t patch = photo.patch_ids[static_cast<size_t>(v) * sw + u];
      if (patch < 0) continue;
      const int figure = scene.patches()[patch].figure;
      if (figure >= 0) boxes[figure].Add(u, v);
    }
  }
  return boxes;
}

// The box of a figure's projected vertices; nullopt when one is behind the camera.
std::optional<Box> ProjectedBox(const SynthCamera& camera, const Figure& figure) {
  Eigen::AlignedBox2d box;
  for (const FigurePart& part : figure.parts) {
    for (const Vector3d& x : part.vertices_map) {
      const auto pixel = ProjectMap(camera, x);
      if (!pixel) return std::nullopt;
      box.extend(*pixel);
    }
  }
  return Box{box.min().x(), box.min().y(), box.max().x(), box.max().y()};
}

// The samples within `range` (sample coordinates, clipped to the image) whose rays meet the
// figure alone.
int UnoccludedSamples(const SynthCamera& camera, const query::PixelRays& rays, const Figure& figure,
                      const Box& range, int sw, int sh) {
  const FigureSolid solid(figure);
  const Eigen::Matrix3d map_from_cam = camera.cam_from_map.RotationMatrix().transpose();
  const int u0 = std::clamp(static_cast<int>(std::floor(range[0])), 0, sw);
  const int v0 = std::clamp(static_cast<int>(std::floor(range[1])), 0, sh);
  const int u1 = std::clamp(static_cast<int>(std::ceil(range[2])), 0, sw);
  const int v1 = std::clamp(static_cast<int>(std::ceil(range[3])), 0, sh);
  int count = 0;
  for (int v = v0; v < v1; ++v) {
    for (int u = u0; u < u1; ++u) {
      const Eigen::Vector2f xy = rays.At(u, v);
      const Vector3d direction = map_from_cam * Vector3d(xy.x(), xy.y(), 1.0);
      count += solid.RayEntry(camera.center_map, direction).has_value();
    }
  }
  return count;
}

// ---- The simulated detector.

// v to `decimals` places (through a power of ten, so that the double printed is the decimal).
double Round(double v, int decimals) {
  const double scale = std::pow(10.0, decimals);
  return std::round(v * scale) / scale;
}

// One photo's detections in the making.
class DetectorRun {
 public:
  DetectorRun(const PhotoScene& scene, const SynthCamera& camera, const Photo& photo,
              const std::vector<PedestrianView>& views, const DetectorOptions& options)
      : scene_(scene),
        camera_(camera),
        photo_(photo),
        views_(views),
        options_(options),
        rng_(options.seed * 0x2545f4914f6cdd1dULL + static_cast<uint64_t>(camera.image_id)) {}

  std::vector<SimulatedDetection> Run() {
    for (const PedestrianView& view : views_) {
      if (view.ignored || !rng_.Chance(options_.recall)) continue;
      Add(Jitter(view.box), DetectionKind::kPedestrian, view.pedestrian_id);
    }
    const std::pair<DetectionKind, int> falses[] = {{DetectionKind::kWall, options_.wall},
                                                    {DetectionKind::kSky, options_.sky},
                                                    {DetectionKind::kTooLarge, options_.too_large},
                                                    {DetectionKind::kTooSmall, options_.too_small},
                                                    {DetectionKind::kGround, options_.ground}};
    for (const auto& [kind, count] : falses) {
      for (int n = 0; n < count; ++n) {
        for (int attempt = 0; attempt < kAttempts; ++attempt) {
          const std::optional<Box> box = FalseBox(kind);
          if (box && Fits(*box)) {
            Add(*box, kind, 0);
            break;
          }
        }
      }
    }
    std::stable_sort(out_.begin(), out_.end(),
                     [](const auto& a, const auto& b) { return a.score > b.score; });
    return std::move(out_);
  }

 private:
  static constexpr int kAttempts = 200;

  void Add(const Box& box, DetectionKind kind, int pedestrian_id) {
    SimulatedDetection& d = out_.emplace_back();
    for (int k = 0; k < 4; ++k) d.box[k] = Round(box[k], 2);
    const double mean =
        kind == DetectionKind::kPedestrian ? options_.true_logit_mean : options_.false_logit_mean;
    d.score = Round(1.0 / (1.0 + std::exp(-(mean + options_.logit_sigma * rng_.Normal()))), 4);
    d.component = AspectComponent(d.box);
    d.kind = kind;
    d.pedestrian_id = pedestrian_id;
  }

  // A true box with every edge moved, kept inside the image and at least a pixel wide.
  Box Jitter(const Box& box) {
    const double w = box[2] - box[0], h = box[3] - box[1];
    const double sigma = options_.jitter;
    Box out = {box[0] + sigma * w * rng_.Normal(), box[1] + sigma * h * rng_.Normal(),
               box[2] + sigma * w * rng_.Normal(), box[3] + sigma * h * rng_.Normal()};
    out[0] = std::clamp(out[0], 0.0, Width() - 1.0);
    out[1] = std::clamp(out[1], 0.0, Height() - 1.0);
    out[2] = std::clamp(out[2], out[0] + 1.0, Width());
    out[3] = std::clamp(out[3], out[1] + 1.0, Height());
    return out;
  }

  double Width() const { return photo_.image.cols; }
  double Height() const { return photo_.image.rows; }

  // Inside the image, tall enough, and away from every pedestrian.
  bool Fits(const Box& box) const {
    if (box[0] < 0.0 || box[1] < 0.0 || box[2] > Width() || box[3] > Height()) return false;
    if (box[3] - box[1] < options_.min_box_height_px) return false;
    for (const PedestrianView& view : views_) {
      if (BoxIou(box, view.box) >= 0.2) return false;
    }
    for (const SimulatedDetection& d : out_) {  // nor on another false box
      if (d.kind != DetectionKind::kPedestrian && BoxIou(box, d.box) >= 0.5) return false;
    }
    return true;
  }

  // A false box of `kind` standing on a random sample of the right surface, or nullopt when the
  // sample drawn is not one.
  std::optional<Box> FalseBox(DetectionKind kind) {
    const int su = rng_.Index(photo_.SampleWidth()), sv = rng_.Index(photo_.SampleHeight());
    const size_t i = static_cast<size_t>(sv) * photo_.SampleWidth() + su;
    const int patch = photo_.patch_ids[i];
    const uint8_t label = photo_.sample_labels[i];
    const double ss = photo_.supersample;
    const Vector2d foot((su + 0.5) / ss, (sv + 0.5) / ss);
    if (kind == DetectionKind::kSky) {
      if (label != kSkyLabelId) return std::nullopt;
      const double h = rng_.Uniform(options_.min_box_height_px,
                                    std::max(1.5 * options_.min_box_height_px, 0.3 * Height()));
      return Standing(foot, h, rng_.Uniform(0.2, 0.6));
    }
    if (patch < 0) return std::nullopt;
    const PatchKind surface = scene_.patches()[patch].kind;
    const bool on_walkable = surface == PatchKind::kGround && (label == 2 || label == 3);
    if (kind == DetectionKind::kWall ? surface != PatchKind::kWall : !on_walkable)
      return std::nullopt;
    double factor = rng_.Uniform(0.9, 1.1);
    if (kind == DetectionKind::kTooLarge)
      factor = rng_.Uniform(options_.too_large_min, options_.too_large_max);
    if (kind == DetectionKind::kTooSmall)
      factor = rng_.Uniform(options_.too_small_min, options_.too_small_max);
    const std::optional<double> h = PersonHeightPx(foot, patch, rng_.Uniform(1.5, 1.9));
    if (!h) return std::nullopt;
    return Standing(foot, factor * *h, rng_.Uniform(0.2, 0.42));
  }

  // The height in pixels of a person `height_m` tall standing at the point that pixel sees on
  // patch (on a wall: the point itself, the person as flat against it).
  std::optional<double> PersonHeightPx(const Vector2d& pixel, int patch, double height_m) const {
    const std::optional<Vector3d> local = scene_.IntersectPatch(camera_, pixel, patch);
    if (!local) return std::nullopt;
    const Vector3d foot = *local + scene_.origin_map();
    const auto bottom = ProjectMap(camera_, foot);
    const auto top = ProjectMap(camera_, foot + Vector3d(0, 0, height_m));
    if (!bottom || !top || !(bottom->y() > top->y())) return std::nullopt;
    return bottom->y() - top->y();
  }

  static Box Standing(const Vector2d& foot, double h, double aspect) {
    const double half_w = 0.5 * aspect * h;
    return {foot.x() - half_w, foot.y() - h, foot.x() + half_w, foot.y()};
  }

  const PhotoScene& scene_;
  const SynthCamera& camera_;
  const Photo& photo_;
  const std::vector<PedestrianView>& views_;
  const DetectorOptions& options_;
  Rng rng_;
  std::vector<SimulatedDetection> out_;
};

// ---- The files.

void MakeDirectory(const std::filesystem::path& dir) {
  std::error_code error;
  std::filesystem::create_directories(dir, error);
  if (error) Fail("cannot create {}: {}", dir.string(), error.message());
}

nlohmann::json BoxJson(const Box& box) { return {box[0], box[1], box[2], box[3]}; }

nlohmann::json TruthImageJson(const SynthCamera& camera, const std::vector<PedestrianView>& views) {
  nlohmann::json boxes = nlohmann::json::array(), ids = nlohmann::json::array(),
                 occluded = nlohmann::json::array(), truncated = nlohmann::json::array(),
                 fraction = nlohmann::json::array(), ignored = nlohmann::json::array(),
                 ignored_ids = nlohmann::json::array();
  for (const PedestrianView& view : views) {
    if (view.ignored) {
      ignored.push_back(BoxJson(view.box));
      ignored_ids.push_back(view.pedestrian_id);
      continue;
    }
    boxes.push_back(BoxJson(view.box));
    ids.push_back(view.pedestrian_id);
    occluded.push_back(view.occluded);
    truncated.push_back(view.truncated);
    fraction.push_back(
        Round(static_cast<double>(view.visible_samples) / std::max(view.unoccluded_samples, 1), 4));
  }
  return {{"image", camera.name},
          {"width", camera.intrinsics.width_px},
          {"height", camera.intrinsics.height_px},
          {"boxes", boxes},
          {"pedestrians", ids},
          {"occluded", occluded},
          {"truncated", truncated},
          {"visible_fraction", fraction},
          {"ignored", ignored},
          {"ignored_pedestrians", ignored_ids}};
}

nlohmann::json PedestrianJson(const SynthScene& scene, const Pedestrian& p) {
  auto rgb = [](const Vector3d& c) {
    return nlohmann::json{Round(c.x(), 4), Round(c.y(), 4), Round(c.z(), 4)};
  };
  const MapPolygon& ground = scene.Polygon(p.ground_polygon_id);
  return {{"id", p.id},
          {"foot_map", {p.foot_map.x(), p.foot_map.y(), p.foot_map.z()}},
          {"height_m", p.height_m},
          {"heading_deg", p.heading_rad * 180.0 / kPi},
          {"ground_polygon_id", p.ground_polygon_id},
          {"ground_label", ground.label},
          {"ground_class", ground.class_name},
          {"test_camera", scene.test_cameras[p.test_camera_index].name},
          {"shirt_rgb", rgb(p.shirt_rgb)},
          {"trousers_rgb", rgb(p.trousers_rgb)},
          {"skin_rgb", rgb(p.skin_rgb)},
          {"hair_rgb", rgb(p.hair_rgb)}};
}

std::string RecognitionReadme(const RecognitionOptions& o, const RecognitionStats& stats,
                              size_t photos) {
  const DetectorOptions& d = o.detector;
  return fmt::format(
      "# Recognition data (issue 16)\n\n"
      "Pedestrians rendered into the test photos (`../test_photos/images/`) and the exact truth "
      "about them. The pedestrians are not part of the map (`../map.geojson`) nor of the SfM "
      "model: they are figures (two legs, a torso, two arms, a neck, a head; {}-{} m tall, random "
      "clothing colours) that only the test photos show. Everything here is exact; nothing was "
      "measured.\n\n"
      "- {} photos, {} pedestrians ({} per test camera placed in its view, {}-{} m away, on "
      "walkable ground: pavement or plants, the whole {} m footprint on one surface at one "
      "height), {} truth boxes, {} ignored.\n"
      "- {} simulated detections, {} of them on pedestrians.\n\n"
      "## Files\n\n"
      "- `truth.json`: `{{\"images\": [{{\"image\": \"test_0001.jpg\", \"width\", \"height\", "
      "\"boxes\": [[x0, y0, x1, y1], ...], \"pedestrians\": [id, ...], \"occluded\": [...], "
      "\"truncated\": [...], \"visible_fraction\": [...], \"ignored\": [[x0, y0, x1, y1], ...], "
      "\"ignored_pedestrians\": [...]}}, ...]}}`. Pixels, x right, y down, the image's top-left "
      "corner at (0, 0). A box is the tight box of the renderer's rays (supersample {} x {} per "
      "pixel) that hit the pedestrian: x0 = min sample column / {}, x1 = (max sample column + 1) "
      "/ {}, likewise y. `truncated`: the figure's projected box leaves the image; `occluded`: "
      "fewer than {} of the rays that would see the figure alone (within the image) see it; "
      "`visible_fraction` that share. `ignored` (as PASCAL's difficult): visible boxes lower "
      "than {} px or less than {} visible; no detection is simulated on them, an evaluation "
      "should neither reward nor punish one.\n"
      "- `labels/<stem>.png` and `labels/<stem>.npy`: the exact label of every pixel of each "
      "test photo (uint8, H x W; ids of core/labels.h: 0 unknown, 1 building, 2 plants, 3 "
      "pavement, 4 water, 5 sky; legend in `labels.json`). A pixel any of whose rays sees a "
      "pedestrian is 0 (unknown: ignore it); else it is the label most of its rays see (on a "
      "tie, the first in row-major order). Rays below the horizon that miss the site are 0.\n"
      "- `detections.json`: a simulated detector's output, `{{\"images\": [{{\"image\": "
      "\"test_0001.jpg\", \"detections\": [{{\"box\": [x0, y0, x1, y1], \"score\": s, "
      "\"component\": c}}, ...]}}, ...]}}`, by descending score. `component` is the box's "
      "aspect (width / height): 0 below 0.25, 1 below 0.38, 2 else.\n"
      "- `detections_truth.json`: the same images and order, per detection `{{\"kind\": ...}}` "
      "(and `\"pedestrian\": id` for true ones): what each simulated box is.\n"
      "- `pedestrians.json`: every pedestrian: foot point (map frame), height, heading, the "
      "ground polygon it stands on, the test camera it was placed for, its colours.\n\n"
      "## The simulated detector (seed {})\n\n"
      "- pedestrians: each truth box detected with probability {}, every edge moved by a "
      "Gaussian of sigma {} times the box's width (x) or height (y), clipped to the image;\n"
      "- false boxes per photo: {} person-shaped on facades (the foot on a wall, the height a "
      "1.5-1.9 m person has at the wall's depth), {} in the sky (the foot on sky), {} too large "
      "({}-{} times a person's height at their foot's depth) and {} too small ({}-{} times) "
      "standing on walkable ground, and {} plausible ones on walkable ground (0.9-1.1 times; "
      "these no context can tell from a pedestrian); each overlaps no pedestrian (IoU < 0.2), "
      "is inside the image and at least {} px tall;\n"
      "- scores: logistic(N(mean, {})) with mean {} for pedestrians and {} for false boxes, "
      "rounded to 1e-4; boxes rounded to 0.01 px.\n\n"
      "Photometric jitter of the test photos: {} (each photo's exposure times exp(U(-j, j)), each "
      "colour channel times exp(U(-j / 2, j / 2)), sensor noise of sigma 10 j grey levels; labels "
      "and boxes unchanged).\n\n"
      "The test photos are posed by their camera files: `geolift image add "
      "../test_photos/ground_truth/<stem>.json` (source manual).\n",
      o.pedestrians.min_height_m, o.pedestrians.max_height_m, photos, stats.pedestrians,
      o.pedestrians.per_test_camera, o.pedestrians.min_distance_m, o.pedestrians.max_distance_m,
      o.pedestrians.footprint_radius_m, stats.boxes, stats.ignored, stats.detections,
      stats.true_detections, o.photo.supersample, o.photo.supersample, o.photo.supersample,
      o.photo.supersample, o.truth.occluded_below_fraction, o.truth.min_box_height_px,
      o.truth.min_visible_fraction, d.seed, d.recall, d.jitter, d.wall, d.sky, d.too_large,
      d.too_large_min, d.too_large_max, d.too_small, d.too_small_min, d.too_small_max, d.ground,
      d.min_box_height_px, d.logit_sigma, d.true_logit_mean, d.false_logit_mean, o.photo_jitter);
}

}  // namespace

bool IsWalkableLabel(std::string_view label) { return label == "pavement" || label == "plants"; }

void PedestrianOptions::Check() const {
  if (per_test_camera < 0 || per_test_camera > 1000)
    FailUsage("pedestrians per test photo must be 0..1000, not {}", per_test_camera);
  if (!(min_height_m >= 0.5 && min_height_m <= max_height_m && max_height_m <= 3.0))
    FailUsage("pedestrian heights must satisfy 0.5 <= min <= max <= 3 m, not {} and {}",
              min_height_m, max_height_m);
  if (!(min_distance_m >= 1.0 && min_distance_m < max_distance_m && max_distance_m <= 500.0))
    FailUsage("pedestrian distances must satisfy 1 <= min < max <= 500 m, not {} and {}",
              min_distance_m, max_distance_m);
  if (!(min_spacing_m >= 0.0 && footprint_radius_m >= 0.0 && footprint_radius_m <= 5.0))
    FailUsage("pedestrian spacing and footprint radius must be >= 0 (radius <= 5 m)");
  if (max_attempts < 1 || max_attempts > 1000000)
    FailUsage("pedestrian placement attempts must be 1..1000000, not {}", max_attempts);
}

std::vector<Pedestrian> PlacePedestrians(const SynthScene& scene,
                                         const PedestrianOptions& options) {
  options.Check();
  std::vector<Pedestrian> out;
  Placer placer(scene, options, out);
  for (size_t i = 0; i < scene.test_cameras.size(); ++i) placer.PlaceFor(static_cast<int>(i));
  return out;
}

Figure PedestrianFigure(const Pedestrian& p) {
  const double h = p.height_m;
  auto all = [](const Vector3d& rgb) { return [rgb](int) { return rgb; }; };
  Figure figure;
  figure.texture_seed = TextureHash(p.id, 0, 0x70656473U);
  for (double side : {-1.0, 1.0}) {  // legs
    figure.parts.push_back(Prism(p, BoxRing(side * 0.055 * h, 0.0, 0.04 * h, 0.05 * h), 0.0,
                                 0.47 * h, 1.0, 1.0, all(p.trousers_rgb), p.trousers_rgb,
                                 p.trousers_rgb));
  }
  figure.parts.push_back(Prism(p, OctagonRing(0.11 * h, 0.065 * h), 0.45 * h, 0.80 * h, 1.0, 0.92,
                               all(p.shirt_rgb), p.shirt_rgb, p.shirt_rgb));
  for (double side : {-1.0, 1.0}) {  // arms
    figure.parts.push_back(Prism(p, BoxRing(side * 0.137 * h, 0.0, 0.025 * h, 0.035 * h), 0.44 * h,
                                 0.79 * h, 1.0, 1.0, all(p.shirt_rgb), p.skin_rgb, p.shirt_rgb));
  }
  figure.parts.push_back(Prism(p, OctagonRing(0.03 * h, 0.03 * h), 0.79 * h, 0.86 * h, 1.0, 1.0,
                               all(p.skin_rgb), p.skin_rgb, p.skin_rgb));
  const auto head = OctagonRing(0.06 * h, 0.065 * h);
  figure.parts.push_back(
      Prism(p, head, 0.84 * h, 0.92 * h, 0.75, 1.0, all(p.skin_rgb), p.skin_rgb, p.skin_rgb));
  // The upper head: the face (the three sides looking forward) skin, the rest hair.
  auto face_or_hair = [&](int k) {
    const double mid = -(2.0 * kPi * (k + 0.5) / 8.0 + kPi / 8.0);
    return std::sin(mid) > 0.5 ? p.skin_rgb : p.hair_rgb;
  };
  figure.parts.push_back(
      Prism(p, head, 0.92 * h, 1.0 * h, 1.0, 0.7, face_or_hair, p.skin_rgb, p.hair_rgb));
  return figure;
}

}  // namespace geolift::synth

namespace geolift::synth {

void TruthOptions::Check() const {
  if (!(min_box_height_px >= 1.0 && min_box_height_px <= 10000.0))
    FailUsage("the minimum truth box height must be 1..10000 px, not {}", min_box_height_px);
  if (!(min_visible_fraction > 0.0 && min_visible_fraction <= 1.0))
    FailUsage("the minimum visible fraction must be in (0, 1], not {}", min_visible_fraction);
  if (!(occluded_below_fraction > 0.0 && occluded_below_fraction <= 1.0))
    FailUsage("the occlusion threshold must be in (0, 1], not {}", occluded_below_fraction);
}

std::vector<PedestrianView> ViewPedestrians(const PhotoScene& scene, const SynthCamera& camera,
                                            const Photo& photo,
                                            const std::vector<Pedestrian>& pedestrians,
                                            const TruthOptions& options) {
  options.Check();
  if (pedestrians.size() != scene.figures().size())
    Fail("{} pedestrians for a scene of {} figures", pedestrians.size(), scene.figures().size());
  const int ss = photo.supersample, sw = photo.SampleWidth(), sh = photo.SampleHeight();
  const double width = photo.image.cols, height = photo.image.rows;
  const std::vector<SampleBox> seen = FigureSampleBoxes(scene, photo);
  const query::PixelRays rays(ToCamera(camera.intrinsics, ss));
  std::vector<PedestrianView> views;
  for (size_t f = 0; f < seen.size(); ++f) {
    const SampleBox& b = seen[f];
    if (b.count == 0) continue;
    PedestrianView& view = views.emplace_back();
    view.pedestrian_id = pedestrians[f].id;
    view.box = {static_cast<double>(b.u0) / ss, static_cast<double>(b.v0) / ss,
                static_cast<double>(b.u1 + 1) / ss, static_cast<double>(b.v1 + 1) / ss};
    view.visible_samples = b.count;
    const std::optional<Box> full = ProjectedBox(camera, scene.figures()[f]);
    view.full_box = full.value_or(Box{0.0, 0.0, width, height});
    view.truncated =
        !full || (*full)[0] < 0.0 || (*full)[1] < 0.0 || (*full)[2] > width || (*full)[3] > height;
    const Box range = {view.full_box[0] * ss, view.full_box[1] * ss, view.full_box[2] * ss,
                       view.full_box[3] * ss};
    // At least the visible samples: float rays at the figure's very edge may go either way.
    view.unoccluded_samples =
        std::max(b.count, UnoccludedSamples(camera, rays, scene.figures()[f], range, sw, sh));
    view.occluded = b.count < options.occluded_below_fraction * view.unoccluded_samples;
    view.ignored = view.box[3] - view.box[1] < options.min_box_height_px ||
                   b.count < options.min_visible_fraction * view.unoccluded_samples;
  }
  return views;
}

cv::Mat PixelLabels(const PhotoScene& scene, const Photo& photo) {
  const int ss = photo.supersample, sw = photo.SampleWidth();
  cv::Mat labels(photo.image.rows, photo.image.cols, CV_8UC1);
  std::vector<uint8_t> samples(static_cast<size_t>(ss) * ss);
  for (int v = 0; v < labels.rows; ++v) {
    for (int u = 0; u < labels.cols; ++u) {
      bool figure = false;
      std::array<int, 256> counts{};
      for (int dv = 0, k = 0; dv < ss; ++dv) {
        for (int du = 0; du < ss; ++du, ++k) {
          const size_t i = static_cast<size_t>(v * ss + dv) * sw + (u * ss + du);
          const int32_t patch = photo.patch_ids[i];
          figure |= patch >= 0 && scene.patches()[patch].kind == PatchKind::kFigure;
          samples[k] = photo.sample_labels[i];
          ++counts[samples[k]];
        }
      }
      uint8_t best = samples[0];
      for (uint8_t label : samples) {
        if (counts[label] > counts[best]) best = label;
      }
      labels.at<uint8_t>(v, u) = figure ? static_cast<uint8_t>(kUnknownLabelId) : best;
    }
  }
  return labels;
}

std::string_view DetectionKindName(DetectionKind kind) {
  switch (kind) {
    case DetectionKind::kPedestrian:
      return "pedestrian";
    case DetectionKind::kWall:
      return "wall";
    case DetectionKind::kSky:
      return "sky";
    case DetectionKind::kTooLarge:
      return "too_large";
    case DetectionKind::kTooSmall:
      return "too_small";
    case DetectionKind::kGround:
      return "ground";
  }
  return "?";
}

void DetectorOptions::Check() const {
  if (!(recall >= 0.0 && recall <= 1.0)) FailUsage("detector recall must be 0..1, not {}", recall);
  if (!(jitter >= 0.0 && jitter <= 0.5))
    FailUsage("detector jitter must be 0..0.5, not {}", jitter);
  if (!(logit_sigma > 0.0 && logit_sigma <= 10.0) || !std::isfinite(true_logit_mean) ||
      !std::isfinite(false_logit_mean))
    FailUsage("detector score distributions need finite means and a sigma in (0, 10]");
  for (int count : {wall, sky, too_large, too_small, ground}) {
    if (count < 0 || count > 1000)
      FailUsage("false boxes per photo must be 0..1000, not {}", count);
  }
  if (!(min_box_height_px >= 1.0 && min_box_height_px <= 10000.0))
    FailUsage("the detector's minimum box height must be 1..10000 px, not {}", min_box_height_px);
  if (!(too_large_min > 1.0 && too_large_min <= too_large_max && too_large_max <= 20.0) ||
      !(too_small_min > 0.0 && too_small_min <= too_small_max && too_small_max < 1.0))
    FailUsage(
        "wrong-size factors must satisfy 1 < large min <= max <= 20, 0 < small min <= max < 1");
}

int AspectComponent(const std::array<double, 4>& box) {
  const double aspect = (box[2] - box[0]) / std::max(box[3] - box[1], 1e-9);
  return aspect < 0.25 ? 0 : aspect < 0.38 ? 1 : 2;
}

double BoxIou(const std::array<double, 4>& a, const std::array<double, 4>& b) {
  const double w = std::min(a[2], b[2]) - std::max(a[0], b[0]);
  const double h = std::min(a[3], b[3]) - std::max(a[1], b[1]);
  if (w <= 0.0 || h <= 0.0) return 0.0;
  const double inter = w * h;
  return inter / ((a[2] - a[0]) * (a[3] - a[1]) + (b[2] - b[0]) * (b[3] - b[1]) - inter);
}

std::vector<SimulatedDetection> SimulateDetections(const PhotoScene& scene,
                                                   const SynthCamera& camera, const Photo& photo,
                                                   const std::vector<PedestrianView>& views,
                                                   const DetectorOptions& options) {
  options.Check();
  return DetectorRun(scene, camera, photo, views, options).Run();
}

void JitterPhoto(cv::Mat& image, double jitter, uint64_t seed) {
  if (jitter <= 0.0) return;
  Rng rng(seed);
  const double gain = std::exp(rng.Uniform(-jitter, jitter));
  std::array<double, 3> channel{};
  for (double& c : channel) c = gain * std::exp(rng.Uniform(-0.5 * jitter, 0.5 * jitter));
  const double sigma = 10.0 * jitter;
  const int n = image.channels();
  for (int v = 0; v < image.rows; ++v) {
    uint8_t* row = image.ptr<uint8_t>(v);
    for (int i = 0; i < image.cols * n; ++i) {
      const double value = row[i] * channel[i % n] + sigma * rng.Normal();
      row[i] = static_cast<uint8_t>(std::clamp(std::lround(value), 0L, 255L));
    }
  }
}

void RecognitionOptions::Check() const {
  if (!(photo_jitter >= 0.0 && photo_jitter <= 1.0))
    FailUsage("photo jitter must be 0..1, not {}", photo_jitter);
  pedestrians.Check();
  truth.Check();
  detector.Check();
  photo.Check();
  if (jpeg_quality < 1 || jpeg_quality > 100)
    FailUsage("JPEG quality must be 1..100, not {}", jpeg_quality);
}

RecognitionStats WriteRecognitionData(const SynthScene& scene, const std::filesystem::path& out_dir,
                                      const RecognitionOptions& options) {
  options.Check();
  const std::vector<Pedestrian> pedestrians = PlacePedestrians(scene, options.pedestrians);
  std::vector<Figure> figures;
  for (const Pedestrian& p : pedestrians) figures.push_back(PedestrianFigure(p));
  const PhotoScene photo_scene(scene, std::move(figures));
  const std::filesystem::path images = out_dir / "test_photos" / "images";
  const std::filesystem::path dir = out_dir / "recognition";
  MakeDirectory(images);
  MakeDirectory(dir / "labels");
  RecognitionStats stats;
  stats.pedestrians = static_cast<int>(pedestrians.size());
  nlohmann::json truth = nlohmann::json::array(), detections = nlohmann::json::array(),
                 kinds = nlohmann::json::array();
  for (const SynthCamera& camera : scene.test_cameras) {
    Photo photo = photo_scene.Render(camera, options.photo);
    JitterPhoto(
        photo.image, options.photo_jitter,
        options.detector.seed * 0x9e3779b97f4a7c15ULL ^ static_cast<uint64_t>(camera.image_id));
    const std::vector<uchar> jpeg = EncodeJpeg(photo.image, options.jpeg_quality);
    WriteTextFileAtomically(images / camera.name, std::string(jpeg.begin(), jpeg.end()));
    const std::vector<PedestrianView> views =
        ViewPedestrians(photo_scene, camera, photo, pedestrians, options.truth);
    for (const PedestrianView& view : views) ++(view.ignored ? stats.ignored : stats.boxes);
    truth.push_back(TruthImageJson(camera, views));

    const cv::Mat labels = PixelLabels(photo_scene, photo);
    const std::string stem = std::filesystem::path(camera.name).stem().string();
    if (!cv::imwrite((dir / "labels" / (stem + ".png")).string(), labels))
      Fail("cannot write {}", (dir / "labels" / (stem + ".png")).string());
    const std::vector<uint8_t> label_bytes(labels.datastart, labels.dataend);
    WriteNpy(dir / "labels" / (stem + ".npy"), label_bytes,
             {static_cast<size_t>(labels.rows), static_cast<size_t>(labels.cols)});

    nlohmann::json boxes = nlohmann::json::array(), box_kinds = nlohmann::json::array();
    for (const SimulatedDetection& d :
         SimulateDetections(photo_scene, camera, photo, views, options.detector)) {
      boxes.push_back({{"box", BoxJson(d.box)}, {"score", d.score}, {"component", d.component}});
      nlohmann::json kind = {{"kind", DetectionKindName(d.kind)}};
      if (d.kind == DetectionKind::kPedestrian) {
        kind["pedestrian"] = d.pedestrian_id;
        ++stats.true_detections;
      }
      box_kinds.push_back(kind);
      ++stats.detections;
    }
    detections.push_back({{"image", camera.name}, {"detections", boxes}});
    kinds.push_back({{"image", camera.name}, {"detections", box_kinds}});
  }
  nlohmann::json people = nlohmann::json::array();
  for (const Pedestrian& p : pedestrians) people.push_back(PedestrianJson(scene, p));
  WriteTextFileAtomically(dir / "truth.json", nlohmann::json{{"images", truth}}.dump() + "\n");
  WriteTextFileAtomically(dir / "detections.json",
                          nlohmann::json{{"images", detections}}.dump() + "\n");
  WriteTextFileAtomically(dir / "detections_truth.json",
                          nlohmann::json{{"images", kinds}}.dump() + "\n");
  WriteTextFileAtomically(dir / "pedestrians.json",
                          nlohmann::json{{"pedestrians", people}}.dump(1) + "\n");
  WriteTextFileAtomically(dir / "labels.json", TruthLegendJson());
  WriteTextFileAtomically(dir / "README.md",
                          RecognitionReadme(options, stats, scene.test_cameras.size()));
  return stats;
}

}  // namespace geolift::synth
