// Placing an SfM reconstruction in the project's map frame: a similarity from ground-control points
// (3D, or 2D plus gravity when the map gives no heights) or from a geographic reference (OpenSfM's
// reference_lla, GPS-tagged cameras).
#pragma once

#include <Eigen/Core>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <vector>

#include "core/geometry.h"

namespace geolift::ingest {

// One row of a GCP file: a point in the SfM frame and its map position (project CRS, metres).
struct Gcp {
  int line = 0;  // 1-based line in the file
  Eigen::Vector3d sfm = Eigen::Vector3d::Zero();
  Eigen::Vector2d map_xy = Eigen::Vector2d::Zero();
  std::optional<double> map_z;
};

// Reads a CSV with a header naming sfm_x, sfm_y, sfm_z, map_x, map_y, map_z (in any order; other
// columns are ignored). map_z may be empty on every row, but not on some only. Throws Error naming
// the file and line of a malformed row or a non-finite value.
std::vector<Gcp> ReadGcpCsv(const std::filesystem::path& path);

// GPS positions of images from a name,lat,lon,alt CSV (a header line is optional): latitude and
// longitude in degrees, altitude in metres. Throws Error naming the line of a bad row.
std::vector<std::pair<std::string, Eigen::Vector3d>> ReadGpsCsv(const std::filesystem::path& path);

struct AlignOptions {
  // GCP blunders. Each GCP's residual r_i (fitted minus clicked, d = 3 coordinates, or 2 without
  // map_z) is judged against its own predicted spread: for the least-squares similarity,
  // linearised at the estimate (p = 7 parameters in 3D, 4 in 2D), the residual's covariance is
  // sigma^2 (I - H_ii), where H is the hat matrix and H_ii the GCP's d x d block (its leverage:
  // a GCP far from the others pulls the fit to itself and has a small residual by nature). The
  // statistic T_i = r_i^T (I - H_ii)^-1 r_i / sigma^2 (equal to the GCP's prediction error from
  // the fit without it, over that prediction's covariance) is chi-square(d) when sigma, the click
  // accuracy per map coordinate, is given; otherwise sigma is estimated without GCP i (externally
  // studentised) and T_i / d is F(d, nu), nu = (n - 1) d - p. With min_gcps_for_outlier GCPs or
  // more, the GCP with the largest statistic is dropped when its p-value is below
  // outlier_alpha / n (Bonferroni: a blunder-free set of n GCPs loses one with probability at
  // most outlier_alpha). At most one GCP is dropped; the others still over the line are warned
  // about.
  // sigma covers the click and the SfM point's own error (in map metres). Without map_z the up
  // direction (from the cameras and the ground plane of many points) is taken as exact: the test
  // is on the 2D similarity in the horizontal plane.
  int min_gcps_for_outlier = 5;
  std::optional<double> gcp_sigma_m;  // the click accuracy (1 sigma per coordinate); else estimated
  double outlier_alpha = 0.001;
  // Where sigma is not given and cannot be estimated (nu < 1: 3 GCPs): the
  // normalised residuals are reported with this sigma (no GCP is dropped with so few anyway).
  double default_gcp_sigma_m = 0.5;
  // The estimate is held at or above this: residuals of exact GCPs are rounding noise, not a
  // measure of the clicks' accuracy.
  double min_gcp_sigma_m = 1e-3;
  // The cameras' mean up and the ground plane's normal may differ by this much before the plane is
  // distrusted (then the cameras' up is used, with a warning).
  double max_up_disagreement_deg = 10.0;
  // The map's ground height where the project has no terrain.
  double ground_height_m = 0.0;
  // Used to place the frame vertically from the cameras when no ground plane is found.
  double eye_height_m = 1.6;

  void Check() const;
};

// What the reconstruction itself says about its frame.
struct SfmFrameHints {
  std::vector<Rigid3d> cam_from_sfm;        // registered images
  std::vector<Eigen::Vector3d> points_sfm;  // 3D points (a sample is enough)
};

struct GcpResidual {
  int line = 0;
  Eigen::Vector3d sfm = Eigen::Vector3d::Zero();
  Eigen::Vector3d map =
      Eigen::Vector3d::Zero();  // z is NaN-free: the fitted z where the map has none
  Eigen::Vector3d residual_m =
      Eigen::Vector3d::Zero();  // transformed sfm - map (z 0 without map_z)
  bool used = true;
  // The outlier test (see AlignOptions): trace(H_ii) / d, in [0, 1]; and sqrt(T_i / d), about 1
  // for a GCP as good as its sigma, compared with the test's critical value. A used GCP's
  // statistics are from the final fit, the dropped GCP's from the fit that dropped it. nullopt
  // where the GCP cannot be tested (too few GCPs, or its residual fixed by the fit).
  double leverage = 0;
  std::optional<double> normalised_residual;
  std::optional<double> p_value;  // of its statistic alone, before the Bonferroni correction
};

struct Alignment {
  std::string method;  // "gcp-3d", "gcp-2d-gravity", "georef-lla", "georef-gps"
  Sim3d map_from_sfm;  // x_map = scale * R * x_sfm + t, x_map in project CRS coordinates
  double rms_m = 0;    // over the GCPs (or cameras) used
  std::vector<GcpResidual> gcps;
  std::optional<int> dropped_line;  // the outlier GCP left out
  // GCP fits: details["gcp_test"] describes the test (sigma and where it came from, the
  // distribution, alpha, the critical normalised residual).
  nlohmann::json details = nlohmann::json::object();
  std::vector<std::string> warnings;
};

// Fits map_from_sfm to GCPs. With heights on every row: a 3D similarity (least squares, Umeyama).
// Without: the SfM up direction from the cameras checked against the dominant ground plane, a 2D
// similarity in the horizontal plane, then the vertical offset that puts the ground at
// options.ground_height_m. Throws Error on degenerate input (fewer than 3 GCPs, duplicated or
// collinear ones) saying why.
Alignment AlignWithGcps(const std::vector<Gcp>& gcps, const SfmFrameHints& hints,
                        const AlignOptions& options);

// The mean of the cameras' up vectors (-y of each camera) in the SfM frame, normalised.
Eigen::Vector3d MeanCameraUp(const std::vector<Rigid3d>& cam_from_sfm);

struct Plane {
  Eigen::Vector3d normal = Eigen::Vector3d::UnitZ();  // unit, oriented along the up hint
  double offset = 0;                                  // normal . x = offset on the plane
  int inliers = 0;
};
// The near-horizontal plane (within 30 degrees of `up`) holding the most points (RANSAC, then a
// least-squares refit on its inliers); nullopt with fewer than 20 points or no such plane.
std::optional<Plane> FitGroundPlane(const std::vector<Eigen::Vector3d>& points,
                                    const Eigen::Vector3d& up);

}  // namespace geolift::ingest
