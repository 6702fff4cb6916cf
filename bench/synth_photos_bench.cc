// geolift-bench-synth-photos: how fast the synthetic campus's photos render and how well SIFT
// matches them (issue 15), for bench/run_synth_photos_bench.sh.
//   render: every camera of the default campus (20 cameras, 1024 x 768, half PINHOLE, half
//     SIMPLE_RADIAL) rendered `trials` times with 2 x 2 supersampling: the median wall time per
//     photo of each model, and the scene's BVH build;
//   sift: SIFT on each photo (JPEG-decoded, as the database does): median time and keypoints;
//   matches: consecutive cameras of a walk round a block (--block-walk, 4 m apart) matched by
//     descriptors (ratio 0.8, mutual): matches, those whose keypoints both lie on the exact
//     surface, and of those the inliers whose exact 3D points agree within 0.1 m.
// geolift-bench-synth-photos compare MODEL SCENE: a COLMAP model of a scene's photos (e.g. from
//   bench/build_synth_colmap.sh) against the scene's ground_truth.json: the similarity that best
//   maps its camera centres onto the true ones (Umeyama), the residuals and rotation errors.
#include <fmt/format.h>

#include <Eigen/Geometry>
#include <Eigen/SVD>
#include <algorithm>
#include <chrono>
#include <cstdlib>
#include <ctime>
#include <map>
#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>
#include <string>
#include <vector>

#include "core/error.h"
#include "core/input_file.h"
#include "ingest/sfm/reconstruction.h"
#include "tests/synth/synthetic_campus.h"
#include "tests/synth/synthetic_photo_db.h"
#include "tests/synth/synthetic_photos.h"

namespace {

using geolift::synth::Photo;
using geolift::synth::PhotoScene;
using geolift::synth::SynthScene;

double Median(std::vector<double> v) {
  if (v.empty()) return 0.0;
  std::sort(v.begin(), v.end());
  return v[v.size() / 2];
}

template <typename F>
double Seconds(F&& f) {
  const auto start = std::chrono::steady_clock::now();
  f();
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
}

// The CPU time of the whole process (every thread), seconds.
double CpuSeconds() {
  timespec t{};
  clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &t);
  return static_cast<double>(t.tv_sec) + 1e-9 * static_cast<double>(t.tv_nsec);
}

void BenchRender(int trials) {
  const SynthScene scene = geolift::synth::GenerateSyntheticCampus({});
  std::unique_ptr<PhotoScene> photos;
  const double build_s = Seconds([&] { photos = std::make_unique<PhotoScene>(scene); });
  std::vector<double> pinhole, radial, sift, pinhole_cpu, radial_cpu;
  std::vector<double> keypoints;
  for (const auto& camera : scene.cameras) {
    Photo photo;
    const bool is_pinhole = camera.intrinsics.model == geolift::synth::CameraModel::kPinhole;
    for (int t = 0; t < trials; ++t) {
      const double cpu = CpuSeconds();
      const double s = Seconds([&] { photo = photos->Render(camera); });
      (is_pinhole ? pinhole : radial).push_back(s);
      (is_pinhole ? pinhole_cpu : radial_cpu).push_back(CpuSeconds() - cpu);
    }
    const cv::Mat decoded =
        cv::imdecode(geolift::synth::EncodeJpeg(photo.image, 95), cv::IMREAD_GRAYSCALE);
    geolift::synth::SiftFeatures features;
    sift.push_back(Seconds([&] { features = geolift::synth::DetectSift(decoded); }));
    keypoints.push_back(static_cast<double>(features.Size()));
  }
  fmt::print("| scene BVH ({} patches) | {:.3f} s |\n", photos->patches().size(), build_s);
  fmt::print(
      "| render 1024 x 768, 2 x 2 rays per pixel, PINHOLE (median of {}): wall (CPU of all "
      "threads) | {:.3f} s ({:.3f} s) |\n",
      pinhole.size(), Median(pinhole), Median(pinhole_cpu));
  fmt::print(
      "| render 1024 x 768, 2 x 2 rays per pixel, SIMPLE_RADIAL (median of {}): wall (CPU) | "
      "{:.3f} s ({:.3f} s) |\n",
      radial.size(), Median(radial), Median(radial_cpu));
  fmt::print("| SIFT on a decoded photo (median of {}; median {:.0f} keypoints) | {:.3f} s |\n",
             sift.size(), Median(keypoints), Median(sift));
}

