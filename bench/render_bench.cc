// geolift-bench-render: ray-casting speed on a lifted model from the database (issue 5).
//
//   geolift-bench-render frames URL [--cameras DIR] [--width 1920 --height 1080 --focal 1350]
//                        [--trials 7] [--replicas 16,256] [--json FILE]
//     (a) the baseline every user writes first: a single-threaded loop calling rtcIntersect1 per
//         pixel, against its own Embree device and scene (default build flags) made from the same
//         triangles in the local frame, computing depth, range, normal, label and feature id;
//     (b) query::RayScene::Render with RayApi::kSingle (parallel over tiles), kPacket16 and
//         kStream, at 1 and 2 threads (tbb::global_control), all outputs computed, none written;
//     (c) the model replicated on a grid (x16, x256; copies offset by the model's extent, cameras
//         in the original copy): BVH build seconds and per-frame stream time, ratio to x1.
//     Variants run interleaved (trial 1 of each, then trial 2 of each, ...); per-frame medians.
//
//   geolift-bench-render cameras URL --out DIR [--count 500] [--seed 1] [--cameras DIR] ...
//     Writes COUNT posed 1080p camera files: jittered copies of the street cameras (position along
//     and across the view, height, heading, pitch), each kept only when the camera stands in the
//     open (no surface within 1 m around it, ground below it).
#include <embree3/rtcore.h>
#include <fmt/format.h>
#include <sys/resource.h>
#include <tbb/global_control.h>

#include <CLI/CLI.hpp>
#include <Eigen/Geometry>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <limits>
#include <map>
#include <memory>
#include <nlohmann/json.hpp>
#include <random>
#include <string>
#include <vector>

#include "core/camera_file.h"
#include "core/error.h"
#include "core/labels.h"
#include "query/raycaster.h"
#include "query/scene_db.h"
#include "sql/connection.h"

namespace fs = std::filesystem;
using namespace geolift;

namespace {

double Now() {
  return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count();
}

// CPU seconds of the whole process (every thread), user + system.
double CpuNow() {
  rusage u{};
  getrusage(RUSAGE_SELF, &u);
  return u.ru_utime.tv_sec + u.ru_stime.tv_sec + 1e-6 * (u.ru_utime.tv_usec + u.ru_stime.tv_usec);
}

double Median(std::vector<double> v) {
  if (v.empty()) return std::numeric_limits<double>::quiet_NaN();
  std::sort(v.begin(), v.end());
  const size_t n = v.size();
  return n % 2 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]);
}

// The street cameras of DIR rescaled to width x height with the given focal length (principal
// point at the centre), poses unchanged.
std::vector<PosedCamera> LoadCameras(const fs::path& dir, int width, int height, double focal) {
  std::vector<fs::path> files;
  for (const auto& e : fs::directory_iterator(dir))
    if (e.path().extension() == ".json") files.push_back(e.path());
  std::sort(files.begin(), files.end());
  if (files.empty()) Fail("{}: no camera files (*.json)", dir.string());
  std::vector<PosedCamera> out;
  for (const auto& f : files) {
    PosedCamera c = ReadCameraFile(f);
    c.camera.model = CameraModel::kPinhole;
    c.camera.width = width;
    c.camera.height = height;
    c.camera.params = {focal, focal, width / 2.0, height / 2.0};
    out.push_back(c);
  }
  return out;
}

// ---- (a) the baseline: what a user writes first -------------------------------------------------

