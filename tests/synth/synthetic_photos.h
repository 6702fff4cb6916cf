// Photo-like images of a synthetic campus (issue 15), rendered with Embree (query::RayScene).
//
// The scene is meshed in a local frame (map coordinates minus the site's south-west corner, so
// Embree's floats stay small): building walls (one patch per ring edge) and roofs, the sides and
// top of raised ground polygons, and one plane for the ground over the site, whose surface at a
// point is the ground polygon of the highest label priority there (as the truth queries resolve
// it). Each sample's colour is a procedural texture in its patch's own 2D coordinates
// (synthetic_textures.h: world-anchored, so the same point looks the same in every view) times a
// mild shading by the normal; rays that miss are sky above the horizon and a flat haze below.
// Pixels average supersample x supersample rays (anti-aliasing, which keeps SIFT stable).
//
// Figures (issue 16: pedestrians) are solids that are not part of the map: unions of convex parts
// whose faces become patches of their own (kind kFigure, label 0), flat clothing colours with a
// faint texture, rendered into the photos like the rest but never written to the map.
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <memory>
#include <opencv2/core.hpp>
#include <optional>
#include <vector>

#include "core/camera.h"
#include "core/geometry.h"
#include "tests/synth/synthetic_campus.h"

namespace geolift::synth {

enum class PatchKind {
  kWall,    // a building facade: one ring edge from the foot to the roof
  kRoof,    // a building's roof
  kGround,  // a ground polygon's surface (at its base height)
  kPlinth,  // the side of a raised ground polygon (one ring edge, from 0 to its base height)
  kFigure,  // a face of a figure's convex part (not part of the map)
};

// A planar piece of the scene's surface; a hit on it is a point of one surface of one polygon.
struct SurfacePatch {
  PatchKind kind = PatchKind::kGround;
  int polygon_id = 0;
  int ring_index = 0;  // walls and plinths: 0 the exterior, 1... the holes
  int edge_index = 0;  // walls and plinths: the edge from vertex i to vertex i + 1
  // The plane: normal . x_local = offset, with the outward (or upward) unit normal.
  Eigen::Vector3d normal = Eigen::Vector3d::UnitZ();
  double offset = 0.0;
  // Walls and plinths: the edge's start (local), unit direction and length, and the heights of its
  // foot and top; the texture's u runs along the edge from its start, v up from the foot.
  Eigen::Vector2d edge_start = Eigen::Vector2d::Zero();
  Eigen::Vector2d edge_direction = Eigen::Vector2d::UnitX();
  double edge_length_m = 0.0;
  double z_min_m = 0.0;
  double z_max_m = 0.0;
  // Patches on one plane share this id (the ground polygons at one height, walls in line).
  int plane = -1;
  // Figures: the figure's index in PhotoScene::figures() and the part's index in it; -1 else.
  int figure = -1;
  int part = -1;
};

// One convex part of a figure: its vertices (map frame) and its faces, each a planar convex
// polygon of vertex indices counter-clockwise seen from outside, with its albedo (RGB in [0, 1]).
struct FigurePart {
  std::vector<Eigen::Vector3d> vertices_map;
  std::vector<std::vector<int>> faces;
  std::vector<Eigen::Vector3d> face_rgb;
  // The outward unit normal of face i (Newell's method over its vertices).
  Eigen::Vector3d FaceNormal(size_t i) const;
};

// A solid placed in the scene for the photos only: a union of convex parts.
struct Figure {
  std::vector<FigurePart> parts;
  uint32_t texture_seed = 0;  // the faint cloth texture's
};

// A figure alone as the intersection of its faces' half-spaces per part, for exact ray tests
// without the rest of the scene (how much of it a camera would see unoccluded).
class FigureSolid {
 public:
  explicit FigureSolid(const Figure& figure);
  // The ray parameter where the ray from `origin_map` along `direction_map` first enters a part,
  // or nullopt when it misses every part (or they are behind the origin).
  std::optional<double> RayEntry(const Eigen::Vector3d& origin_map,
                                 const Eigen::Vector3d& direction_map) const;

 private:
  std::vector<std::vector<Eigen::Vector4d>>
      parts_;  // per part, per face (n, offset): n.x <= offset
};

struct PhotoOptions {
  int supersample = 2;  // rays per pixel side; the pixel is their mean
  bool colour = true;   // 8-bit BGR, else 8-bit grey
  void Check() const;   // throws geolift::Error naming the bad option
};

struct Photo {
  cv::Mat image;  // CV_8UC3 (BGR) or CV_8UC1, the camera's size
  int supersample = 1;
  // Per ray ((height * supersample) x (width * supersample), row-major): the patch index hit, -1
  // where the ray hits nothing.
  std::vector<int32_t> patch_ids;
  // Per ray, the label id of what it sees (core/labels.h): the patch's label (figures 0), sky (5)
  // for a miss pointing above the horizon, 0 for the haze below it and the ground outside every
  // ground polygon.
  std::vector<uint8_t> sample_labels;
  int SampleWidth() const { return image.cols * supersample; }
  int SampleHeight() const { return image.rows * supersample; }
};

// The scene ready to be rendered: its patches, Embree's BVH of their triangles, and a lookup of the
// ground polygon at a place. Holds a reference to `scene`, which must outlive it. Move-only.
class PhotoScene {
 public:
  explicit PhotoScene(const SynthScene& scene, std::vector<Figure> figures = {});
  ~PhotoScene();
  PhotoScene(PhotoScene&&) noexcept;
  PhotoScene& operator=(PhotoScene&&) noexcept;

  const SynthScene& scene() const;
  // The local frame's origin in map coordinates: (site_min, 0).
  const Eigen::Vector3d& origin_map() const;
  const std::vector<SurfacePatch>& patches() const;
  const std::vector<Figure>& figures() const;
  // The label id of a patch (core/labels.h): its polygon's; 0 for figures.
  uint8_t PatchLabel(int patch) const;
  // The patch of the ground surface at local (x, y) on the ground plane: of the ground polygons at
  // height 0 containing it, the one of the highest label priority; nullopt where there is none.
  std::optional<int> GroundPatchAt(const Eigen::Vector2d& p_local) const;

  Photo Render(const SynthCamera& camera, const PhotoOptions& options = {}) const;

  // The texture and shading of a patch at a local point on it, seen with a footprint of
  // footprint_m metres per sample: RGB in [0, 1].
  Eigen::Vector3d SurfaceColour(int patch, const Eigen::Vector3d& p_local,
                                double footprint_m) const;
  // Where the ray through `pixel` (COLMAP's convention, distortion undone) meets the plane of
  // `patch`, in the local frame; nullopt when it does not meet it in front of the camera.
  std::optional<Eigen::Vector3d> IntersectPatch(const SynthCamera& camera,
                                                const Eigen::Vector2d& pixel, int patch) const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

// The camera of core/camera.h for a synthetic camera's intrinsics, and the same with every length
// in pixels times `factor` (its pixel (U + 0.5) / factor is the original's position): the camera of
// the supersampled render.
Camera ToCamera(const Intrinsics& intrinsics, int factor = 1);
// The camera's pose as core/geometry.h's Rigid3d (cam_from_map).
Rigid3d CamFromMap(const SynthCamera& camera);

}  // namespace geolift::synth
