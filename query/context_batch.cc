#include "query/context_batch.h"

#include <fcntl.h>
#include <tbb/parallel_pipeline.h>
#include <tbb/task_arena.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <cerrno>
#include <chrono>
#include <cstring>
#include <map>
#include <memory>
#include <mutex>
#include <new>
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
      "depth.npy",       "range.npy",        "normals.npy",       "labels.npy",
      "feature_ids.npy", "labels.json",      "depth.tif",         "range.tif",
      "normals.tif",     "labels.tif",       "feature_ids.tif",   "context.npz",
      "labels.png",      "depth.png",        "contact_sheet.png", "context.json",
      "depth_mm.png",    "seg_features.npy", "seg_features.json"};
  std::error_code ec;
  for (const auto& entry : fs::directory_iterator(dir, ec)) {
    const std::string name = entry.path().filename().string();
    if (!entry.is_regular_file() || (!kNames.count(name) && name.find(".tmp") == std::string::npos))
      return false;
  }
  return !ec;
}

// Makes everything written under `dir` durable: one syncfs of its file system.
void SyncFileSystem(const fs::path& dir) {
  const int fd = ::open(dir.c_str(), O_RDONLY | O_DIRECTORY | O_CLOEXEC);
  if (fd < 0) Fail("cannot open {} to sync it: {}", dir.string(), std::strerror(errno));
  const int rc = ::syncfs(fd);
  const int error = errno;
  ::close(fd);
  if (rc != 0) Fail("writing {} to disk failed (syncfs: {})", dir.string(), std::strerror(error));
}

std::string IntrinsicsKey(const Camera& c) {
  std::string key = fmt::format("{}:{}x{}", CameraModelName(c.model), c.width, c.height);
  for (double p : c.params) key += fmt::format(":{}", p);
  return key;
}