// A plain Embree scene of the triangles (local frame, floats, default build flags) and a
// single-threaded rtcIntersect1 loop over the pixels.
class BaselineCaster {
 public:
  explicit BaselineCaster(const query::SceneTriangles& tris)
      : labels_(tris.label_ids), features_(tris.feature_ids) {
    device_ = rtcNewDevice(nullptr);
    if (!device_) Fail("Embree: cannot create a device");
    scene_ = rtcNewScene(device_);
    RTCGeometry g = rtcNewGeometry(device_, RTC_GEOMETRY_TYPE_TRIANGLE);
    auto* v =
        static_cast<float*>(rtcSetNewGeometryBuffer(g, RTC_BUFFER_TYPE_VERTEX, 0, RTC_FORMAT_FLOAT3,
                                                    3 * sizeof(float), tris.vertices_local.size()));
    auto* idx = static_cast<uint32_t*>(rtcSetNewGeometryBuffer(
        g, RTC_BUFFER_TYPE_INDEX, 0, RTC_FORMAT_UINT3, 3 * sizeof(uint32_t), tris.Triangles()));
    for (size_t i = 0; i < tris.vertices_local.size(); ++i)
      for (int k = 0; k < 3; ++k) v[3 * i + k] = static_cast<float>(tris.vertices_local[i][k]);
    for (size_t i = 0; i < tris.Triangles(); ++i)
      for (int k = 0; k < 3; ++k) idx[3 * i + k] = tris.triangles[i][k];
    rtcCommitGeometry(g);
    rtcAttachGeometry(scene_, g);
    rtcReleaseGeometry(g);
    const double t0 = Now();
    rtcCommitScene(scene_);
    build_seconds_ = Now() - t0;
    if (rtcGetDeviceError(device_) != RTC_ERROR_NONE) Fail("Embree: building the scene failed");
  }
  ~BaselineCaster() {
    rtcReleaseScene(scene_);
    rtcReleaseDevice(device_);
  }
  BaselineCaster(const BaselineCaster&) = delete;
  BaselineCaster& operator=(const BaselineCaster&) = delete;
  double build_seconds() const { return build_seconds_; }

  // One frame: every output of ContextMaps, one ray at a time.
  int64_t Render(const Camera& camera, const Rigid3d& cam_from_local, query::ContextMaps& maps,
                 uint8_t sky, uint8_t unknown) const {
    const int w = camera.width, h = camera.height;
    maps.Allocate(w, h);
    const Eigen::Matrix3f local_from_cam =
        cam_from_local.rotation.conjugate().toRotationMatrix().cast<float>();
    const Eigen::Vector3f origin = cam_from_local.Origin().cast<float>();
    const Eigen::Vector3f axis = local_from_cam.col(2);
    const float fx = static_cast<float>(camera.FocalX()), fy = static_cast<float>(camera.FocalY());
    const float cx = static_cast<float>(camera.PrincipalPoint().x());
    const float cy = static_cast<float>(camera.PrincipalPoint().y());
    RTCIntersectContext context;
    rtcInitIntersectContext(&context);
    int64_t hits = 0;
    for (int v = 0; v < h; ++v) {
      for (int u = 0; u < w; ++u) {
        const Eigen::Vector3f d =
            (local_from_cam * Eigen::Vector3f((u + 0.5f - cx) / fx, (v + 0.5f - cy) / fy, 1.0f))
                .normalized();
        RTCRayHit rh;
        rh.ray.org_x = origin.x();
        rh.ray.org_y = origin.y();
        rh.ray.org_z = origin.z();
        rh.ray.dir_x = d.x();
        rh.ray.dir_y = d.y();
        rh.ray.dir_z = d.z();
        rh.ray.tnear = 0;
        rh.ray.tfar = std::numeric_limits<float>::infinity();
        rh.ray.time = 0;
        rh.ray.mask = 0xFFFFFFFF;
        rh.ray.id = 0;
        rh.ray.flags = 0;
        rh.hit.geomID = RTC_INVALID_GEOMETRY_ID;
        rh.hit.primID = RTC_INVALID_GEOMETRY_ID;
        rtcIntersect1(scene_, &context, &rh);
        const size_t i = static_cast<size_t>(v) * w + u;
        if (rh.hit.geomID == RTC_INVALID_GEOMETRY_ID) {
          maps.labels[i] = d.z() > 0 ? sky : unknown;
          continue;
        }
        ++hits;
        maps.range_m[i] = rh.ray.tfar;
        maps.depth_m[i] = rh.ray.tfar * d.dot(axis);
        Eigen::Vector3f n = Eigen::Vector3f(rh.hit.Ng_x, rh.hit.Ng_y, rh.hit.Ng_z).normalized();
        if (n.dot(d) > 0) n = -n;
        maps.normals_map[3 * i] = n.x();
        maps.normals_map[3 * i + 1] = n.y();
        maps.normals_map[3 * i + 2] = n.z();
        maps.labels[i] = labels_[rh.hit.primID];
        maps.feature_ids[i] = features_[rh.hit.primID];
      }
    }
    return hits;
  }

 private:
  RTCDevice device_ = nullptr;
  RTCScene scene_ = nullptr;
  std::vector<uint8_t> labels_;
  std::vector<int64_t> features_;
  double build_seconds_ = 0;
};

