#include "ingest/align.h"

#include <Eigen/Eigenvalues>
#include <Eigen/LU>
#include <algorithm>
#include <boost/math/distributions/chi_squared.hpp>
#include <boost/math/distributions/fisher_f.hpp>
#include <cmath>
#include <fstream>
#include <map>
#include <random>
#include <sstream>

#include "core/error.h"
#include "core/input_file.h"

namespace fs = std::filesystem;

namespace geolift::ingest {

void AlignOptions::Check() const {
  if (min_gcps_for_outlier < 4) FailUsage("the outlier search needs at least 4 GCPs to work with");
  if (gcp_sigma_m && !(std::isfinite(*gcp_sigma_m) && *gcp_sigma_m > 0))
    FailUsage("the GCP sigma must be a positive number of metres (got {})", *gcp_sigma_m);
  if (!(outlier_alpha > 0 && outlier_alpha < 1))
    FailUsage("the GCP outlier significance must be between 0 and 1 (got {})", outlier_alpha);
  if (!(default_gcp_sigma_m > 0) || !(min_gcp_sigma_m > 0))
    FailUsage("the default and least GCP sigma must be positive");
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
  std::istringstream in(ReadTextFile(path));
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
  std::istringstream in(ReadTextFile(path));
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

template <typename Point, typename Fit>
double FitRms(const std::vector<Point>& src, const std::vector<Point>& dst, Fit fit) {
  const auto sim = fit(src, dst);
  double sum2 = 0;
  for (size_t i = 0; i < src.size(); ++i) sum2 += (sim * src[i] - dst[i]).squaredNorm();
  return std::sqrt(sum2 / static_cast<double>(src.size()));
}

// Fails when the map positions are a mirror image of the SfM ones (two map columns swapped, or
// one axis flipped): no similarity fits them, so the fit would be accepted with residuals of
// metres. Told by the fit to the SfM points mirrored in x being far better than the fit to them
// as they are (for points in one plane both fit alike in 3D, and nothing is said).
template <typename Point, typename Fit>
void CheckNotMirrored(const std::vector<Point>& src, const std::vector<Point>& dst, Fit fit) {
  std::vector<Point> mirrored = src;
  for (Point& p : mirrored) p.x() = -p.x();
  const double proper_m = FitRms(src, dst, fit);
  const double mirrored_m = FitRms(mirrored, dst, fit);
  if (proper_m > 4 * mirrored_m && proper_m > 1e-3) {
    Fail(
        "the GCPs' map positions are a mirror image of their SfM positions: a similarity leaves "
        "{:.3g} m RMS, a reflection {:.3g} m; are two map columns swapped (map_x and map_y) or one "
        "axis flipped?",
        proper_m, mirrored_m);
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

// ---------------------------------------------------------------------------------------------------
// The GCP outlier test (AlignOptions): externally studentised residuals of the similarity fit.

template <int D>
using Vec = Eigen::Matrix<double, D, 1>;
template <int D>
using Mat = Eigen::Matrix<double, D, D>;
template <int D>
constexpr int kSimilarityParams = D == 3 ? 7 : 4;

// The derivative of a similarity's image of a point with respect to its parameters at the
// estimate, for a point whose image is c relative to the centroid of the fitted images: a small
// rotation (3 angles, or 1 in 2D), the relative scale change and the translation. (Rotating and
// scaling about the centroid instead of the origin only mixes the translation in: the same
// column space, the same hat matrix.)
template <int D>
Eigen::Matrix<double, D, kSimilarityParams<D>> SimilarityJacobian(const Vec<D>& c) {
  Eigen::Matrix<double, D, kSimilarityParams<D>> j;
  if constexpr (D == 3) {
    j.template block<3, 3>(0, 0) << 0, c.z(), -c.y(), -c.z(), 0, c.x(), c.y(), -c.x(), 0;
    j.col(3) = c;
    j.template block<3, 3>(0, 4).setIdentity();
  } else {
    j.col(0) = Vec<2>(-c.y(), c.x());
    j.col(1) = c;
    j.template block<2, 2>(0, 2).setIdentity();
  }
  return j;
}

struct GcpStatistic {
  double leverage = 0;
  std::optional<double> normalised;  // sqrt(T_i / d)
  std::optional<double> p_value;
};

// One run of the test over the GCPs a fit used.
struct StudentisedTest {
  std::string sigma_source;  // "given", "estimated" or "default"
  double sigma_m = 0;        // given or default; estimated: the fit's pooled estimate
  int dimensions = 0;
  std::optional<int> redundancy_without;  // nu of the F test: (n - 1) d - p
  double per_gcp_alpha = 0;
  double critical = 0;             // on the normalised residual
  std::vector<GcpStatistic> gcps;  // in the order of the fit's GCPs

  double PValue(double normalised) const {
    namespace bm = boost::math;
    const double statistic = normalised * normalised;  // T_i / d
    if (redundancy_without) {
      return bm::cdf(bm::complement(bm::fisher_f(dimensions, *redundancy_without), statistic));
    }
    return bm::cdf(bm::complement(bm::chi_squared(dimensions), dimensions * statistic));
  }
  double Critical(double alpha) const {
    namespace bm = boost::math;
    if (redundancy_without) {
      return std::sqrt(
          bm::quantile(bm::complement(bm::fisher_f(dimensions, *redundancy_without), alpha)));
    }
    return std::sqrt(bm::quantile(bm::complement(bm::chi_squared(dimensions), alpha)) / dimensions);
  }
  std::string Distribution() const {
    return redundancy_without ? fmt::format("F({},{})", dimensions, *redundancy_without)
                              : fmt::format("chi-square({})", dimensions);
  }
  nlohmann::json Json(int gcps_tested) const {
    return {{"statistic", "externally studentised residual (leverage-corrected)"},
            {"sigma_source", sigma_source},
            {"sigma_m", sigma_m},
            {"distribution", Distribution()},
            {"gcps_tested", gcps_tested},
            {"per_gcp_alpha", per_gcp_alpha},
            {"critical_normalised_residual", critical}};
  }
};

// Residuals and leverages of `model` fitted to the GCPs src -> dst, and each one's normalised
// residual and p-value.
template <int D, typename Model>
StudentisedTest Studentise(const std::vector<Vec<D>>& src, const std::vector<Vec<D>>& dst,
                           const Model& model, const AlignOptions& options) {
  constexpr int p = kSimilarityParams<D>;
  const int n = static_cast<int>(src.size());
  std::vector<Vec<D>> fitted(n), residual(n);
  Vec<D> centroid = Vec<D>::Zero();
  for (int i = 0; i < n; ++i) {
    fitted[i] = model * src[i];
    residual[i] = fitted[i] - dst[i];
    centroid += fitted[i] / n;
  }
  std::vector<Eigen::Matrix<double, D, p>> jacobian(n);
  Eigen::Matrix<double, p, p> normal = Eigen::Matrix<double, p, p>::Zero();
  for (int i = 0; i < n; ++i) {
    jacobian[i] = SimilarityJacobian<D>(fitted[i] - centroid);
    normal += jacobian[i].transpose() * jacobian[i];
  }
  // A pseudo-inverse: the fit is non-degenerate (checked), but a subset may be nearly so.
  const Eigen::Matrix<double, p, p> normal_inverse =
      normal.completeOrthogonalDecomposition().pseudoInverse();
  double rss = 0;
  for (const auto& r : residual) rss += r.squaredNorm();

  StudentisedTest test;
  test.dimensions = D;
  const int redundancy_without = (n - 1) * D - p;
  if (options.gcp_sigma_m) {
    test.sigma_source = "given";
    test.sigma_m = *options.gcp_sigma_m;
  } else if (redundancy_without >= 1) {
    test.sigma_source = "estimated";
    test.redundancy_without = redundancy_without;
    test.sigma_m = std::max(std::sqrt(rss / (n * D - p)), options.min_gcp_sigma_m);
  } else {
    test.sigma_source = "default";
    test.sigma_m = options.default_gcp_sigma_m;
  }
  test.per_gcp_alpha = options.outlier_alpha / n;
  test.critical = test.Critical(test.per_gcp_alpha);
  for (int i = 0; i < n; ++i) {
    const Mat<D> hat = jacobian[i] * normal_inverse * jacobian[i].transpose();
    const Mat<D> spread = Mat<D>::Identity() - hat;  // the residual's covariance over sigma^2
    GcpStatistic& g = test.gcps.emplace_back();
    g.leverage = std::clamp(hat.trace() / D, 0.0, 1.0);
    // A residual the fit fixes in some direction (I - H_ii singular there) cannot be tested.
    if (Eigen::SelfAdjointEigenSolver<Mat<D>>(spread).eigenvalues().minCoeff() < 1e-6) continue;
    const double q = residual[i].dot(spread.inverse() * residual[i]);
    double sigma2 = test.sigma_m * test.sigma_m;
    if (test.redundancy_without) {
      // Without GCP i the residual sum of squares drops by exactly q (for the linearised fit).
      sigma2 = std::max((rss - q) / *test.redundancy_without,
                        options.min_gcp_sigma_m * options.min_gcp_sigma_m);
    }
    g.normalised = std::sqrt(std::max(q, 0.0) / (D * sigma2));
    g.p_value = test.PValue(*g.normalised);
  }
  return test;
}

// A fit from points src to dst, with the test for one blunder (AlignOptions). Fills the GCPs'
// statistics (by index into src), details["gcp_test"] and warnings.
template <int D, typename FitFn>
auto FitWithOutlierTest(const std::vector<Vec<D>>& src, const std::vector<Vec<D>>& dst, FitFn fit,
                        const std::vector<int>& lines, const AlignOptions& options,
                        std::optional<size_t>& dropped, std::vector<GcpStatistic>& statistics,
                        Alignment& out) {
  const size_t n = src.size();
  auto model = fit(src, dst);
  const StudentisedTest all = Studentise<D>(src, dst, model, options);
  statistics = all.gcps;
  dropped.reset();
  nlohmann::json summary = all.Json(static_cast<int>(n));
  summary["alpha"] = options.outlier_alpha;
  const bool searched = static_cast<int>(n) >= options.min_gcps_for_outlier;
  summary["searched"] = searched;
  if (!searched) {
    summary["note"] =
        fmt::format("no GCP is dropped with fewer than {} GCPs", options.min_gcps_for_outlier);
  }
  std::optional<size_t> worst;
  for (size_t i = 0; i < n; ++i) {
    if (all.gcps[i].normalised &&
        (!worst || *all.gcps[i].normalised > *all.gcps[*worst].normalised)) {
      worst = i;
    }
  }
  if (searched && worst && *all.gcps[*worst].normalised > all.critical) {
    dropped = worst;
    std::vector<Vec<D>> s, d;
    std::vector<size_t> kept;
    for (size_t j = 0; j < n; ++j) {
      if (j == *worst) continue;
      s.push_back(src[j]);
      d.push_back(dst[j]);
      kept.push_back(j);
    }
    model = fit(s, d);
    // The kept GCPs are reported in the final fit, and checked again: only one is dropped, so
    // the worst still over the line is named (the others over it may be so because of it).
    const StudentisedTest rest = Studentise<D>(s, d, model, options);
    std::optional<size_t> next;
    int over = 0;
    for (size_t k = 0; k < kept.size(); ++k) {
      statistics[kept[k]] = rest.gcps[k];
      if (!rest.gcps[k].normalised || !(*rest.gcps[k].normalised > rest.critical)) continue;
      ++over;
      if (!next || *rest.gcps[k].normalised > *rest.gcps[*next].normalised) next = k;
    }
    if (next) {
      out.warnings.push_back(fmt::format(
          "the GCP on line {} is also off after dropping the one on line {} (normalised residual "
          "{:.2f}, above {:.2f}{}); only one GCP is dropped: check it",
          lines[kept[*next]], lines[*worst], *rest.gcps[*next].normalised, rest.critical,
          over > 1 ? fmt::format("; {} more over the line, perhaps because of it", over - 1) : ""));
    }
    summary["after_drop"] = rest.Json(static_cast<int>(kept.size()));
  }
  out.details["gcp_test"] = summary;
  return model;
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
  std::vector<GcpStatistic> statistics;
  std::vector<int> lines;
  for (const Gcp& g : gcps) lines.push_back(g.line);

  if (with_heights) {
    std::vector<Eigen::Vector3d> src, dst;
    for (const Gcp& g : gcps) {
      src.push_back(g.sfm);
      dst.emplace_back(g.map_xy.x(), g.map_xy.y(), *g.map_z);
    }
    CheckNotCollinear(src, "SfM frame");
    CheckNotCollinear(dst, "map");
    CheckNotMirrored(src, dst, EstimateSim3);
    out.method = "gcp-3d";
    out.map_from_sfm =
        FitWithOutlierTest<3>(src, dst, EstimateSim3, lines, options, dropped, statistics, out);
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
    CheckNotMirrored(src, dst, EstimateSim2);
    const Sim2d flat =
        FitWithOutlierTest<2>(src, dst, EstimateSim2, lines, options, dropped, statistics, out);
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
    r.leverage = statistics[i].leverage;
    r.normalised_residual = statistics[i].normalised;
    r.p_value = statistics[i].p_value;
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
