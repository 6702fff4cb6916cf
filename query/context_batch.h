// Context for many posed images against one scene: the BVH is built once, pixel rays are made once
// per set of intrinsics, images are rendered and written in a pipeline (TBB: the next images are
// rendered while the last ones are written), each into DIR/NAME/ through a DIR/NAME.partial folder
// renamed when complete, so an interrupted batch resumes where it stopped and never leaves a
// half-written folder under its final name.
//
// Durability: the files of a batch are not fsynced one by one; the output file system is synced
// once when the batch is done, so a batch that returns is on disk. If the process dies, the
// images in flight are redone by the next run (their .partial folders); if the machine loses
// power, a folder renamed into place whose files had not reached the disk yet is caught by
// ContextComplete (context.json records every file's size) and redone too.
#pragma once

#include <filesystem>
#include <functional>
#include <string>
#include <vector>

#include "core/camera_file.h"
#include "query/context_output.h"
#include "query/raycaster.h"
#include "query/scene_db.h"

namespace geolift::query {

struct ContextJob {
  std::string folder;                               // DIR/folder/
  std::string name;                                 // shown in titles and context.json
  PosedCamera camera;                               // cam_from_map in CRS coordinates
  nlohmann::json extra = nlohmann::json::object();  // merged into context.json (source, ids, ...)
};

struct ContextBatchOptions {
  std::filesystem::path out_dir;
  bool force = false;  // re-render images whose folder is complete
  ContextWriteOptions write;
  RenderOptions render;  // which maps: from write.outputs unless set by the caller
  // Called with each image's maps once rendered, before they are written (from any thread, several
  // at once): e.g. what the image sees (query/visibility.h).
  std::function<void(const ContextJob&, const ContextMaps&)> on_maps;

  void Check() const;
};

// An image the batch could not render (an unusable camera, not enough memory): the others go on.
struct ContextFailure {
  std::string name;
  std::string reason;
};

struct ContextBatchReport {
  int images = 0;
  int rendered = 0;
  int skipped = 0;                     // already complete
  std::vector<ContextFailure> failed;  // in job order
  double seconds = 0;
  double render_seconds = 0;  // summed over images
  double write_seconds = 0;
  int64_t rays = 0;
  int64_t hits = 0;
};

// Folder names for images: the image name with '/' and other unsafe characters replaced, prefixed
// by its source when two images share a name.
std::string SafeFolderName(const std::string& name);

// Replaces `final_dir` by the finished folder `partial` (a rename on the same file system). An
// existing final folder is removed first, and only when it holds nothing but geolift's context
// files; anything else there is an Error.
void MoveIntoPlace(const std::filesystem::path& partial, const std::filesystem::path& final_dir);

// Renders `jobs` against `scene` (whose local frame has `origin_map`). `on_image` is called after
// each image (done, skipped or failed), from any thread, one call at a time. An image whose camera
// is unusable or whose maps do not fit in memory is reported in `failed` and the batch goes on;
// a failure to write the output stops the batch (Error).
ContextBatchReport RenderContextBatch(
    const RayScene& scene, const Eigen::Vector3d& origin_map, const LabelLegend& legend,
    const std::vector<ContextJob>& jobs, const ContextBatchOptions& options,
    const std::function<void(const ContextJob&, bool skipped)>& on_image = {});

}  // namespace geolift::query