// ---- (c) the model replicated on a grid ---------------------------------------------------------

// n x n copies of `tris` (n*n = copies), offset by the model's extent plus a street's width; the
// original sits at grid cell (n/2 - 1, n/2 - 1) or (0, 0) for n = 1, so the cameras see copies on
// every side.
query::SceneTriangles Replicate(const query::SceneTriangles& tris, int copies) {
  const int n = static_cast<int>(std::lround(std::sqrt(copies)));
  if (n * n != copies) Fail("--replicas: {} is not a square number", copies);
  Eigen::Vector3d lo = Eigen::Vector3d::Constant(std::numeric_limits<double>::infinity());
  Eigen::Vector3d hi = -lo;
  for (const auto& v : tris.vertices_local) lo = lo.cwiseMin(v), hi = hi.cwiseMax(v);
  const double dx = hi.x() - lo.x() + 20.0, dy = hi.y() - lo.y() + 20.0;
  const int centre = n == 1 ? 0 : n / 2 - 1;
  query::SceneTriangles out;
  out.vertices_local.reserve(tris.vertices_local.size() * copies);
  out.triangles.reserve(tris.Triangles() * copies);
  out.feature_ids.reserve(tris.Triangles() * copies);
  out.label_ids.reserve(tris.Triangles() * copies);
  for (int gy = 0; gy < n; ++gy) {
    for (int gx = 0; gx < n; ++gx) {
      const Eigen::Vector3d shift((gx - centre) * dx, (gy - centre) * dy, 0);
      const auto base = static_cast<uint32_t>(out.vertices_local.size());
      for (const auto& v : tris.vertices_local) out.vertices_local.push_back(v + shift);
      for (const auto& t : tris.triangles)
        out.triangles.push_back({t[0] + base, t[1] + base, t[2] + base});
      out.feature_ids.insert(out.feature_ids.end(), tris.feature_ids.begin(),
                             tris.feature_ids.end());
      out.label_ids.insert(out.label_ids.end(), tris.label_ids.begin(), tris.label_ids.end());
    }
  }
  return out;
}

// ---- agreement of two renders -------------------------------------------------------------------

struct Agreement {
  double label_equal = 0;     // fraction of pixels with the same label
  double depth_rel_p99 = 0;   // 99th percentile of |d1 - d2| / d2 where both hit
  double normal_dot_p01 = 1;  // 1st percentile of n1 . n2 where both hit
};

Agreement Compare(const query::ContextMaps& a, const query::ContextMaps& b) {
  Agreement out;
  const size_t n = a.Pixels();
  size_t same = 0;
  std::vector<double> rel, dots;
  for (size_t i = 0; i < n; ++i) {
    same += a.labels[i] == b.labels[i];
    if (std::isfinite(a.depth_m[i]) && std::isfinite(b.depth_m[i])) {
      rel.push_back(std::abs(a.depth_m[i] - b.depth_m[i]) / b.depth_m[i]);
      dots.push_back(a.normals_map[3 * i] * b.normals_map[3 * i] +
                     a.normals_map[3 * i + 1] * b.normals_map[3 * i + 1] +
                     a.normals_map[3 * i + 2] * b.normals_map[3 * i + 2]);
    }
  }
  out.label_equal = n ? static_cast<double>(same) / n : 1;
  if (!rel.empty()) {
    std::sort(rel.begin(), rel.end());
    std::sort(dots.begin(), dots.end());
    out.depth_rel_p99 = rel[static_cast<size_t>(0.99 * (rel.size() - 1))];
    out.normal_dot_p01 = dots[static_cast<size_t>(0.01 * (dots.size() - 1))];
  }
  return out;
}

// ---- frames -------------------------------------------------------------------------------------

struct FramesOptions {
  std::string url;
  std::string cameras_dir;
  int width = 1920, height = 1080;
  double focal = 1350;
  int trials = 7;
  std::string replicas = "16,256";
  int tile_px = 0;    // 0: RenderOptions' default
  std::string tiles;  // extra stream variants with these tile sizes (tuning)
  std::string json_path;
  bool skip_baseline = false;
  bool skip_check = false;
  bool per_output = false;
  std::string only;  // run only the variants whose key contains this
};

