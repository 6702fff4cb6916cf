#include "ingest/align.h"

#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cmath>
#include <fstream>
#include <map>
#include <random>

#include "core/error.h"

namespace fs = std::filesystem;

namespace geolift::ingest {

void AlignOptions::Check() const {
  if (min_gcps_for_outlier < 4) FailUsage("the outlier search needs at least 4 GCPs to work with");
  if (!(outlier_factor > 1)) FailUsage("the outlier factor must exceed 1");
  if (!(outlier_floor_m >= 0)) FailUsage("the outlier floor must not be negative");
  if (!(max_up_disagreement_deg > 0 && max_up_disagreement_deg < 90)) {
    FailUsage("the allowed up disagreement must be between 0 and 90 degrees");
  }
  if (!std::isfinite(ground_height_m) || !std::isfinite(eye_height_m))
    FailUsage("heights must be finite");
}

// ---------------------------------------------------------------------------------------------------
namespace {

std::string Trim(std::string_view s) {
  size_t a = 0, b = s.size();
  while (a < b && (std::isspace(static_cast<unsigned char>(s[a])) || s[a] == '"')) ++a;
  while (b > a && (std::isspace(static_cast<unsigned char>(s[b - 1])) || s[b - 1] == '"')) --b;
  return std::string(s.substr(a, b - a));
}

std::vector<std::string> SplitCsv(const std::string& line) {
  std::vector<std::string> out;
  size_t start = 0;
  while (true) {
    const size_t comma = line.find(',', start);
    out.push_back(Trim(std::string_view(line).substr(
        start, comma == std::string::npos ? std::string::npos : comma - start)));
    if (comma == std::string::npos) break;
    start = comma + 1;
  }
  return out;
}

}  // namespace

std::vector<Gcp> ReadGcpCsv(const fs::path& path) {
  std::ifstream in(path);
  if (!in) Fail("{}: cannot be read", path.string());
  static const char* kColumns[] = {"sfm_x", "sfm_y", "sfm_z", "map_x", "map_y", "map_z"};
  std::vector<int> index(6, -1);
  std::vector<Gcp> gcps;
  std::optional<int> first_with_z, first_without_z;
  bool have_header = false;
  int line_number = 0;
  for (std::string line; std::getline(in, line);) {
    ++line_number;
    if (!line.empty() && line.back() == '\r') line.pop_back();
    const std::string trimmed = Trim(line);
    if (trimmed.empty() || trimmed[0] == '#') continue;
    const std::vector<std::string> fields = SplitCsv(line);
    if (!have_header) {
      have_header = true;
      for (int c = 0; c < 6; ++c) {
        for (size_t f = 0; f < fields.size(); ++f) {
          std::string name = fields[f];
          std::transform(name.begin(), name.end(), name.begin(),
                         [](unsigned char ch) { return std::tolower(ch); });
          if (name == kColumns[c]) index[c] = static_cast<int>(f);
        }
        if (index[c] < 0) {
          Fail(
              "{}:{}: the header has no column {} (it needs sfm_x,sfm_y,sfm_z,map_x,map_y,map_z; "
              "it has: {})",
              path.string(), line_number, kColumns[c], trimmed);
        }
      }
      continue;
    }
    const int needed = *std::max_element(index.begin(), index.end()) + 1;
    if (static_cast<int>(fields.size()) < needed) {
      Fail("{}:{}: expected at least {} comma-separated fields, got {}", path.string(), line_number,
           needed, fields.size());
    }
    double v[6];
    bool has_z = true;
    for (int c = 0; c < 6; ++c) {
      const std::string& text = fields[index[c]];
      if (text.empty()) {
        if (c == 5) {
          has_z = false;
          v[c] = 0;
          continue;
        }
        Fail("{}:{}: {} is empty", path.string(), line_number, kColumns[c]);
      }
      char* end = nullptr;
      v[c] = std::strtod(text.c_str(), &end);
      if (end == text.c_str() || *end != '\0') {
        Fail("{}:{}: {} '{}' is not a number", path.string(), line_number, kColumns[c], text);
      }
      if (!std::isfinite(v[c]))
        Fail("{}:{}: {} is not finite", path.string(), line_number, kColumns[c]);
    }
    (has_z ? first_with_z : first_without_z) =
        (has_z ? first_with_z : first_without_z).value_or(line_number);
    if (first_with_z && first_without_z) {
      Fail(
          "{}:{}: map_z is given on line {} but empty on line {}; give heights on every row or on "
          "none",
          path.string(), std::max(*first_with_z, *first_without_z), *first_with_z,
          *first_without_z);
    }
    Gcp g;
    g.line = line_number;
    g.sfm = {v[0], v[1], v[2]};
    g.map_xy = {v[3], v[4]};
    if (has_z) g.map_z = v[5];
    gcps.push_back(g);
  }
  if (!have_header)
    Fail("{}: empty (it needs a header sfm_x,sfm_y,sfm_z,map_x,map_y,map_z)", path.string());
  return gcps;
}

std::vector<std::pair<std::string, Eigen::Vector3d>> ReadGpsCsv(const fs::path& path) {
  std::ifstream in(path);
  if (!in) Fail("{}: cannot be read", path.string());
  std::vector<std::pair<std::string, Eigen::Vector3d>> out;
  int line_number = 0;
  for (std::string line; std::getline(in, line);) {
    ++line_number;
    if (!line.empty() && line.back() == '\r') line.pop_back();
    if (line.empty() || line[0] == '#') continue;
    std::vector<std::string> fields;
    size_t start = 0;
    while (true) {
      const size_t comma = line.find(',', start);
      fields.push_back(
          line.substr(start, comma == std::string::npos ? std::string::npos : comma - start));
      if (comma == std::string::npos) break;
      start = comma + 1;
    }
    if (out.empty() && line_number == 1 && !fields.empty() && fields[0] == "name")
      continue;  // header
    if (fields.size() < 4) Fail("{}:{}: expected name,lat,lon,alt", path.string(), line_number);
    double v[3];
    for (int k = 0; k < 3; ++k) {
      char* end = nullptr;
      v[k] = std::strtod(fields[k + 1].c_str(), &end);
      if (end == fields[k + 1].c_str() || !std::isfinite(v[k])) {
        Fail("{}:{}: '{}' is not a finite number", path.string(), line_number, fields[k + 1]);
      }
    }
    if (std::abs(v[0]) > 90 || std::abs(v[1]) > 180) {
      Fail("{}:{}: latitude {} / longitude {} out of range", path.string(), line_number, v[0],
           v[1]);
    }
    out.emplace_back(fields[0], Eigen::Vector3d(v[0], v[1], v[2]));
  }
  return out;
}

// ---------------------------------------------------------------------------------------------------
Eigen::Vector3d MeanCameraUp(const std::vector<Rigid3d>& cam_from_sfm) {
  Eigen::Vector3d sum = Eigen::Vector3d::Zero();
  for (const Rigid3d& pose : cam_from_sfm) {
    // The camera's up is its -y axis; in the SfM frame that is R^T (0, -1, 0).
    sum += pose.rotation.conjugate() * Eigen::Vector3d(0, -1, 0);
  }
  if (sum.norm() < 1e-12) Fail("the cameras' up vectors cancel out; cannot tell which way is up");
  return sum.normalized();
}

namespace {

// Least-squares plane through points (the smallest principal direction), oriented along `up`.
Plane PlaneThrough(const std::vector<Eigen::Vector3d>& points, const std::vector<int>& which,
                   const Eigen::Vector3d& up) {
  Eigen::Vector3d mean = Eigen::Vector3d::Zero();
  for (int i : which) mean += points[i];
  mean /= static_cast<double>(which.size());
  Eigen::Matrix3d cov = Eigen::Matrix3d::Zero();
  for (int i : which) cov += (points[i] - mean) * (points[i] - mean).transpose();
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig(cov);
  Plane plane;
  plane.normal = eig.eigenvectors().col(0);
  if (plane.normal.dot(up) < 0) plane.normal = -plane.normal;
  plane.offset = plane.normal.dot(mean);
  plane.inliers = static_cast<int>(which.size());
  return plane;
}

double Median(std::vector<double> v) {
  if (v.empty()) return 0;
  const size_t mid = v.size() / 2;
  std::nth_element(v.begin(), v.begin() + mid, v.end());
  return v[mid];
}

}  // namespace

std::optional<Plane> FitGroundPlane(const std::vector<Eigen::Vector3d>& points,
                                    const Eigen::Vector3d& up) {
  const int n = static_cast<int>(points.size());
  if (n < 20) return std::nullopt;
  // A robust size of the point set sets the inlier band: 0.5% of the median distance from the
  // median point.
  Eigen::Vector3d centre;
  for (int k = 0; k < 3; ++k) {
    std::vector<double> c(n);
    for (int i = 0; i < n; ++i) c[i] = points[i][k];
    centre[k] = Median(c);
  }
  std::vector<double> dist(n);
  for (int i = 0; i < n; ++i) dist[i] = (points[i] - centre).norm();
  const double size = Median(dist);
  if (!(size > 0)) return std::nullopt;
  const double band = 0.005 * size;
  const double cos_limit = std::cos(30.0 * M_PI / 180.0);

  std::mt19937_64 rng(0x9e3779b97f4a7c15ull);  // deterministic
  int best_count = 0;
  Eigen::Vector3d best_normal = up;
  double best_offset = 0;
  for (int iteration = 0; iteration < 1000; ++iteration) {
    const Eigen::Vector3d& a = points[rng() % n];
    const Eigen::Vector3d& b = points[rng() % n];
    const Eigen::Vector3d& c = points[rng() % n];
    Eigen::Vector3d normal = (b - a).cross(c - a);
    if (normal.norm() < 1e-12 * size * size) continue;
    normal.normalize();
    if (normal.dot(up) < 0) normal = -normal;
    if (normal.dot(up) < cos_limit) continue;
    const double offset = normal.dot(a);
    int count = 0;
    for (const auto& p : points) count += std::abs(normal.dot(p) - offset) < band;
    if (count > best_count) {
      best_count = count;
      best_normal = normal;
      best_offset = offset;
    }
  }
  if (best_count < 20) return std::nullopt;
  // Refit on the inliers, shrinking the band to 3 robust standard deviations of their distances
  // (1.4826 x the median absolute distance) so that points near but off the ground (the feet of
  // facades, kerbs) drop out while a noisy ground keeps its points.
  double current_band = band;
  Plane plane;
  plane.normal = best_normal;
  plane.offset = best_offset;
  for (int round = 0; round < 4; ++round) {
    std::vector<int> inliers;
    for (int i = 0; i < n; ++i) {
      if (std::abs(plane.normal.dot(points[i]) - plane.offset) < current_band) inliers.push_back(i);
    }
    if (inliers.size() < 3) break;
    plane = PlaneThrough(points, inliers, up);
    std::vector<double> distances;
    for (int i : inliers) distances.push_back(std::abs(plane.normal.dot(points[i]) - plane.offset));
    current_band = std::clamp(3.0 * 1.4826 * Median(distances), 1e-9 * size, band);
  }
  return plane;
}

// ---------------------------------------------------------------------------------------------------
namespace {

// Duplicated rows, or rows that tie one SfM point to two map positions, are refused. Without
// heights two SfM points may share a map position (a corner clicked at its foot and at its roof).
void CheckDistinct(const std::vector<Gcp>& gcps, bool with_heights) {
  for (size_t i = 0; i < gcps.size(); ++i) {
    for (size_t j = i + 1; j < gcps.size(); ++j) {
      const bool same_sfm = (gcps[i].sfm - gcps[j].sfm).norm() <= 1e-9 * (1 + gcps[i].sfm.norm());
      const bool same_map =
          (gcps[i].map_xy - gcps[j].map_xy).norm() <= 1e-9 * (1 + gcps[i].map_xy.norm()) &&
          (!with_heights ||
           std::abs(*gcps[i].map_z - *gcps[j].map_z) <= 1e-9 * (1 + std::abs(*gcps[i].map_z)));
      if (same_sfm && same_map)
        Fail("the GCPs on lines {} and {} are the same (a duplicated row)", gcps[i].line,
             gcps[j].line);
      if (same_sfm) {
        Fail("the GCPs on lines {} and {} give one SfM point two different map positions",
             gcps[i].line, gcps[j].line);
      }
      if (same_map && with_heights) {
        Fail("the GCPs on lines {} and {} give one map position to two different SfM points",
             gcps[i].line, gcps[j].line);
      }
    }
  }
}

// Fails when the points lie on a line, or so nearly that the rotation about it is ill determined:
// their spread across the line (the second singular value) below 0.1% of the spread along it.
void CheckNotCollinear(const std::vector<Eigen::Vector3d>& pts, const char* frame) {
  const Eigen::Vector3d sv = SpreadSingularValues(pts);
  if (!(sv[1] > 1e-3 * sv[0])) {
    Fail(
        "the GCPs are collinear in the {} (they lie on one line, their spread across it is {:.2g} "
        "of "
        "that along it), which leaves the rotation about that line undetermined; add GCPs off the "
        "line",
        frame, sv[0] > 0 ? sv[1] / sv[0] : 0.0);
  }
}
void CheckNotCollinear(const std::vector<Eigen::Vector2d>& pts, const char* frame) {
  std::vector<Eigen::Vector3d> lifted;
  for (const auto& p : pts) lifted.emplace_back(p.x(), p.y(), 0.0);
  CheckNotCollinear(lifted, frame);
}

// A fit of type Fit from points Src to Dst, with the leave-one-out search for one gross outlier.
template <typename Src, typename Dst, typename FitFn>
auto FitWithOutlierSearch(const std::vector<Src>& src, const std::vector<Dst>& dst, FitFn fit,
                          const AlignOptions& options, std::optional<size_t>& dropped) {
  auto rms_of = [&](const auto& model, std::optional<size_t> skip) {
    double sum2 = 0;
    int count = 0;
    for (size_t i = 0; i < src.size(); ++i) {
      if (skip && *skip == i) continue;
      sum2 += (model * src[i] - dst[i]).squaredNorm();
      ++count;
    }
    return std::sqrt(sum2 / std::max(count, 1));
  };
  auto model = fit(src, dst);
  dropped.reset();
  if (static_cast<int>(src.size()) < options.min_gcps_for_outlier) return model;
  double best_ratio = 0;
  std::optional<size_t> candidate;
  for (size_t i = 0; i < src.size(); ++i) {
    std::vector<Src> s;
    std::vector<Dst> d;
    for (size_t j = 0; j < src.size(); ++j) {
      if (j != i) {
        s.push_back(src[j]);
        d.push_back(dst[j]);
      }
    }
    auto loo = fit(s, d);
    const double residual = (loo * src[i] - dst[i]).norm();
    const double rest = rms_of(loo, i);
    if (residual <= options.outlier_floor_m || residual <= options.outlier_factor * rest) continue;
    const double ratio = residual / std::max(rest, 1e-12);
    if (ratio > best_ratio) {
      best_ratio = ratio;
      candidate = i;
    }
  }
  if (!candidate) return model;
  dropped = candidate;
  std::vector<Src> s;
  std::vector<Dst> d;
  for (size_t j = 0; j < src.size(); ++j) {
    if (j != *candidate) {
      s.push_back(src[j]);
      d.push_back(dst[j]);
    }
  }
  return fit(s, d);
}

}  // namespace

Alignment AlignWithGcps(const std::vector<Gcp>& gcps, const SfmFrameHints& hints,
                        const AlignOptions& options) {
  options.Check();
  if (gcps.size() < 3) Fail("{} GCP(s): at least 3 are needed for a similarity", gcps.size());
  const bool with_heights = gcps.front().map_z.has_value();
  CheckDistinct(gcps, with_heights);
  Alignment out;
  std::optional<size_t> dropped;

  if (with_heights) {
    std::vector<Eigen::Vector3d> src, dst;
    for (const Gcp& g : gcps) {
      src.push_back(g.sfm);
      dst.emplace_back(g.map_xy.x(), g.map_xy.y(), *g.map_z);
    }
    CheckNotCollinear(src, "SfM frame");
    CheckNotCollinear(dst, "map");
    out.method = "gcp-3d";
    out.map_from_sfm = FitWithOutlierSearch(src, dst, EstimateSim3, options, dropped);
  } else {
    if (hints.cam_from_sfm.empty()) {
      Fail(
          "the GCPs have no heights (map_z) and the reconstruction has no cameras to tell which "
          "way "
          "is up; give map_z");
    }
    const Eigen::Vector3d up_cameras = MeanCameraUp(hints.cam_from_sfm);
    Eigen::Vector3d up = up_cameras;
    std::optional<Plane> plane = FitGroundPlane(hints.points_sfm, up_cameras);
    out.details["up_from_cameras"] = {up_cameras.x(), up_cameras.y(), up_cameras.z()};
    if (plane) {
      const double angle_deg =
          std::acos(std::clamp(plane->normal.dot(up_cameras), -1.0, 1.0)) * 180 / M_PI;
      out.details["ground_plane"] = {
          {"normal", {plane->normal.x(), plane->normal.y(), plane->normal.z()}},
          {"inliers", plane->inliers},
          {"angle_to_camera_up_deg", angle_deg}};
      if (angle_deg <= options.max_up_disagreement_deg) {
        up = plane->normal;
        out.details["up_used"] = "ground plane";
      } else {
        out.warnings.push_back(
            fmt::format("the dominant near-horizontal plane of the points is {:.1f} degrees off "
                        "the cameras' up; "
                        "using the cameras' up",
                        angle_deg));
        out.details["up_used"] = "cameras";
        plane.reset();
      }
    } else {
      out.details["up_used"] = "cameras";
      out.warnings.push_back(
          "no ground plane found among the points; the up direction comes from the cameras alone");
    }
    // A rotation taking `up` to +z, built orthonormal row by row: FromTwoVectors is ill-conditioned
    // for an upside-down frame (up near -z), and SfM coordinates can be large.
    Eigen::Matrix3d level;
    const Eigen::Vector3d e1 = up.unitOrthogonal();
    level.row(0) = e1.transpose();
    level.row(1) = up.cross(e1).normalized().transpose();
    level.row(2) = up.transpose();
    std::vector<Eigen::Vector2d> src, dst;
    for (const Gcp& g : gcps) {
      src.push_back((level * g.sfm).head<2>());
      dst.push_back(g.map_xy);
    }
    CheckNotCollinear(src, "SfM frame (seen from above)");
    CheckNotCollinear(dst, "map");
    const Sim2d flat = FitWithOutlierSearch(src, dst, EstimateSim2, options, dropped);
    Eigen::Matrix3d turn = Eigen::Matrix3d::Identity();
    turn.topLeftCorner<2, 2>() = flat.rotation;
    out.method = "gcp-2d-gravity";
    out.map_from_sfm.scale = flat.scale;
    out.map_from_sfm.rotation = NearestRotation(turn * level);
    out.map_from_sfm.translation = {flat.translation.x(), flat.translation.y(), 0};
    // Vertical: the ground plane at the map's ground height, or the cameras at eye height above it.
    double tz;
    if (plane) {
      tz = options.ground_height_m - flat.scale * plane->offset;
      out.details["vertical_from"] = "ground plane";
    } else {
      std::vector<double> heights;
      for (const Rigid3d& pose : hints.cam_from_sfm)
        heights.push_back(flat.scale * (level * pose.Origin()).z());
      tz = options.ground_height_m + options.eye_height_m - Median(heights);
      out.details["vertical_from"] =
          fmt::format("cameras at {} m eye height", options.eye_height_m);
    }
    out.map_from_sfm.translation.z() = tz;
  }

  double sum2 = 0;
  int used = 0;
  for (size_t i = 0; i < gcps.size(); ++i) {
    GcpResidual r;
    r.line = gcps[i].line;
    r.sfm = gcps[i].sfm;
    const Eigen::Vector3d fitted = out.map_from_sfm * gcps[i].sfm;
    r.map = {gcps[i].map_xy.x(), gcps[i].map_xy.y(), gcps[i].map_z.value_or(fitted.z())};
    r.residual_m = fitted - r.map;
    r.used = !(dropped && *dropped == i);
    if (r.used) {
      sum2 += r.residual_m.squaredNorm();
      ++used;
    }
    out.gcps.push_back(r);
  }
  out.rms_m = std::sqrt(sum2 / used);
  if (dropped) out.dropped_line = gcps[*dropped].line;
  return out;
}

}  // namespace geolift::ingest