void BenchMatches() {
  geolift::synth::SynthOptions options;
  options.seed = 15;
  options.site_size_m = {200.0, 200.0};
  options.buildings = 6;
  options.cameras = 30;
  options.camera_step_m = 4.0;
  options.block_walk = true;
  const SynthScene scene = geolift::synth::GenerateSyntheticCampus(options);
  const PhotoScene photos(scene);
  std::vector<geolift::synth::SiftFeatures> features;
  std::vector<std::vector<geolift::synth::KeypointTruth>> truths;
  for (const auto& camera : scene.cameras) {
    const Photo photo = photos.Render(camera);
    const cv::Mat decoded =
        cv::imdecode(geolift::synth::EncodeJpeg(photo.image, 95), cv::IMREAD_GRAYSCALE);
    features.push_back(geolift::synth::DetectSift(decoded));
    truths.push_back(geolift::synth::KeypointTruths(photos, camera, photo, features.back()));
  }
  std::vector<double> matches, on_surface, inliers, ratio;
  for (size_t i = 0; i + 1 < features.size(); ++i) {
    int valid = 0, agree = 0;
    const auto m = geolift::synth::MatchSift(features[i], features[i + 1]);
    for (const auto& [a, b] : m) {
      if (!truths[i][a].valid || !truths[i + 1][b].valid) continue;
      ++valid;
      agree += (truths[i][a].xyz_map - truths[i + 1][b].xyz_map).norm() < 0.1;
    }
    matches.push_back(static_cast<double>(m.size()));
    on_surface.push_back(valid);
    inliers.push_back(agree);
    ratio.push_back(valid > 0 ? static_cast<double>(agree) / valid : 0.0);
  }
  fmt::print(
      "| consecutive walk photos (29 pairs, 4 m apart): median matches / on surfaces / 3D "
      "inliers / inlier share | {:.0f} / {:.0f} / {:.0f} / {:.2f} (min inliers {:.0f}) |\n",
      Median(matches), Median(on_surface), Median(inliers), Median(ratio),
      *std::min_element(inliers.begin(), inliers.end()));
}

// The true pose of every camera of a scene folder, by image name.
std::map<std::string, geolift::synth::RigidPose> TruePoses(const std::filesystem::path& scene) {
  const auto truth = nlohmann::json::parse(geolift::ReadTextFile(scene / "ground_truth.json"));
  std::map<std::string, geolift::synth::RigidPose> poses;
  for (const auto& c : truth.at("cameras")) {
    geolift::synth::RigidPose pose;
    const auto q = c.at("qvec").get<std::vector<double>>();
    const auto t = c.at("tvec").get<std::vector<double>>();
    pose.rotation = Eigen::Quaterniond(q.at(0), q.at(1), q.at(2), q.at(3));
    pose.translation = Eigen::Vector3d(t.at(0), t.at(1), t.at(2));
    poses[c.at("name").get<std::string>()] = pose;
  }
  return poses;
}

// The registered images of a model, with their true poses.
struct Registered {
  std::vector<std::string> names;
  std::vector<Eigen::Matrix3d> model_rotations, true_rotations;  // cam_from_model, cam_from_map
  std::vector<Eigen::Vector3d> model_centers, true_centers;
};

// map = scale * rotation * (model - model_mean) + map_mean, fitted to the images `use` marks.
struct Fit {
  Eigen::Matrix3d rotation = Eigen::Matrix3d::Identity();
  double scale = 1.0;
  Eigen::Vector3d model_mean = Eigen::Vector3d::Zero(), map_mean = Eigen::Vector3d::Zero();
};

// The rotation from the cameras' rotations (their centres lie in a plane, which leaves a
// similarity from centres alone ambiguous: the chordal mean of map_from_model = R_map^T R_model),
// then scale and translation from the centres.
Fit FitSimilarity(const Registered& r, const std::vector<bool>& use) {
  Eigen::Matrix3d sum = Eigen::Matrix3d::Zero();
  Fit fit;
  int n = 0;
  for (size_t k = 0; k < r.names.size(); ++k) {
    if (!use[k]) continue;
    sum += r.true_rotations[k].transpose() * r.model_rotations[k];
    fit.model_mean += r.model_centers[k];
    fit.map_mean += r.true_centers[k];
    ++n;
  }
  fit.model_mean /= n;
  fit.map_mean /= n;
  const Eigen::JacobiSVD<Eigen::Matrix3d> svd(sum, Eigen::ComputeFullU | Eigen::ComputeFullV);
  Eigen::Matrix3d flip = Eigen::Matrix3d::Identity();
  flip(2, 2) = (svd.matrixU() * svd.matrixV().transpose()).determinant() < 0 ? -1 : 1;
  fit.rotation = svd.matrixU() * flip * svd.matrixV().transpose();
  double num = 0, den = 0;
  for (size_t k = 0; k < r.names.size(); ++k) {
    if (!use[k]) continue;
    const Eigen::Vector3d a = fit.rotation * (r.model_centers[k] - fit.model_mean);
    num += a.dot(r.true_centers[k] - fit.map_mean);
    den += a.squaredNorm();
  }
  fit.scale = num / den;
  return fit;
}

