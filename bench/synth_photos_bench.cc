// geolift-bench-synth-photos: how fast the synthetic campus's photos render and how well SIFT
// matches them (issue 15), for bench/run_synth_photos_bench.sh.
//   render: every camera of the default campus (20 cameras, 1024 x 768, half PINHOLE, half
//     SIMPLE_RADIAL) rendered `trials` times with 2 x 2 supersampling: the median wall time per
//     photo of each model, and the scene's BVH build;
//   sift: SIFT on each photo (JPEG-decoded, as the database does): median time and keypoints;
//   matches: consecutive cameras of a walk round a block (--block-walk, 4 m apart) matched by
//     descriptors (ratio 0.8, mutual): matches, those whose keypoints both lie on the exact
//     surface, and of those the inliers whose exact 3D points agree within 0.1 m.
#include <fmt/format.h>

#include <algorithm>
#include <chrono>
#include <cstdlib>
#include <opencv2/imgcodecs.hpp>
#include <vector>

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

void BenchRender(int trials) {
  const SynthScene scene = geolift::synth::GenerateSyntheticCampus({});
  std::unique_ptr<PhotoScene> photos;
  const double build_s = Seconds([&] { photos = std::make_unique<PhotoScene>(scene); });
  std::vector<double> pinhole, radial, sift;
  std::vector<double> keypoints;
  for (const auto& camera : scene.cameras) {
    Photo photo;
    for (int t = 0; t < trials; ++t) {
      const double s = Seconds([&] { photo = photos->Render(camera); });
      (camera.intrinsics.model == geolift::synth::CameraModel::kPinhole ? pinhole : radial)
          .push_back(s);
    }
    const cv::Mat decoded =
        cv::imdecode(geolift::synth::EncodeJpeg(photo.image, 95), cv::IMREAD_GRAYSCALE);
    geolift::synth::SiftFeatures features;
    sift.push_back(Seconds([&] { features = geolift::synth::DetectSift(decoded); }));
    keypoints.push_back(static_cast<double>(features.Size()));
  }
  fmt::print("| scene BVH ({} patches) | {:.3f} s |\n", photos->patches().size(), build_s);
  fmt::print("| render 1024 x 768, 2 x 2 rays per pixel, PINHOLE (median of {}) | {:.3f} s |\n",
             pinhole.size(), Median(pinhole));
  fmt::print(
      "| render 1024 x 768, 2 x 2 rays per pixel, SIMPLE_RADIAL (median of {}) | {:.3f} s |\n",
      radial.size(), Median(radial));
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

}  // namespace

int main(int argc, char** argv) {
  const int trials = argc > 1 ? std::max(1, std::atoi(argv[1])) : 3;
  fmt::print("| measure | value |\n|---|---|\n");
  BenchRender(trials);
  BenchMatches();
  return 0;
}