struct Variant {
  std::string key, what;
  int threads;
  std::function<void(size_t camera)> run;
  std::vector<double> seconds;      // one per frame
  std::vector<double> cpu_seconds;  // CPU time of the process per frame (all threads)
};

int RunFrames(const FramesOptions& o) {
  sql::Connection conn = sql::Connection::Open(o.url);
  const query::LoadedScene loaded = query::LoadScene(conn, {});
  const query::LabelLegend legend = query::LoadLabelLegend(conn);
  const std::vector<PosedCamera> cameras = LoadCameras(o.cameras_dir, o.width, o.height, o.focal);
  const size_t tris = loaded.triangles.Triangles();
  std::cerr << fmt::format(
      "scene: {} meshes, {} triangles, {} vertices (loaded in {:.2f} s); {} "
      "cameras at {} x {}, f = {} px\n",
      loaded.meshes, tris, loaded.triangles.vertices_local.size(), loaded.load_seconds,
      cameras.size(), o.width, o.height, o.focal);

  const query::PixelRays rays(cameras[0].camera);
  std::vector<Rigid3d> poses;
  for (const auto& c : cameras)
    poses.push_back(query::CamFromLocal(c.cam_from_map, loaded.origin_map));
  const uint8_t sky = static_cast<uint8_t>(legend.sky_id);
  const uint8_t unknown = static_cast<uint8_t>(legend.unknown_id);

  double t0 = Now();
  const BaselineCaster baseline(loaded.triangles);
  const double baseline_build = Now() - t0;
  const query::RayScene scene(loaded.triangles);
  std::cerr << fmt::format("BVH: geolift {:.3f} s (high quality), baseline {:.3f} s (default)\n",
                           scene.BuildSeconds(), baseline_build);

  query::RenderOptions base;
  base.sky_label = sky;
  base.unknown_label = unknown;
  if (o.tile_px > 0) base.tile_px = o.tile_px;
  // The maps every all-outputs variant renders into (reused frame after frame, as a batch does);
  // variants with other output sets have their own.
  query::ContextMaps maps, reference;

  // Agreement of the baseline with geolift's stream render (same rays, same triangles).
  nlohmann::json agreement = nlohmann::json::array();
  for (size_t c = 0; c < cameras.size() && !o.skip_check; ++c) {
    baseline.Render(cameras[c].camera, poses[c], reference, sky, unknown);
    const query::RenderStats st = scene.Render(rays, poses[c], maps, base);
    const Agreement a = Compare(maps, reference);
    agreement.push_back({{"camera", cameras[c].name},
                         {"hit_fraction", static_cast<double>(st.hits) / st.rays},
                         {"label_equal", a.label_equal},
                         {"depth_rel_p99", a.depth_rel_p99},
                         {"normal_dot_p01", a.normal_dot_p01}});
    std::cerr << fmt::format(
        "  {}: {:.1f}% of the rays hit; vs baseline: labels equal {:.4f}%, depth rel. diff p99 "
        "{:.2e}, normal dot p1 {:.6f}\n",
        cameras[c].name, 100.0 * st.hits / st.rays, 100 * a.label_equal, a.depth_rel_p99,
        a.normal_dot_p01);
  }

  std::vector<Variant> variants;
  if (!o.skip_baseline) {
    variants.push_back(
        {"baseline_rtcIntersect1",
         "plain rtcIntersect1 loop (the bench's own)",
         1,
         [&](size_t c) { baseline.Render(cameras[c].camera, poses[c], maps, sky, unknown); },
         {},
         {}});
  }
  const std::pair<query::RayApi, const char*> apis[] = {{query::RayApi::kSingle, "single"},
                                                        {query::RayApi::kPacket16, "packet16"},
                                                        {query::RayApi::kStream, "stream"}};
  for (int threads : {1, 2}) {
    for (const auto& [api, name] : apis) {
      query::RenderOptions r = base;
      r.api = api;
      variants.push_back({fmt::format("{}_{}t", name, threads),
                          fmt::format("RayScene::Render {}", name),
                          threads,
                          [&, r](size_t c) { scene.Render(rays, poses[c], maps, r); },
                          {},
                          {}});
    }
  }
  {
    std::stringstream in(o.tiles);
    std::string item;
    while (std::getline(in, item, ',')) {
      if (item.empty()) continue;
      for (int threads : {1, 2}) {
        query::RenderOptions r = base;
        r.tile_px = std::stoi(item);
        variants.push_back({fmt::format("tile{}_{}t", r.tile_px, threads),
                            fmt::format("RayScene::Render stream, tile {}", r.tile_px),
                            threads,
                            [&, r](size_t c) { scene.Render(rays, poses[c], maps, r); },
                            {},
                            {}});
      }
    }
  }
  {  // a new ContextMaps for every frame (allocated and zeroed by the render): what reuse saves
    query::RenderOptions r = base;
    variants.push_back({"stream_new_maps_2t",
                        "RayScene::Render stream, new maps every frame",
                        2,
                        [&, r](size_t c) {
                          query::ContextMaps fresh;
                          scene.Render(rays, poses[c], fresh, r);
                        },
                        {},
                        {}});
  }
  if (o.per_output) {  // what each output costs: the stream API, 1 thread, one map at a time
    const char* names[] = {"depth", "range", "normals", "labels", "feature_ids", "none"};
    for (int which = 0; which < 6; ++which) {
      query::RenderOptions r = base;
      r.depth = which == 0;
      r.range = which == 1;
      r.normals = which == 2;
      r.labels = which == 3;
      r.feature_ids = which == 4;
      variants.push_back({fmt::format("only_{}_1t", names[which]),
                          fmt::format("RayScene::Render stream, only {}", names[which]),
                          1,
                          [&, r, own = std::make_shared<query::ContextMaps>()](size_t c) {
                            scene.Render(rays, poses[c], *own, r);  // maps of this set only
                          },
                          {},
                          {}});
    }
  }
  // Embree alone: the stream API with no output at all (hits only), for the scaling reference.
  query::RenderOptions bare = base;
  bare.depth = bare.range = bare.normals = bare.labels = bare.feature_ids = false;
  variants.push_back({"stream_no_outputs_2t",
                      "RayScene::Render stream, no outputs",
                      2,
                      [&, own = std::make_shared<query::ContextMaps>()](size_t c) {
                        scene.Render(rays, poses[c], *own, bare);
                      },
                      {},
                      {}});

  if (!o.only.empty()) {
    std::erase_if(variants,
                  [&](const Variant& v) { return v.key.find(o.only) == std::string::npos; });
    if (variants.empty()) Fail("--only {}: no such variant", o.only);
  }
  auto run_interleaved = [&](std::vector<Variant>& vs, int trials) {
    for (int trial = -1; trial < trials; ++trial) {  // trial -1: warm-up, not recorded
      for (auto& variant : vs) {
        tbb::global_control limit(tbb::global_control::max_allowed_parallelism,
                                  static_cast<size_t>(variant.threads));
        for (size_t c = 0; c < cameras.size(); ++c) {
          const double start = Now(), cpu_start = CpuNow();
          variant.run(c);
          const double s = Now() - start, cpu = CpuNow() - cpu_start;
          if (trial >= 0) variant.seconds.push_back(s), variant.cpu_seconds.push_back(cpu);
        }
      }
      if (trial >= 0) std::cerr << fmt::format("  trial {} of {} done\n", trial + 1, trials);
    }
  };
  std::cerr << fmt::format("frames: {} variants x {} cameras x {} trials, interleaved\n",
                           variants.size(), cameras.size(), o.trials);
  run_interleaved(variants, o.trials);

  const double pixels = static_cast<double>(o.width) * o.height;
  const double baseline_ms = variants[0].key.starts_with("baseline")
                                 ? 1e3 * Median(variants[0].seconds)
                                 : std::numeric_limits<double>::quiet_NaN();
  nlohmann::json out;
  out["scene"] = {{"meshes", loaded.meshes},
                  {"triangles", tris},
                  {"vertices", loaded.triangles.vertices_local.size()},
                  {"bvh_build_s", scene.BuildSeconds()},
                  {"baseline_bvh_build_s", baseline_build}};
  out["frame"] = {{"width", o.width},
                  {"height", o.height},
                  {"focal_px", o.focal},
                  {"cameras", cameras.size()},
                  {"trials", o.trials}};
  out["agreement_with_baseline"] = agreement;
  out["variants"] = nlohmann::json::array();
  std::cout << fmt::format("\n{} x {} frames, {} triangles, median of {} frames per row\n", o.width,
                           o.height, tris, cameras.size() * o.trials);
  std::cout << "| variant | threads | ms/frame | min ms | CPU ms/frame | Mrays/s | vs baseline |\n"
               "|---|---|---|---|---|---|---|\n";
  for (const auto& v : variants) {
    const double ms = 1e3 * Median(v.seconds);
    const double min_ms = 1e3 * *std::min_element(v.seconds.begin(), v.seconds.end());
    const double cpu_ms = 1e3 * Median(v.cpu_seconds);
    const double mrays = pixels / (ms * 1e-3) / 1e6;
    // Speed-ups only for the variants that compute every output, as the baseline does.
    const bool all_outputs = !v.key.starts_with("only_") && !v.key.starts_with("stream_no") &&
                             std::isfinite(baseline_ms);
    std::cout << fmt::format("| {} | {} | {:.1f} | {:.1f} | {:.1f} | {:.1f} | {} |\n", v.what,
                             v.threads, ms, min_ms, cpu_ms, mrays,
                             all_outputs ? fmt::format("{:.2f}x", baseline_ms / ms) : "-");
    out["variants"].push_back({{"key", v.key},
                               {"what", v.what},
                               {"threads", v.threads},
                               {"ms_per_frame_median", ms},
                               {"ms_per_frame_min", min_ms},
                               {"cpu_ms_per_frame_median", cpu_ms},
                               {"mrays_per_s", mrays},
                               {"speedup_vs_baseline", baseline_ms / ms},
                               {"frames_ms", v.seconds}});
  }

  // (c) scaling with the model's size.
  std::vector<int> copies = {1};
  {
    std::stringstream in(o.replicas);
    std::string item;
    while (std::getline(in, item, ','))
      if (!item.empty() && std::stoi(item) > 1) copies.push_back(std::stoi(item));
  }
  if (copies.size() > 1) {
    struct Scaled {
      int copies;
      size_t triangles;
      double build_s;
      std::unique_ptr<query::RayScene> scene;
    };
    std::vector<Scaled> scaled;
    for (int n : copies) {
      if (n == 1) {
        scaled.push_back({1, tris, scene.BuildSeconds(), nullptr});
        continue;
      }
      const query::SceneTriangles big = Replicate(loaded.triangles, n);
      {
        tbb::global_control limit(tbb::global_control::max_allowed_parallelism, 2);
        auto s = std::make_unique<query::RayScene>(big);
        scaled.push_back({n, big.Triangles(), s->BuildSeconds(), std::move(s)});
      }
      std::cerr << fmt::format("  x{}: {} triangles, BVH built in {:.2f} s\n", n, big.Triangles(),
                               scaled.back().build_s);
    }
    std::vector<Variant> sv;
    for (const auto& s : scaled) {
      const query::RayScene* p = s.scene ? s.scene.get() : &scene;
      query::RenderOptions r = base;
      sv.push_back({fmt::format("stream_x{}", s.copies),
                    "stream, all outputs",
                    2,
                    [&, p, r](size_t c) { p->Render(rays, poses[c], maps, r); },
                    {},
                    {}});
      sv.push_back({fmt::format("stream_bare_x{}", s.copies),
                    "stream, no outputs",
                    2,
                    [&, p, own = std::make_shared<query::ContextMaps>()](size_t c) {
                      p->Render(rays, poses[c], *own, bare);
                    },
                    {},
                    {}});
    }
    std::cerr << "scaling: interleaved\n";
    run_interleaved(sv, o.trials);
    const double ms1 = 1e3 * Median(sv[0].seconds), bare1 = 1e3 * Median(sv[1].seconds);
    std::cout << fmt::format(
        "\nThe model replicated (2 threads, stream API, median of {} frames per row)\n",
        cameras.size() * o.trials);
    std::cout << "| copies | triangles | BVH build s | ms/frame all outputs | ratio to x1 | CPU ms "
                 "| ms/frame no outputs | ratio to x1 |\n|---|---|---|---|---|---|---|---|\n";
    out["scaling"] = nlohmann::json::array();
    for (size_t i = 0; i < scaled.size(); ++i) {
      const double ms = 1e3 * Median(sv[2 * i].seconds),
                   bare_ms = 1e3 * Median(sv[2 * i + 1].seconds);
      const double cpu_ms = 1e3 * Median(sv[2 * i].cpu_seconds);
      std::cout << fmt::format(
          "| x{} | {} | {:.2f} | {:.1f} | {:.2f}x | {:.1f} | {:.1f} | {:.2f}x |\n",
          scaled[i].copies, scaled[i].triangles, scaled[i].build_s, ms, ms / ms1, cpu_ms, bare_ms,
          bare_ms / bare1);
      out["scaling"].push_back({{"copies", scaled[i].copies},
                                {"triangles", scaled[i].triangles},
                                {"bvh_build_s", scaled[i].build_s},
                                {"ms_per_frame", ms},
                                {"cpu_ms_per_frame", cpu_ms},
                                {"ratio_to_x1", ms / ms1},
                                {"ms_per_frame_no_outputs", bare_ms},
                                {"ratio_no_outputs_to_x1", bare_ms / bare1}});
    }
  }
  if (!o.json_path.empty()) {
    std::ofstream f(o.json_path);
    f << out.dump(2) << "\n";
    if (!f) Fail("{}: cannot be written", o.json_path);
  }
  return 0;
}

