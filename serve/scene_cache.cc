#include "serve/scene_cache.h"

#include <spdlog/spdlog.h>

#include <chrono>

#include "serve/http_error.h"
#include "serve/pool.h"

namespace geolift::serve {

SceneSnapshot::SceneSnapshot(const query::LoadedScene& scene, int64_t run_id,
                             query::LabelLegend labels)
    : lift_run_id(run_id),
      crs(scene.crs),
      origin_map(scene.origin_map),
      meshes(scene.meshes),
      triangles(scene.triangles.Triangles()),
      load_seconds(scene.load_seconds),
      legend(std::move(labels)),
      rays(scene.triangles) {
  build_seconds = rays.BuildSeconds();
}

SceneCache::SceneCache(ConnectionPool& pool, double poll_s) : pool_(pool), poll_s_(poll_s) {
  Refresh();
  if (poll_s_ > 0) watcher_ = std::thread([this] { Watch(); });
}

SceneCache::~SceneCache() {
  {
    std::lock_guard lock(stop_mutex_);
    stop_ = true;
  }
  stop_cv_.notify_all();
  if (watcher_.joinable()) watcher_.join();
}

std::shared_ptr<const SceneSnapshot> SceneCache::CurrentOrNull() const {
  std::lock_guard lock(mutex_);
  return current_;
}

std::shared_ptr<const SceneSnapshot> SceneCache::Current() const {
  auto snapshot = CurrentOrNull();
  if (!snapshot) {
    FailUnavailable("nothing has been lifted yet: run geolift lift, and the server picks it up");
  }
  return snapshot;
}

bool SceneCache::Refresh() {
  std::lock_guard refreshing(refresh_mutex_);
  auto conn = pool_.Acquire();
  const auto latest = conn->Exec("SELECT max(id) FROM lift_runs").OptInt(0, 0);
  const auto now = CurrentOrNull();
  if (!latest || (now && now->lift_run_id == *latest)) return false;
  query::LoadedScene scene = [&] {
    sql::Transaction tx(*conn);  // one snapshot of the meshes, even while a lift commits
    query::LoadedScene s = query::LoadScene(*conn, {});
    tx.Commit();
    return s;
  }();
  auto snapshot =
      std::make_shared<const SceneSnapshot>(scene, *latest, query::LoadLabelLegend(*conn));
  spdlog::info("model of lift run {}: {} meshes, {} triangles (load {:.2f} s, BVH {:.2f} s)",
               *latest, snapshot->meshes, snapshot->triangles, snapshot->load_seconds,
               snapshot->build_seconds);
  {
    std::lock_guard lock(mutex_);
    current_ = std::move(snapshot);
  }
  ++builds_;
  return true;
}

void SceneCache::Watch() {
  const auto period = std::chrono::duration<double>(poll_s_);
  std::unique_lock lock(stop_mutex_);
  while (!stop_cv_.wait_for(lock, period, [&] { return stop_; })) {
    lock.unlock();
    try {
      Refresh();
    } catch (const std::exception& e) {
      spdlog::warn("cannot check for a new lift: {}", e.what());
    }
    lock.lock();
  }
}

}  // namespace geolift::serve
