// The lifted model as the server ray-casts it: the BVH of every mesh, built once and kept in
// memory. A thread watches for a new lift (a new lift run) and builds the new BVH beside the old
// one; requests in flight keep the snapshot they started with (shared ownership) and the next
// ones get the new one, so a lift that lands drops no request.
#pragma once

#include <Eigen/Core>
#include <atomic>
#include <condition_variable>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <thread>

#include "query/raycaster.h"
#include "query/scene_db.h"

namespace geolift::serve {

class ConnectionPool;

struct SceneSnapshot {
  int64_t lift_run_id = 0;
  std::string crs;
  Eigen::Vector3d origin_map = Eigen::Vector3d::Zero();
  int64_t meshes = 0;
  size_t triangles = 0;
  double load_seconds = 0;
  double build_seconds = 0;
  query::LabelLegend legend;
  query::RayScene rays;

  SceneSnapshot(const query::LoadedScene& scene, int64_t run_id, query::LabelLegend labels);
};

class SceneCache {
 public:
  // Loads the current model now (when there is one) and then polls for a new lift every `poll_s`
  // seconds (0: never).
  SceneCache(ConnectionPool& pool, double poll_s);
  ~SceneCache();
  SceneCache(const SceneCache&) = delete;
  SceneCache& operator=(const SceneCache&) = delete;

  // The model to render against; throws HttpError 503 while nothing has been lifted.
  std::shared_ptr<const SceneSnapshot> Current() const;
  // The same, or null while nothing has been lifted.
  std::shared_ptr<const SceneSnapshot> CurrentOrNull() const;
  // Rebuilds when the database holds a newer lift run than the snapshot; true when it did.
  bool Refresh();
  // How many BVHs were built since the server started.
  int64_t Builds() const { return builds_; }

 private:
  void Watch();

  ConnectionPool& pool_;
  double poll_s_;
  mutable std::mutex mutex_;  // guards current_
  std::shared_ptr<const SceneSnapshot> current_;
  std::mutex refresh_mutex_;  // one rebuild at a time
  std::atomic<int64_t> builds_{0};
  std::mutex stop_mutex_;
  std::condition_variable stop_cv_;
  bool stop_ = false;
  std::thread watcher_;
};

}  // namespace geolift::serve