// Per image: the centre's distance from the truth (m) and the rotation's angle from it (deg).
std::pair<std::vector<double>, std::vector<double>> Errors(const Registered& r, const Fit& fit) {
  std::vector<double> residuals, angles;
  for (size_t k = 0; k < r.names.size(); ++k) {
    const Eigen::Vector3d mapped =
        fit.scale * (fit.rotation * (r.model_centers[k] - fit.model_mean)) + fit.map_mean;
    residuals.push_back((mapped - r.true_centers[k]).norm());
    const Eigen::Quaterniond estimated(r.model_rotations[k] * fit.rotation.transpose());
    angles.push_back(estimated.angularDistance(Eigen::Quaterniond(r.true_rotations[k])) * 180.0 /
                     3.14159265358979);
  }
  return {residuals, angles};
}

int Compare(const std::filesystem::path& model_dir, const std::filesystem::path& scene) {
  const auto truth = TruePoses(scene);
  const auto model =
      geolift::ingest::ReadReconstruction(model_dir, geolift::ingest::SfmFormat::kColmap);
  Registered r;
  for (const auto& image : model.images) {
    const auto found = truth.find(image.name);
    if (found == truth.end())
      geolift::Fail("{}: no true pose for {}", model_dir.string(), image.name);
    r.names.push_back(image.name);
    r.model_rotations.push_back(image.cam_from_world_rotation.toRotationMatrix());
    r.model_centers.push_back(
        -(image.cam_from_world_rotation.conjugate() * image.cam_from_world_translation));
    r.true_rotations.push_back(found->second.RotationMatrix());
    r.true_centers.push_back(found->second.Center());
  }
  if (r.names.size() < 3)
    geolift::Fail("{}: {} images, too few to align", model_dir.string(), r.names.size());
  // Fit to all, then again to the images whose rotation is within 10 degrees of the first fit.
  std::vector<bool> use(r.names.size(), true);
  const auto [first_residuals, first_angles] = Errors(r, FitSimilarity(r, use));
  for (size_t k = 0; k < use.size(); ++k) use[k] = first_angles[k] <= 10.0;
  const Fit fit = FitSimilarity(r, use);
  const auto [residuals, angles] = Errors(r, fit);
  std::vector<double> in_residuals, in_angles;
  std::string outliers;
  for (size_t k = 0; k < r.names.size(); ++k) {
    if (std::getenv("BENCH_VERBOSE"))
      fmt::print("{} {:.3f} m {:.3f} deg\n", r.names[k], residuals[k], angles[k]);
    if (use[k]) {
      in_residuals.push_back(residuals[k]);
      in_angles.push_back(angles[k]);
    } else {
      outliers += fmt::format(" {} ({:.0f} m, {:.0f} deg)", r.names[k], residuals[k], angles[k]);
    }
  }
  fmt::print("| images registered | {} of {}; {} off by more than 10 deg:{} |\n", r.names.size(),
             truth.size(), r.names.size() - in_residuals.size(),
             outliers.empty() ? " none" : outliers);
  fmt::print(
      "| the others, after the best similarity (scale {:.4g}): centres median / max | "
      "{:.3f} / {:.3f} m |\n",
      fit.scale, Median(in_residuals), *std::max_element(in_residuals.begin(), in_residuals.end()));
  fmt::print("| their rotations: median / max error | {:.3f} / {:.3f} deg |\n", Median(in_angles),
             *std::max_element(in_angles.begin(), in_angles.end()));
  return 0;
}

}  // namespace

int main(int argc, char** argv) try {
  if (argc == 4 && std::string(argv[1]) == "compare") return Compare(argv[2], argv[3]);
  const int trials = argc > 1 ? std::max(1, std::atoi(argv[1])) : 3;
  fmt::print("| measure | value |\n|---|---|\n");
  BenchRender(trials);
  BenchMatches();
  return 0;
} catch (const std::exception& error) {
  fmt::print(stderr, "geolift-bench-synth-photos: {}\n", error.what());
  return 1;
}