// ---- cameras: jittered street cameras for a batch
// ------------------------------------------------

struct CamerasOptions {
  std::string url;
  std::string cameras_dir;
  std::string out;
  int count = 500;
  unsigned seed = 1;
  int width = 1920, height = 1080;
  double focal = 1350;
};

int RunCameras(const CamerasOptions& o) {
  sql::Connection conn = sql::Connection::Open(o.url);
  const query::LoadedScene loaded = query::LoadScene(conn, {});
  const std::vector<PosedCamera> streets = LoadCameras(o.cameras_dir, o.width, o.height, o.focal);
  const query::LabelLegend legend = query::LoadLabelLegend(conn);
  int building_id = -1;
  for (const auto& [id, name] : legend.names)
    if (name == "building") building_id = id;
  const query::RayScene scene(loaded.triangles);
  fs::create_directories(o.out);
  std::mt19937 rng(o.seed);
  std::uniform_real_distribution<double> along(-6, 6), across(-1, 1), up(-0.3, 0.5),
      heading(-25, 25), pitch(-5, 5);
  // A tiny probe camera around the candidate: 64 x 8 rays all around, and a look straight down.
  Camera probe;
  probe.model = CameraModel::kPinhole;
  probe.width = 32;
  probe.height = 32;
  probe.params = {16, 16, 16, 16};  // 90 degrees
  const query::PixelRays probe_rays(probe);
  query::RenderOptions ro;
  ro.range = ro.normals = ro.feature_ids = false;
  int written = 0, rejected = 0;
  while (written < o.count) {
    const PosedCamera& src = streets[written % streets.size()];
    const Eigen::Matrix3d map_from_cam = src.cam_from_map.rotation.conjugate().toRotationMatrix();
    const Eigen::Vector3d centre = src.cam_from_map.Origin();
    Eigen::Vector3d fwd = map_from_cam.col(2);
    fwd.z() = 0;
    fwd.normalize();
    const Eigen::Vector3d side(fwd.y(), -fwd.x(), 0);
    const Eigen::Vector3d c =
        centre + along(rng) * fwd + across(rng) * side + up(rng) * Eigen::Vector3d::UnitZ();
    const Eigen::Matrix3d turn =
        (Eigen::AngleAxisd(heading(rng) * M_PI / 180, Eigen::Vector3d::UnitZ()) *
         Eigen::AngleAxisd(pitch(rng) * M_PI / 180, map_from_cam.col(0)))
            .toRotationMatrix();
    const Eigen::Matrix3d r = (turn * map_from_cam).transpose();  // cam_from_map
    // In the open: four horizontal probes see nothing nearer than 1 m, and the look down sees
    // ground (not a roof) within 3 m.
    bool open = true;
    for (int k = 0; k < 5 && open; ++k) {
      Eigen::Matrix3d look;  // map_from_probe: z the viewing direction
      if (k < 4) {
        const Eigen::Vector3d z = Eigen::AngleAxisd(k * M_PI / 2, Eigen::Vector3d::UnitZ()) * fwd;
        look.col(2) = z;
        look.col(0) = z.cross(Eigen::Vector3d::UnitZ()).normalized();
        look.col(1) = look.col(2).cross(look.col(0));
      } else {
        look.col(2) = -Eigen::Vector3d::UnitZ();
        look.col(0) = fwd.cross(look.col(2)).normalized();
        look.col(1) = look.col(2).cross(look.col(0));
      }
      Rigid3d probe_from_map;
      probe_from_map.rotation = Eigen::Quaterniond(Eigen::Matrix3d(look.transpose()));
      probe_from_map.translation = -(look.transpose() * c);
      query::ContextMaps m;
      scene.Render(probe_rays, query::CamFromLocal(probe_from_map, loaded.origin_map), m, ro);
      float nearest = std::numeric_limits<float>::infinity();
      size_t building = 0, hits = 0;
      for (size_t i = 0; i < m.Pixels(); ++i) {
        if (std::isfinite(m.depth_m[i])) {
          nearest = std::min(nearest, m.depth_m[i]);
          ++hits;
          building += m.labels[i] == building_id;
        }
      }
      if (k < 4)
        open = nearest > 1.0f;
      else
        open = hits == m.Pixels() && nearest < 3.0f && building == 0;
    }
    if (!open) {
      if (++rejected > 100 * o.count) Fail("cannot place cameras: every candidate is enclosed");
      continue;
    }
    PosedCamera cam = src;
    cam.name = fmt::format("batch_{:04d}_{}", written, fs::path(src.name).stem().string());
    cam.cam_from_map.rotation = Eigen::Quaterniond(r).normalized();
    cam.cam_from_map.translation = -(r * c);
    const fs::path file = fs::path(o.out) / (cam.name + ".json");
    std::ofstream f(file);
    f << CameraToJson(cam).dump(2) << "\n";
    if (!f) Fail("{}: cannot be written", file.string());
    ++written;
  }
  std::cerr << fmt::format("wrote {} camera files into {} ({} candidates rejected)\n", written,
                           o.out, rejected);
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app("geolift-bench-render: ray-casting speed on a lifted model (issue 5)");
  app.require_subcommand(1);
  const std::string default_cameras = std::string(GEOLIFT_SOURCE_DIR) + "/examples/delft/cameras";
  FramesOptions f;
  f.cameras_dir = default_cameras;
  CLI::App* frames =
      app.add_subcommand("frames", "Per-frame times: baseline, APIs, threads, scale");
  frames->add_option("URL", f.url, "Database URL (geolift db url)")->required();
  frames->add_option("--cameras", f.cameras_dir, "Folder of camera files")->capture_default_str();
  frames->add_option("--width", f.width)->capture_default_str();
  frames->add_option("--height", f.height)->capture_default_str();
  frames->add_option("--focal", f.focal, "Focal length, px")->capture_default_str();
  frames->add_option("--trials", f.trials)->capture_default_str();
  frames
      ->add_option("--replicas", f.replicas,
                   "Copies of the model, comma-separated squares (empty: none)")
      ->capture_default_str();
  frames->add_option("--tile", f.tile_px, "Tile size (0: the renderer's default)");
  frames->add_option("--tiles", f.tiles, "Extra stream variants with these tile sizes (tuning)");
  frames->add_option("--json", f.json_path, "Also write the results as JSON");
  frames->add_option("--only", f.only, "Only the variants whose key contains this (profiling)");
  frames->add_flag("--per-output", f.per_output, "Also time each output map alone (1 thread)");
  frames->add_flag("--skip-check", f.skip_check, "Leave out the agreement check with the baseline");
  frames->add_flag("--skip-baseline", f.skip_baseline, "Leave the (slow) baseline out");
  CamerasOptions c;
  c.cameras_dir = default_cameras;
  CLI::App* cams = app.add_subcommand("cameras", "Write jittered 1080p street cameras");
  cams->add_option("URL", c.url, "Database URL")->required();
  cams->add_option("--out", c.out, "Output folder")->required();
  cams->add_option("--count", c.count)->capture_default_str();
  cams->add_option("--seed", c.seed)->capture_default_str();
  cams->add_option("--cameras", c.cameras_dir)->capture_default_str();
  cams->add_option("--width", c.width)->capture_default_str();
  cams->add_option("--height", c.height)->capture_default_str();
  cams->add_option("--focal", c.focal)->capture_default_str();
  CLI11_PARSE(app, argc, argv);
  try {
    if (frames->parsed()) return RunFrames(f);
    return RunCameras(c);
  } catch (const std::exception& e) {
    std::cerr << "error: " << e.what() << "\n";
    return 1;
  }
}