// The pixel rays of `camera` (shared between cameras of the same intrinsics), or null with
// `reason` set when the camera is unusable or its rays do not fit in memory.
std::shared_ptr<const PixelRays> RaysFor(
    const Camera& camera, std::map<std::string, std::shared_ptr<const PixelRays>>& by_intrinsics,
    std::string& reason) {
  try {
    camera.Check();
    auto& r = by_intrinsics[IntrinsicsKey(camera)];
    if (!r) r = std::make_shared<const PixelRays>(camera);
    return r;
  } catch (const std::bad_alloc&) {
    reason = fmt::format("not enough memory for the rays of a {} x {} image", camera.width,
                         camera.height);
  } catch (const Error& e) {
    reason = e.what();
  }
  return nullptr;
}

}  // namespace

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
    std::string reason;
    rays[i] = RaysFor(jobs[i].camera.camera, rays_by_intrinsics, reason);
    if (!rays[i]) {
      report.failed.push_back({jobs[i].name, reason});
      if (on_image) on_image(jobs[i], false);
      continue;
    }
    todo.push_back(i);
  }

  // A pipeline over the images: take the next, render it (in parallel over its tiles), write it
  // (in parallel with the rendering of the next ones). At most `tokens` images are in flight,
  // each in a ContextMaps of the pool, reused from image to image (no allocation, no page faults
  // and no clearing per image: the renderer writes every pixel of the maps it is asked for).
  const size_t tokens =
      2 * static_cast<size_t>(std::max(1, tbb::this_task_arena::max_concurrency()));
  struct InFlight {
    size_t job = 0;
    ContextMaps maps;
    RenderStats stats;
    std::string error;  // why the image could not be rendered; empty when it was
  };
  std::mutex pool_mutex;
  std::vector<std::unique_ptr<InFlight>> slots;  // owns every slot until the batch ends
  std::vector<InFlight*> free_slots;
  auto acquire = [&]() {
    std::lock_guard<std::mutex> lock(pool_mutex);
    if (free_slots.empty()) return slots.emplace_back(std::make_unique<InFlight>()).get();
    InFlight* slot = free_slots.back();
    free_slots.pop_back();
    return slot;
  };
  auto release = [&](InFlight* slot) {
    std::lock_guard<std::mutex> lock(pool_mutex);
    free_slots.push_back(slot);
  };
  // Files are not fsynced one by one (that would make every image wait for the disk): each
  // folder is complete and renamed into place when its files are written, and the whole output
  // file system is synced once at the end. A crash of the process loses only the images in
  // flight (their .partial folders are redone); after a power loss, a folder whose files had not
  // reached the disk fails ContextComplete's size check and is redone by the next run.
  ContextWriteOptions write = options.write;
  write.sync_files = false;

  std::mutex mutex;
  std::map<size_t, ContextFailure> failed_at;  // by job index, for a report in job order
  std::atomic<int64_t> total_rays{0}, total_hits{0};
  double render_s = 0, write_s = 0;
  size_t next = 0;
  tbb::parallel_pipeline(
      tokens,
      tbb::make_filter<void, InFlight*>(tbb::filter_mode::serial_in_order,
                                        [&](tbb::flow_control& control) -> InFlight* {
                                          if (next >= todo.size()) {
                                            control.stop();
                                            return nullptr;
                                          }
                                          InFlight* slot = acquire();
                                          slot->job = todo[next++];
                                          return slot;
                                        }) &
          tbb::make_filter<InFlight*, InFlight*>(
              tbb::filter_mode::parallel,
              [&](InFlight* slot) {
                const ContextJob& job = jobs[slot->job];
                const Rigid3d cam_from_local = CamFromLocal(job.camera.cam_from_map, origin_map);
                slot->error.clear();
                try {
                  slot->stats =
                      scene.Render(*rays[slot->job], cam_from_local, slot->maps, options.render);
                } catch (const std::bad_alloc&) {
                  slot->maps = ContextMaps();  // give the memory back for the next images
                  slot->error = "not enough memory for its maps";
                } catch (const Error& e) {
                  slot->error = e.what();
                }
                return slot;
              }) &
          tbb::make_filter<InFlight*, void>(tbb::filter_mode::parallel, [&](InFlight* slot) {
            const ContextJob& job = jobs[slot->job];
            if (!slot->error.empty()) {
              const std::string reason = slot->error;
              const size_t index = slot->job;
              release(slot);
              std::lock_guard<std::mutex> lock(mutex);
              failed_at.emplace(index, ContextFailure{job.name, reason});
              if (on_image) on_image(job, false);
              return;
            }
            const RenderStats stats = slot->stats;
            const fs::path final_dir = options.out_dir / job.folder;
            const fs::path partial = options.out_dir / (job.folder + ".partial");
            std::error_code e;
            fs::remove_all(partial, e);  // left by an interrupted run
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
                {"normals",
                 "unit, map frame (east, north, up), facing the camera; 0 where nothing is hit"},
                {"feature_ids", "geolift.features id; -1 where nothing is hit"}};
            if (options.on_maps) options.on_maps(job, slot->maps);
            const double written = WriteContextFiles(partial, slot->maps, legend, context, write,
                                                     job.name, &job.camera.camera);
            release(slot);  // (not reached on an error: the pipeline stops)
            std::lock_guard<std::mutex> lock(mutex);
            MoveIntoPlace(partial, final_dir);
            render_s += stats.seconds;
            write_s += written;
            ++report.rendered;
            if (on_image) on_image(job, false);
            total_rays += stats.rays;
            total_hits += stats.hits;
          }));
  if (!todo.empty()) SyncFileSystem(options.out_dir);
  for (auto& [index, failure] : failed_at) report.failed.push_back(std::move(failure));
  report.rays = total_rays;
  report.hits = total_hits;
  report.render_seconds = render_s;
  report.write_seconds = write_s;
  report.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  return report;
}

}  // namespace geolift::query
