#include "query/context_batch.h"

#include <tbb/parallel_for.h>

#include <atomic>
#include <chrono>
#include <map>
#include <memory>
#include <mutex>
#include <set>

#include "core/error.h"

namespace fs = std::filesystem;

namespace geolift::query {

void ContextBatchOptions::Check() const {
  if (out_dir.empty()) FailUsage("give an output folder (--out DIR)");
  write.Check();
  render.Check();
}

std::string SafeFolderName(const std::string& name) {
  std::string out;
  for (char c : name) {
    const bool ok = (c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') || (c >= '0' && c <= '9') ||
                    c == '.' || c == '-' || c == '_';
    out += ok ? c : '_';
  }
  if (out.empty() || out == "." || out == "..") out = "_" + out;
  return out;
}

namespace {

// True when every entry of `dir` is a file geolift's context writes.
bool OnlyContextFiles(const fs::path& dir) {
  static const std::set<std::string> kNames = {
      "depth.npy",       "range.npy",   "normals.npy",       "labels.npy",
      "feature_ids.npy", "labels.json", "depth.tif",         "range.tif",
      "normals.tif",     "labels.tif",  "feature_ids.tif",   "context.npz",
      "labels.png",      "depth.png",   "contact_sheet.png", "context.json"};
  std::error_code ec;
  for (const auto& entry : fs::directory_iterator(dir, ec)) {
    const std::string name = entry.path().filename().string();
    if (!entry.is_regular_file() || (!kNames.count(name) && name.find(".tmp") == std::string::npos))
      return false;
  }
  return !ec;
}

// Replaces `final_dir` by the finished `partial` folder. An existing final folder is removed only
// when it holds nothing but geolift's context files.
void MoveIntoPlace(const fs::path& partial, const fs::path& final_dir) {
  std::error_code ec;
  if (fs::exists(final_dir)) {
    if (!fs::is_directory(final_dir) || !OnlyContextFiles(final_dir))
      Fail("{} exists and holds files that are not geolift's context; not replacing it",
           final_dir.string());
    fs::remove_all(final_dir, ec);
    if (ec) Fail("cannot remove the old {}: {}", final_dir.string(), ec.message());
  }
  fs::rename(partial, final_dir, ec);
  if (ec) Fail("cannot rename {} to {}: {}", partial.string(), final_dir.string(), ec.message());
}

std::string IntrinsicsKey(const Camera& c) {
  std::string key = fmt::format("{}:{}x{}", CameraModelName(c.model), c.width, c.height);
  for (double p : c.params) key += fmt::format(":{}", p);
  return key;
}

}  // namespace

ContextBatchReport RenderContextBatch(
    const RayScene& scene, const Eigen::Vector3d& origin_map, const LabelLegend& legend,
    const std::vector<ContextJob>& jobs, const ContextBatchOptions& options,
    const std::function<void(const ContextJob&, bool skipped)>& on_image) {
  options.Check();
  const auto start = std::chrono::steady_clock::now();
  std::error_code ec;
  fs::create_directories(options.out_dir, ec);
  if (!fs::is_directory(options.out_dir))
    Fail("cannot create the output folder {}: {}", options.out_dir.string(), ec.message());

  ContextBatchReport report;
  report.images = static_cast<int>(jobs.size());
  // Which images to render, and their pixel rays (once per set of intrinsics).
  std::vector<size_t> todo;
  std::map<std::string, std::shared_ptr<const PixelRays>> rays_by_intrinsics;
  std::vector<std::shared_ptr<const PixelRays>> rays(jobs.size());
  for (size_t i = 0; i < jobs.size(); ++i) {
    const fs::path final_dir = options.out_dir / jobs[i].folder;
    if (!options.force && ContextComplete(final_dir)) {
      ++report.skipped;
      if (on_image) on_image(jobs[i], true);
      continue;
    }
    jobs[i].camera.camera.Check();
    auto& r = rays_by_intrinsics[IntrinsicsKey(jobs[i].camera.camera)];
    if (!r) r = std::make_shared<const PixelRays>(jobs[i].camera.camera);
    rays[i] = r;
    todo.push_back(i);
  }

  std::mutex mutex;
  std::atomic<int64_t> total_rays{0}, total_hits{0};
  double render_s = 0, write_s = 0;
  tbb::parallel_for(size_t{0}, todo.size(), [&](size_t k) {
    const ContextJob& job = jobs[todo[k]];
    const fs::path final_dir = options.out_dir / job.folder;
    const fs::path partial = options.out_dir / (job.folder + ".partial");
    std::error_code e;
    fs::remove_all(partial, e);  // left by an interrupted run
    ContextMaps maps;
    const Rigid3d cam_from_local = CamFromLocal(job.camera.cam_from_map, origin_map);
    const RenderStats stats = scene.Render(*rays[todo[k]], cam_from_local, maps, options.render);
    nlohmann::json context = job.extra;
    context["name"] = job.name;
    context["camera"] = CameraToJson(job.camera);
    context["scene"] = {{"triangles", scene.Triangles()},
                        {"origin_map", {origin_map.x(), origin_map.y(), origin_map.z()}}};
    context["rays"] = stats.rays;
    context["hits"] = stats.hits;
    context["timings_s"] = {{"render", stats.seconds}, {"bvh_build", scene.BuildSeconds()}};
    context["conventions"] = {
        {"pixel", "pixel (u, v) is the ray through the image point (u + 0.5, v + 0.5)"},
        {"depth", "z-depth along the optical axis, metres; NaN where nothing is hit"},
        {"range", "distance along the ray, metres; NaN where nothing is hit"},
        {"normals", "unit, map frame (east, north, up), facing the camera; 0 where nothing is hit"},
        {"feature_ids", "geolift.features id; -1 where nothing is hit"}};
    const double written =
        WriteContextFiles(partial, maps, legend, context, options.write, job.name);
    {
      std::lock_guard<std::mutex> lock(mutex);
      MoveIntoPlace(partial, final_dir);
      render_s += stats.seconds;
      write_s += written;
      ++report.rendered;
      if (on_image) on_image(job, false);
    }
    total_rays += stats.rays;
    total_hits += stats.hits;
  });
  report.rays = total_rays;
  report.hits = total_hits;
  report.render_seconds = render_s;
  report.write_seconds = write_s;
  report.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  return report;
}

}  // namespace geolift::query
